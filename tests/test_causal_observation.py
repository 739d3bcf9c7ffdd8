"""MRDamperForceTracking-v1's observation is causal and holds only what a rig measures or is given.

- Changing only the plant stepped (its variation, a perturbed rig's factors, another plant) leaves the reference
  entries 0–2 unchanged, step for step (v0's feasible reference moves with the plant: the test can fail).
- No entry at t_k depends on the reference after t_k unless ``preview=`` asks for it.
- The versions are registered, recorded and checked: an unknown version is a clear error.
"""

import gymnasium as gym
import numpy as np
import pytest

import mr_env
from mr_env.env import MRDamperForceTrackingEnv
from mr_env.env_config import OBS

DURATION = 0.03
REF_ENTRIES = [OBS.REF, OBS.REF_RATE, OBS.REF_ACC]


def rollout(env, actions, seed=3):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = env.step(np.array([a], np.float32))
        out.append(obs)
    return np.array(out)


ACTIONS = np.random.default_rng(0).uniform(-1, 1, int(round(DURATION / 1e-4))).astype(np.float32)

#: plants that differ only in what is stepped (the reference, δ and motion draws come first and are the same)
PLANTS = [
    {"plant": "hammerstein"},
    {"plant": "hammerstein", "plant_variation": "random"},
    {"plant": "rig"},
    {"plant": "rig", "plant_kwargs": {"perturbation": 0.3}},
    {"plant": "rig", "plant_kwargs": {"perturbation": 0.3}, "plant_variation": "random"},
]


@pytest.mark.parametrize("reference, band", [("sine", None), ("random_multisine", None), ("sine", "nominal")])
def test_reference_entries_do_not_depend_on_the_plant_stepped(reference, band):
    kw = {"reference": reference, "excitation": "road", "duration": DURATION, "band_observation": band}
    # with the opt-in band, its two entries (the last) are the nominal model's: the same for every plant stepped
    entries = REF_ENTRIES + ([-2, -1] if band else [])
    runs = [rollout(gym.make(mr_env.ENV_ID, **kw, **p), ACTIONS) for p in PLANTS]
    for run, p in zip(runs[1:], PLANTS[1:], strict=True):
        np.testing.assert_array_equal(run[:, entries], runs[0][:, entries], err_msg=str(p))
        assert not np.array_equal(run[:, OBS.FORCE], runs[0][:, OBS.FORCE]), p  # the plants do differ
    # v0 observed the band of the plant stepped: the same comparison fails there
    v0 = [rollout(gym.make(mr_env.env_id(0), **kw, **p), ACTIONS) for p in PLANTS[:3:2]]
    assert not np.array_equal(v0[0][:, REF_ENTRIES], v0[1][:, REF_ENTRIES])


def _cut(t_cut):
    """A reference that is the paper's sine up to t_cut and another signal after it."""

    def ref(t):
        t = np.asarray(t, dtype=float)
        return np.where(t <= t_cut, 2500.0 * np.sin(16 * np.pi * t), -1500.0 + 300.0 * t)

    return ref


@pytest.mark.parametrize("vector", [False, True])
def test_no_entry_reads_the_reference_after_its_sample(vector):
    ts, c = 1e-4, 150  # the futures differ after sample c
    t_cut = (c + 0.5) * ts
    kw = {"excitation": "sine", "duration": DURATION}

    def run(reference, **extra):
        if vector:
            env = gym.make_vec(mr_env.ENV_ID, num_envs=2, reference=reference, **kw, **extra)
            obs, _ = env.reset(seed=3)
            out = [obs[0]]
            for a in ACTIONS:
                obs, *_ = env.step(np.full((2, 1), a, np.float32))
                out.append(obs[0])
            return np.array(out)
        return rollout(gym.make(mr_env.ENV_ID, reference=reference, **kw, **extra), ACTIONS)

    for extra in ({}, {"band_observation": "nominal"}):
        base = run(_cut(1.0), **extra)
        other = run(_cut(t_cut), **extra)
        np.testing.assert_array_equal(other[: c + 1], base[: c + 1])  # every entry, every step up to t_c
        assert not np.array_equal(other[c + 1], base[c + 1])  # and the reference does change after it
    # with preview the observation reads ahead, as asked
    p = 5
    ahead, ahead_other = run(_cut(1.0), preview=p), run(_cut(t_cut), preview=p)
    assert not np.array_equal(ahead[c + 1 - p], ahead_other[c + 1 - p])
    np.testing.assert_array_equal(ahead[: c + 1 - p], ahead_other[: c + 1 - p])


def test_v1_observes_the_raw_reference_and_scores_the_feasible_one():
    env = gym.make(mr_env.ENV_ID, duration=DURATION)  # the paper's sine: mostly infeasible
    obs, info = env.reset(seed=0)
    s = env.unwrapped.obs_scales
    clipped = 0
    for a in ACTIONS:
        obs, r, _, _, info = env.step(np.array([a], np.float32))
        assert obs[OBS.REF] == np.float32(info["reference_raw"] / s.force)
        assert obs[OBS.ERROR] == np.float32((info["reference_raw"] - info["force_measured"]) / s.force)
        assert r == pytest.approx(-(((info["reference"] - info["force"]) / s.force) ** 2), rel=1e-12)
        assert info["band_low"] <= info["reference"] <= info["band_high"]
        clipped += info["reference"] != info["reference_raw"]
    assert clipped > len(ACTIONS) // 2


def test_vector_infos_carry_the_band_and_the_raw_reference():
    venv = gym.make_vec(mr_env.ENV_ID, num_envs=2, duration=DURATION)
    venv.reset(seed=0)
    _, _, _, _, infos = venv.step(np.zeros((2, 1), np.float32))
    for key in ("reference_raw", "band_low", "band_high"):
        assert infos[key].shape == (2,) and infos["_" + key].all()
    assert np.all(infos["band_low"] <= infos["reference"]) and np.all(infos["reference"] <= infos["band_high"])


def test_backward_differences_start_at_zero_and_match_the_vector_env():
    single = gym.make(mr_env.ENV_ID, duration=DURATION)
    venv = gym.make_vec(mr_env.ENV_ID, num_envs=3, duration=DURATION)
    obs, _ = single.reset(seed=4)
    vobs, _ = venv.reset(seed=4)
    assert obs[OBS.REF_RATE] == 0 and obs[OBS.REF_ACC] == 0
    np.testing.assert_array_equal(vobs[0], obs)
    for a in ACTIONS[:20]:
        obs, *_ = single.step(np.array([a], np.float32))
        vobs, *_ = venv.step(np.full((3, 1), a, np.float32))
        np.testing.assert_array_equal(vobs[0], obs)


def test_versions_are_registered_and_recorded():
    assert mr_env.ENV_ID == "MRDamperForceTracking-v1"
    for v in mr_env.ENV_VERSIONS:
        env = gym.make(mr_env.env_id(v), duration=0.001)
        assert env.unwrapped.config.env_id == mr_env.env_id(v) == env.spec.id
        assert mr_env.env_version(env.spec.id) == v
    with pytest.raises(ValueError, match="unknown MRDamperForceTracking version 7; registered: \\[0, 1\\]"):
        MRDamperForceTrackingEnv(version=7)
    with pytest.raises(ValueError, match="unknown env id"):
        mr_env.env_version("MRDamperForceTracking-v9")
    with pytest.raises(gym.error.VersionNotFound):
        gym.make("MRDamperForceTracking-v9")
