"""The native vector env: Gymnasium's vector API, and row i identical to a single env seeded s + i."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from mr_env import ENV_ID
from mr_env.env_config import OBS
from mr_env.vector_env import INFO_KEYS, MRDamperForceTrackingVectorEnv

DURATION = 0.02  # 200 steps at ts = 1e-4
N_STEPS = 200
RANDOM = dict(
    reference="random_steps",
    disturbance="random_multisine",
    excitation="road",
    plant_variation="random",
    force_noise_std=5.0,
)


def make_vec(num_envs=4, **kw):
    return gym.make_vec(ENV_ID, num_envs=num_envs, duration=DURATION, **kw)


def lockstep(kw, n=4, seed=3, steps=2 * N_STEPS + 7, masks=None):
    """Run a vector env and ``n`` single envs on the same per-row actions; assert bitwise-equal results.

    ``masks`` maps a step index to a ``reset_mask`` applied (vector) / an unseeded ``reset()`` (singles) before
    that step. After a truncating step the next vector step autoresets the row; the single env then gets an
    unseeded ``reset()``, its ``np_random`` continuing as the row's generator does. Returns, per row, the
    steps at which it truncated.
    """
    masks = masks or {}
    venv = make_vec(n, **kw)
    singles = [gym.make(ENV_ID, duration=DURATION, **kw) for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    assert np.array_equal(obs, np.array([env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]))
    actions = np.random.default_rng(seed).uniform(-1.2, 1.2, (steps, n, 1)).astype(np.float32)
    pending = np.zeros(n, dtype=bool)  # the single env's episode is over: the next step resets it
    truncations: list[list[int]] = [[] for _ in range(n)]
    for t, action in enumerate(actions):
        if t in masks:
            obs, _ = venv.reset(options={"reset_mask": masks[t]})
            for i in np.flatnonzero(masks[t]):
                assert np.array_equal(obs[i], singles[i].reset()[0]), f"reset row {i} differs at step {t}"
                pending[i] = False
        obs, reward, terminated, truncated, _ = venv.step(action)
        expected = []
        for i, env in enumerate(singles):
            if pending[i]:
                expected.append((env.reset()[0], 0.0, False))
            else:
                o, r, term, trunc, _ = env.step(action[i])
                assert not term
                expected.append((o, r, trunc))
        exp_obs, exp_reward, exp_trunc = (np.array(x) for x in zip(*expected, strict=True))
        assert np.array_equal(obs, exp_obs), f"observations differ at step {t}"
        assert np.array_equal(reward, exp_reward), f"rewards differ at step {t}"
        assert np.array_equal(truncated, exp_trunc) and not terminated.any(), f"flags differ at step {t}"
        pending = exp_trunc
        for i in np.flatnonzero(truncated):
            truncations[i].append(t)
    return truncations


def test_make_vec_gives_the_native_env_with_batched_float32_spaces():
    venv = make_vec(5)
    assert type(venv) is MRDamperForceTrackingVectorEnv
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    for space, shape in ((venv.observation_space, (5, len(OBS))), (venv.action_space, (5, 1))):
        assert isinstance(space, gym.spaces.Box) and space.dtype == np.float32 and space.shape == shape
    assert venv.single_observation_space.shape == (len(OBS),) and venv.single_action_space.shape == (1,)
    obs, _ = venv.reset(seed=0)
    assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
    obs, reward, terminated, truncated, _ = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(obs) and reward.shape == (5,)
    assert terminated.dtype == truncated.dtype == np.bool_


@pytest.mark.parametrize(
    "kw",
    [
        {},
        RANDOM,
        dict(reference="reachable"),
        dict(reference="reachable", excitation="road", plant_variation="random", force_noise_std=5.0),
        dict(reference="random_multisine", excitation="mixed"),
        dict(plant_kwargs={"model": "forward-elman"}),
        dict(plant="linear"),
        dict(plant="rig"),
    ],
    ids=["default", "random", "reachable", "reachable-road-varied", "mixed-motion", "elman", "linear", "rig"],
)
def test_rows_are_single_envs_seeded_s_plus_i_across_autoreset(kw):
    truncations = lockstep(kw)
    assert truncations == [[N_STEPS - 1, 2 * N_STEPS]] * 4  # the autoreset step itself is not counted


def test_gated_plant_steps_on_the_memory_run_ahead_at_reset():
    """The default plant's memory is run over the episode at reset (the step reads its coefficients); the
    Elman model and the rig step on the motion. Either way the force is the plant's: the memory path gives
    bitwise the motion path's forces (tests/test_plants.py), so here only which path runs."""
    assert make_vec(2).episode.has_memory
    assert not make_vec(2, plant_kwargs={"model": "forward-elman"}).episode.has_memory
    assert not make_vec(2, plant="rig").episode.has_memory


