"""plant="rig" with perturbed Bouc–Wen parameters (plant_kwargs perturbation / perturbation_seed)."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from mr_env import ENV_ID
from mr_env.plants import RigPlant
from mr_env.plants.rig import PERTURBABLE, BoucWenParams

DURATION = 0.02  # 200 steps at ts = 1e-4
P = 0.3


def make(perturbation=None, seed=None, **kw):
    plant_kwargs = {}
    if perturbation is not None:
        plant_kwargs["perturbation"] = perturbation
    if seed is not None:
        plant_kwargs["perturbation_seed"] = seed
    kw.setdefault("duration", DURATION)
    return gym.make(ENV_ID, plant="rig", plant_kwargs=plant_kwargs, **kw)


def rollout(env, seed=0, actions=None):
    """Reset (seeded, or unseeded when ``seed`` is None) and step; force, reference, band edges and rewards."""
    _, info = env.reset(seed=seed)
    n = env.unwrapped.n_steps
    if actions is None:
        actions = np.random.default_rng(7).uniform(-1.0, 1.0, n)
    infos, rewards = [info], []
    for a in actions:
        _, r, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        infos.append(info)
        rewards.append(r)
    assert trunc and not term
    out = {k: np.array([i[k] for i in infos]) for k in ("force", "reference", "band_low", "band_high")}
    out["reward"] = np.array(rewards)
    return out


def factors_of(env, row=0):
    """The factors row ``row`` runs with, recovered from the plant's parameters (params / nominal)."""
    plant = env.unwrapped.plant
    p, nominal = plant.row_params[row], plant.nominal_params
    return np.array([getattr(p, k) / getattr(nominal, k) for k in PERTURBABLE if getattr(nominal, k) != 0])


def assert_same(a, b):
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# ---- nominal default --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw",
    [{}, dict(plant_variation="random", reference="random_steps", force_noise_std=5.0), dict(reference="reachable")],
    ids=["default", "varied", "reachable"],
)
def test_zero_perturbation_is_bitwise_the_default(kw):
    default = make(**kw)
    zero = make(0.0, **kw)
    zero_seeded = make(0, seed=3, **kw)  # a seed without a perturbation changes nothing either
    for seed in (0, None):  # a seeded episode, then the generator's next one
        a, b, c = rollout(default, seed), rollout(zero, seed), rollout(zero_seeded, seed)
        assert_same(a, b)
        assert_same(a, c)
    plant = zero.unwrapped.plant
    assert plant.n_param_factors == 0 and plant.fixed_factors is None
    assert plant.params == plant.nominal_params == BoucWenParams()


# ---- per-episode draws --------------------------------------------------------------------------------------------
def test_same_seed_gives_the_same_trajectory():
    a = rollout(make(P), seed=5)
    b = rollout(make(P), seed=5)
    assert_same(a, b)
    nominal = rollout(make(), seed=5)
    assert np.abs(a["force"] - nominal["force"]).max() > 5.0  # the perturbed rig is another rig


def test_episodes_draw_different_rigs_and_the_factors_lie_in_range():
    env = make(P)
    forces, factors = [], []
    for seed in (0, None, None, 1):
        forces.append(rollout(env, seed, actions=np.zeros(env.unwrapped.n_steps))["force"])
        f = factors_of(env)
        factors.append(f)
        np.testing.assert_allclose(f, env.unwrapped.episode.param_factors[0][_nonzero()], rtol=1e-12)
        assert np.all((f >= 1.0 - P) & (f <= 1.0 + P))
        assert len(set(np.round(f, 12))) == f.size  # independent factors
    plant = env.unwrapped.plant
    assert plant.row_params[0].n == 2.0 and plant.row_params[0].x0 == 0.0 and plant.row_params[0].k0 == 0.0
    for i in range(len(forces)):
        for j in range(i):
            assert np.abs(forces[i] - forces[j]).max() > 1.0
            assert not np.allclose(factors[i], factors[j])
    # many draws fill the range [1 - p, 1 + p]
    many = np.array([RigPlant(1e-4, perturbation=P).draw_param_factors(np.random.default_rng(s)) for s in range(200)])
    assert many.min() >= 1.0 - P and many.max() <= 1.0 + P
    assert many.min() < 1.0 - 0.9 * P and many.max() > 1.0 + 0.9 * P


