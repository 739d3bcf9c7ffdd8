"""Property-based tests over the configuration space (issue 11): plant × reference × excitation ×
disturbance × variation × num_envs × current_max × ts × duration, with random, bang-bang, out-of-range and
±1e30 actions. Every combination either is refused with a clear ValueError or runs with finite
observations inside the space and finite rewards; the same seed gives the same trajectory; row i of the
vector env equals a single env seeded s + i.

The default profile keeps the run short (a bounded number of examples); ``HYPOTHESIS_PROFILE=slow`` runs
many more.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mr_env  # noqa: F401  (registers the env)

settings.register_profile("default", max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("slow", max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

ENV_ID = "MRDamperForceTracking-v0"
STEPS = 12


@st.composite
def configs(draw):
    plant = draw(st.sampled_from(["linear", "hammerstein", "rig"]))
    kw = {
        "plant": plant,
        "reference": draw(st.sampled_from(["sine", "step", "random_multisine", "random_steps", "reachable"])),
        "excitation": draw(st.sampled_from(["sine", "road", "mixed", "none"])),
        "disturbance": draw(st.sampled_from(["none", "paper", "random_steps"])),
        "plant_variation": draw(st.sampled_from(["none", "random", "temperature"])),
        "ts": draw(st.sampled_from([1e-4, 2e-4, 1e-3])),
        "duration": draw(st.floats(0.002, 0.01)),
    }
    if draw(st.booleans()):
        kw["current_max"] = draw(st.floats(0.05, 2.0))
    # most draws valid, the rest exercise the refusals: the linear block takes no current range, variation
    # or reachable reference; the shipped Hammerstein model runs only at its own 0.1 ms
    if plant == "linear" and draw(st.integers(0, 3)):
        kw.update(plant_variation="none", reference=draw(st.sampled_from(["sine", "step", "random_multisine"])))
        kw.pop("current_max", None)
    if plant == "hammerstein" and draw(st.integers(0, 3)):
        kw["ts"] = 1e-4
    return kw


def actions(kind: str, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    if kind == "random":
        return rng.uniform(-1.0, 1.0, shape).astype(np.float32)
    if kind == "bang-bang":
        return rng.choice([-1.0, 1.0], shape).astype(np.float32)
    if kind == "out-of-range":
        return rng.uniform(-50.0, 50.0, shape).astype(np.float32)
    return rng.choice([-1e30, 1e30], shape).astype(np.float32)


ACTIONS = st.sampled_from(["random", "bang-bang", "out-of-range", "huge"])


def make_single(kw):
    try:
        return gym.make(ENV_ID, **kw)
    except ValueError as exc:  # a refused combination: the message must say what was wrong
        assert str(exc), kw
        return None


def rollout(env, seed: int, acts: np.ndarray):
    """Reset with ``seed`` and step ``acts`` until any row's episode ends; (observations, rewards)."""
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for a in acts:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if np.any(term | trunc):
            break
    return np.array(out), np.array(rewards, dtype=float)


def check_in_space(space, obs):
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs))
    assert np.all(obs >= space.low) and np.all(obs <= space.high)


@given(configs(), ACTIONS, st.integers(0, 2**16))
def test_every_configuration_runs_or_is_refused(kw, kind, seed):
    env = make_single(kw)
    if env is None:
        return
    acts = actions(kind, np.random.default_rng(seed), (STEPS, *env.action_space.shape))
    obs, rewards = rollout(env, seed, acts)
    for o in obs:
        check_in_space(env.observation_space, o)
    assert np.all(np.isfinite(rewards)) and np.all(rewards <= 0.0)
    again_obs, again_rewards = rollout(gym.make(ENV_ID, **kw), seed, acts)  # same seed, same trajectory
    np.testing.assert_array_equal(again_obs, obs)
    np.testing.assert_array_equal(again_rewards, rewards)


@given(configs(), st.integers(1, 3), ACTIONS, st.integers(0, 2**16))
def test_vector_row_equals_the_single_env_seeded_s_plus_i(kw, n, kind, seed):
    if make_single(kw) is None:
        with pytest.raises(ValueError):
            gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw).reset(seed=seed)
        return
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    acts = actions(kind, np.random.default_rng(seed), (STEPS, n, 1))
    vall, vrew = rollout(venv, seed, acts)
    for o in vall:
        check_in_space(venv.single_observation_space, o)
    for i in range(n):
        sobs, srew = rollout(gym.make(ENV_ID, **kw), seed + i, acts[: len(vrew), i])
        np.testing.assert_array_equal(vall[: len(sobs), i], sobs)
        np.testing.assert_array_equal(vrew[: len(srew), i], srew)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_actions_are_refused(bad):
    env = gym.make(ENV_ID, duration=0.002)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite|NaN"):
        env.step(np.array([bad], dtype=np.float32))
