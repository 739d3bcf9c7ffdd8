"""Limits as clear errors (issue 11): episode arrays that cannot fit, motion beyond the identified range."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import mr_env  # noqa: F401  (registers the env)
from mr_env import episode
from mr_env.signals.excitation import SineExcitation


def test_a_duration_that_cannot_fit_is_a_clear_error():
    with pytest.raises(ValueError, match=r"duration 1e\+09 s.*GiB.*this machine has") as info:
        gym.make("MRDamperForceTracking-v0", duration=1e9)
    assert "shorten duration" in str(info.value)


def test_too_many_envs_is_a_clear_error():
    with pytest.raises(ValueError, match=r"1000000 row\(s\).*GiB"):  # refused before anything is allocated
        gym.make_vec("MRDamperForceTracking-v0", num_envs=10**6, vectorization_mode="vector_entry_point")


def test_memory_check_passes_what_fits(monkeypatch):
    episode.check_episode_memory(15001, 1024)
    monkeypatch.setattr(episode, "machine_memory", lambda: 2**20)  # a 1 MiB machine
    with pytest.raises(ValueError, match="1 MiB|0.000977 GiB"):
        episode.check_episode_memory(15001, 1)


def test_motion_beyond_the_identified_range_warns_once(monkeypatch):
    monkeypatch.setattr(episode, "_WARNED_RANGES", set())
    fast = SineExcitation(0.03, 10.0)  # 1.9 m/s peak; the default model's data reach 0.77 m/s
    env = gym.make("MRDamperForceTracking-v0", excitation=fast, duration=0.02)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.reset(seed=0)
        env.reset(seed=1)
        gym.make("MRDamperForceTracking-v0", excitation=fast, duration=0.02).reset(seed=0)
    msgs = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(msgs) == 1 and "1.88 m/s" in msgs[0] and "0-0.768 m/s" in msgs[0], msgs


def test_motion_inside_the_range_and_the_rig_do_not_warn(monkeypatch):
    monkeypatch.setattr(episode, "_WARNED_RANGES", set())
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        gym.make("MRDamperForceTracking-v0", duration=0.02).reset(seed=0)
        gym.make("MRDamperForceTracking-v0", plant="rig", excitation=SineExcitation(0.03, 10.0), duration=0.02).reset(
            seed=0
        )
    assert np.isfinite(episode.machine_memory() or 1.0)
