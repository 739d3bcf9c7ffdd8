"""The observation history for learning controllers (mr_env.observation)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mr_env  # noqa: F401
from mr_env.observation import HistoryBuffer, HistoryObservation


def _obs(v: float, n: int = 2, dim: int = 3) -> np.ndarray:
    return np.full((n, dim), v, dtype=np.float32)


def test_history_with_stride_is_oldest_first_and_padded_with_the_first_observation():
    h = HistoryBuffer(2, 3, length=3, stride=2)
    assert h.window == 5 and h.size == 9
    np.testing.assert_array_equal(h.push(_obs(1.0))[0], [1] * 9)  # before the episode: its first sample
    for v in (2.0, 3.0, 4.0, 5.0):
        out = h.push(_obs(v))
    np.testing.assert_array_equal(out[0], [1, 1, 1, 3, 3, 3, 5, 5, 5])  # samples t-4, t-2, t
    out = h.push(_obs(6.0), starts=np.array([False, True]))
    np.testing.assert_array_equal(out[0], [2, 2, 2, 4, 4, 4, 6, 6, 6])
    np.testing.assert_array_equal(out[1], [6] * 9)  # a new episode in row 1 only
    # the terminal stack is what the next push would give, and changes nothing
    np.testing.assert_array_equal(h.terminal(0, np.full(3, 7.0)), [3, 3, 3, 5, 5, 5, 7, 7, 7])
    np.testing.assert_array_equal(h.push(_obs(7.0))[0], [3, 3, 3, 5, 5, 5, 7, 7, 7])


def test_diff_encoding_is_the_newest_and_the_differences():
    h = HistoryBuffer(1, 2, length=3, stride=1, encoding="diff")
    h.push(np.array([[1.0, 10.0]]))
    h.push(np.array([[2.0, 30.0]]))
    out = h.push(np.array([[4.0, 60.0]]))
    np.testing.assert_allclose(out[0], [1, 20, 2, 30, 4, 60])
    assert h.space().high[0] == 20.0


def test_zeros_padding_advances_only_the_rows_given():
    h = HistoryBuffer(2, 1, length=2, pad="zeros")
    np.testing.assert_array_equal(h.push(_obs(1.0, dim=1), starts=np.ones(2, bool))[:, 0], [0, 0])
    h.push(_obs(2.0, dim=1), rows=np.array([True, False]))
    np.testing.assert_array_equal(h.out, [[1, 2], [0, 1]])
    with pytest.raises(ValueError, match="decision steps"):
        HistoryBuffer(2, 1, length=2).push(_obs(1.0, dim=1), rows=np.ones(2, bool))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"length": 0}, "length must be a positive integer"),
        ({"length": 2.5}, "length must be a positive integer"),
        ({"length": 4, "stride": 0}, "stride must be a positive integer"),
        ({"length": 1, "stride": 4}, "needs a history length of at least 2"),
        ({"length": 4, "encoding": "delta"}, "encoding must be one of"),
    ],
)
def test_bad_history_settings_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HistoryBuffer(1, 8, **kwargs)


def test_wrong_observation_shape_is_an_error():
    with pytest.raises(ValueError, match="shape"):
        HistoryBuffer(2, 3, 2).push(np.zeros((2, 4)))


def test_wrapper_on_the_env_matches_the_buffer_and_resets_per_episode():
    env = HistoryObservation(gym.make("MRDamperForceTracking-v0", duration=0.002), length=4, stride=3, encoding="diff")
    assert env.observation_space.shape == (32,) and env.observation_space.dtype == np.float32
    raw = gym.make("MRDamperForceTracking-v0", duration=0.002)
    ref = HistoryBuffer(1, 8, 4, 3, "diff")
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        o, _ = raw.reset(seed=episode)
        expect = ref.push(o[None], starts=np.array([True]))[0]
        np.testing.assert_array_equal(obs, expect)
        assert np.all(obs[:24] == 0.0)  # the first sample of an episode: no differences yet
        forces = []
        for k in range(20):
            a = np.array([0.5 + 0.5 * np.sin(k)], dtype=np.float32)
            obs, _, _, truncated, info = env.step(a)
            o, *_ = raw.step(a)
            forces.append(info["force_measured"])
            np.testing.assert_array_equal(obs, ref.push(o[None])[0])
            assert env.observation_space.contains(obs)
            if truncated:
                break
        # the newest force difference is F(t) - F(t - 3 ts) over the force scale: a causal force-rate estimate
        assert obs[8 * 2 + 3] == pytest.approx((forces[-1] - forces[-4]) / 3000.0, rel=1e-4, abs=1e-6)
        assert abs(forces[-1] - forces[-4]) > 1.0  # the piston moves: the estimate is not trivially zero