def test_deterministic_series_are_stored_once_and_stay_right_across_resets():
    """A deterministic component's series (and a band from deterministic motion and δ) are one row shared
    by every row and episode: computed at the first reset, exposed as a broadcast view, never recomputed or
    overwritten; random components keep one row each."""
    venv = make_vec(64)  # sine reference, the paper's δ, the paper's sine motion
    ep = venv.episode
    assert {"reference", "reference_rate", "band_low", "delta", "x", "v", "a0"} <= ep.shared_series
    assert ep.reference.strides[0] == 0 and ep.x.strides[0] == 0
    venv.reset(seed=0)
    first, rate = ep.reference[0].copy(), ep.reference_rate[0].copy()
    assert not np.array_equal(first, ep.reference_raw[0])  # the projection onto the band did something
    single = gym.make(ENV_ID, duration=DURATION)
    single.reset(seed=0)
    np.testing.assert_array_equal(first, single.unwrapped.episode.reference[0])
    for seed in (1, 2):
        venv.reset(seed=seed, options={"reset_mask": np.arange(64) % 2 == seed % 2})
        np.testing.assert_array_equal(ep.reference[5], first)
        np.testing.assert_array_equal(ep.reference_rate[5], rate)
    mixed = make_vec(4, reference="random_multisine").episode  # a random reference on a shared band
    assert {"band_low", "x"} <= mixed.shared_series and "reference" not in mixed.shared_series
    assert (
        not {"reference", "reference_raw", "x", "delta", "band_low", "a0"} & make_vec(4, **RANDOM).episode.shared_series
    )


def test_reset_mask_resets_only_masked_rows_and_generators_continue():
    mask = np.array([False, True, False, True])
    truncations = lockstep(RANDOM, steps=N_STEPS + 60, masks={50: mask})
    # rows 0, 2 keep their step index (truncate at step 199); rows 1, 3 restarted at step 50
    assert truncations == [[N_STEPS - 1], [N_STEPS + 49], [N_STEPS - 1], [N_STEPS + 49]]


def test_seeded_masked_reset_reseeds_only_masked_rows_and_unseeded_reset_continues():
    venv, single = make_vec(2, **RANDOM), gym.make(ENV_ID, duration=DURATION, **RANDOM)
    venv.reset(seed=0)
    obs_row0 = venv.reset()[0][0]  # no seed: row 0's generator continues, as a single env's np_random does
    single.reset(seed=0)
    assert np.array_equal(obs_row0, single.reset()[0])
    ref_row0 = venv.episode.reference_raw[0].copy()
    venv.reset(seed=10, options={"reset_mask": np.array([False, True])})
    assert np.array_equal(venv.episode.reference_raw[0], ref_row0)  # row 0 untouched
    single.reset(seed=11)
    assert np.array_equal(venv.episode.reference_raw[1], single.unwrapped.episode.reference_raw[0])


@pytest.mark.parametrize(
    "mask",
    [np.array([True, False]), np.array([1, 0, 1]), np.zeros(3, dtype=bool), [[True, False, True]]],
    ids=["short", "int", "none-set", "2d"],
)
def test_bad_reset_mask_raises(mask):
    venv = make_vec(3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": mask})


@pytest.mark.parametrize(
    "actions, match",
    [
        (np.zeros((3, 2)), r"shape \(3, 1\)"),
        (np.zeros((4, 1)), r"shape \(3, 1\)"),
        (np.array([[0.0], [np.nan], [np.inf]]), r"rows \[1, 2\]"),
    ],
    ids=["wide", "long", "nan"],
)
def test_bad_actions_raise(actions, match):
    venv = make_vec(3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        venv.step(actions)


def test_step_before_reset_render_mode_and_bad_seed_list_raise():
    with pytest.raises(RuntimeError, match="reset"):
        make_vec(2).step(np.zeros((2, 1)))
    with pytest.raises(ValueError, match="render"):
        make_vec(2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="seed"):
        make_vec(2).reset(seed=[1, 2, 3])


def test_infos_follow_the_vector_convention():
    venv = make_vec(3, plant="linear")
    _, infos = venv.reset(seed=0)
    assert set(infos) == set(INFO_KEYS) | {"_" + k for k in INFO_KEYS}
    action = np.array([[-1.0], [0.5], [2.0]], dtype=np.float32)
    _, _, _, _, infos = venv.step(action)
    assert set(infos) == set(INFO_KEYS) | {"_" + k for k in INFO_KEYS}
    for key in INFO_KEYS:
        assert infos[key].shape == (3,) and infos["_" + key].dtype == np.bool_ and infos["_" + key].all()
    np.testing.assert_array_equal(infos["error"], infos["reference"] - infos["force"])
    np.testing.assert_array_equal(infos["action_physical"], venv.action_to_physical(np.clip(action[:, 0], -1, 1)))


def test_record_episode_statistics_reports_length_n_steps():
    env = RecordEpisodeStatistics(make_vec(3, **RANDOM))
    env.reset(seed=1)
    action = np.full((3, 1), 0.2, dtype=np.float32)
    returns = np.zeros(3)
    for _ in range(N_STEPS):
        _, reward, _, truncated, infos = env.step(action)
        returns += reward
    assert truncated.all() and infos["_episode"].all()
    np.testing.assert_array_equal(infos["episode"]["l"], N_STEPS)
    np.testing.assert_allclose(infos["episode"]["r"], returns, rtol=1e-12)
    _, reward, _, truncated, infos = env.step(action)  # the autoreset step: no statistics, reward 0
    assert "episode" not in infos and not truncated.any() and not reward.any()
    assert env.episode_count == 3 and list(env.length_queue) == [N_STEPS] * 3