def _nonzero():
    return [i for i, k in enumerate(PERTURBABLE) if getattr(BoucWenParams(), k) != 0]


def test_perturbation_composes_with_the_plant_variation():
    env = make(P, plant_variation="random")
    _, info = env.reset(seed=4)
    ys, vs = info["plant_scales"]
    plant = env.unwrapped.plant
    factors = env.unwrapped.episode.param_factors[0]
    expected = plant.nominal_params.perturbed(factors).scaled(ys, vs)
    assert plant.row_params[0] == expected
    assert (ys, vs) != (1.0, 1.0) and not np.allclose(factors, 1.0)


# ---- vector env -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw",
    [dict(), dict(reference="reachable", excitation="road", plant_variation="random", force_noise_std=5.0)],
    ids=["sine", "reachable-road-varied"],
)
def test_vector_row_i_is_the_single_env_seeded_s_plus_i(kw):
    n, seed, steps = 3, 11, 2 * int(round(DURATION / 1e-4)) + 5  # across an autoreset
    plant_kwargs = {"perturbation": P}
    venv = gym.make_vec(ENV_ID, num_envs=n, duration=DURATION, plant="rig", plant_kwargs=plant_kwargs, **kw)
    singles = [gym.make(ENV_ID, duration=DURATION, plant="rig", plant_kwargs=plant_kwargs, **kw) for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    assert np.array_equal(obs, np.array([env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]))
    for i, env in enumerate(singles):
        assert venv.plant.row_params[i] == env.unwrapped.plant.row_params[0]
    assert len(set(venv.plant.row_params)) == n  # every row its own rig
    actions = np.random.default_rng(seed).uniform(-1.2, 1.2, (steps, n, 1)).astype(np.float32)
    pending = np.zeros(n, dtype=bool)
    resets = 0
    for t, action in enumerate(actions):
        obs, reward, _, truncated, _ = venv.step(action)
        expected = []
        for i, env in enumerate(singles):
            if pending[i]:
                expected.append((env.reset()[0], 0.0, False))
                resets += 1
            else:
                o, r, _, trunc, _ = env.step(action[i])
                expected.append((o, r, trunc))
        exp_obs, exp_reward, exp_trunc = (np.array(x) for x in zip(*expected, strict=True))
        assert np.array_equal(obs, exp_obs), f"observations differ at step {t}"
        assert np.array_equal(reward, exp_reward), f"rewards differ at step {t}"
        assert np.array_equal(truncated, exp_trunc), f"flags differ at step {t}"
        pending = exp_trunc
    assert resets == 2 * n  # after steps 199 and 400
    for i, env in enumerate(singles):  # the autoreset drew new rigs, the same in both
        assert venv.plant.row_params[i] == env.unwrapped.plant.row_params[0]


# ---- a fixed perturbed rig --------------------------------------------------------------------------------------
def test_perturbation_seed_gives_the_same_rig_every_episode():
    env = make(P, seed=42)
    plant = env.unwrapped.plant
    expected = np.random.default_rng(42).uniform(1.0 - P, 1.0 + P, len(PERTURBABLE))
    np.testing.assert_array_equal(plant.fixed_factors, expected)
    assert plant.params == BoucWenParams().perturbed(expected) != BoucWenParams()
    assert plant.n_param_factors == 0
    a = rollout(env, seed=0, actions=np.zeros(env.unwrapped.n_steps))
    assert plant.row_params[0] == plant.params
    b = rollout(env, seed=1, actions=np.zeros(env.unwrapped.n_steps))  # another episode seed: the same rig
    assert plant.row_params[0] == plant.params
    assert_same(a, b)  # the default task is deterministic: only the rig could differ
    assert_same(a, rollout(make(P, seed=42), seed=0, actions=np.zeros(env.unwrapped.n_steps)))
    other = rollout(make(P, seed=43), seed=0, actions=np.zeros(env.unwrapped.n_steps))
    assert np.abs(other["force"] - a["force"]).max() > 1.0
    # the vector env: every row the same fixed rig
    venv = gym.make_vec(
        ENV_ID, num_envs=2, duration=DURATION, plant="rig", plant_kwargs={"perturbation": P, "perturbation_seed": 42}
    )
    venv.reset(seed=0)
    assert venv.plant.row_params == (plant.params, plant.params)


# ---- bad values -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [-0.1, 0.9, 1.5, float("nan"), float("inf"), "0.3", None, True, [0.3]])
def test_bad_perturbation_raises(bad):
    with pytest.raises(ValueError, match=r"perturbation must be a finite number in \[0, 0.9\)"):
        RigPlant(1e-4, perturbation=bad)
    if bad is not None:  # through the env (None there means the default)
        with pytest.raises(ValueError, match=r"in \[0, 0.9\)"):
            make(bad)


@pytest.mark.parametrize("bad", [1.5, "3", -1, True, [1]])
def test_bad_perturbation_seed_raises(bad):
    with pytest.raises(ValueError, match="perturbation_seed must be None or a non-negative int"):
        make(P, seed=bad)


def test_good_values_are_accepted():
    for p, s in ((0, None), (0.0, 0), (0.5, np.int64(2)), (np.float64(0.89), None)):
        plant = RigPlant(1e-4, perturbation=p, perturbation_seed=s)
        assert isinstance(plant.perturbation, float) and plant.perturbation == float(p)


def test_perturbed_params_need_one_positive_factor_each():
    with pytest.raises(ValueError, match="positive finite factors"):
        BoucWenParams().perturbed(np.ones(3))
    with pytest.raises(ValueError, match="positive finite factors"):
        BoucWenParams().perturbed(np.r_[0.0, np.ones(len(PERTURBABLE) - 1)])
    f = np.linspace(0.8, 1.2, len(PERTURBABLE))
    p = replace(BoucWenParams(), k0=10.0).perturbed(f)
    for k, fk in zip(PERTURBABLE, f, strict=True):
        assert getattr(p, k) == getattr(replace(BoucWenParams(), k0=10.0), k) * fk


# ---- the band is the perturbed rig's --------------------------------------------------------------------------
@pytest.mark.parametrize("variation", [None, "temperature"])
def test_band_edges_are_the_perturbed_rigs_responses_at_zero_and_full_current(variation):
    """As tests/test_env_hammerstein.py checks for the nominal plants: the band edges are the forces at
    constant 0 A and I_max of the rig actually stepped (here a perturbed one, drawn per episode)."""
    kw = dict(plant_variation=variation, duration=0.05, current_max=1.5)
    n = int(round(0.05 / 1e-4))
    low = rollout(make(P, **kw), seed=2, actions=np.full(n, -1.0))
    high = rollout(make(P, **kw), seed=2, actions=np.full(n, 1.0))
    nominal = rollout(make(**kw), seed=2, actions=np.full(n, -1.0))
    np.testing.assert_array_equal(low["band_low"], high["band_low"])
    np.testing.assert_allclose(np.minimum(low["force"], high["force"]), low["band_low"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.maximum(low["force"], high["force"]), low["band_high"], rtol=0, atol=1e-6)
    assert (low["band_high"] - low["band_low"]).max() > 300.0
    assert np.abs(low["band_low"] - nominal["band_low"]).max() > 5.0  # not the nominal rig's band
    ref = low["reference"]
    assert np.all((low["band_low"] <= ref) & (ref <= low["band_high"]))


@pytest.mark.parametrize("vector", [False, True])
def test_reachable_reference_is_the_perturbed_rigs_response_to_the_hidden_current(vector):
    kw = dict(reference="reachable", duration=0.05, plant_kwargs={"perturbation": P})
    if vector:
        env = gym.make_vec(ENV_ID, num_envs=2, plant="rig", **kw)
        env.reset(seed=0)
        rows = [1]
    else:
        env = gym.make(ENV_ID, plant="rig", **kw)
        env.reset(seed=0)
        rows = [0]
    u = env.unwrapped if not vector else env
    ep = u.episode
    hidden = ep.hidden_current.copy()
    ref = ep.reference.copy()
    lo, hi = ep.band_low.copy(), ep.band_high.copy()
    forces = [u.plant.force.copy()]
    for k in range(hidden.shape[1]):
        action = (2.0 * hidden[:, k] / u.current_max - 1.0)[:, None]
        env.step(action if vector else action[0])
        forces.append(u.plant.force.copy())
    force = np.array(forces).T
    for r in rows:
        np.testing.assert_allclose(force[r], ref[r], rtol=0, atol=1e-6)
        excursion = np.maximum(lo[r] - ref[r], ref[r] - hi[r])
        assert ep.infeasible[r] < 0.05 and excursion.max() < 100.0
        assert np.ptp(ref[r]) > 300.0
