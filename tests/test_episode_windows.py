"""Episode series evaluated a window at a time (mr_env.episode): bitwise the numbers of one window over the
whole episode, at any window schedule, for rows reset apart, and read from outside as whole episodes."""

from __future__ import annotations

import numpy as np
import pytest

from mr_env import episode
from mr_env.episode import SERIES, _rates
from mr_env.vector_env import MRDamperForceTrackingVectorEnv

MIX = {
    "reference": "reachable",
    "excitation": "road",
    "disturbance": "random_multisine",
    "plant_variation": "random",
    "duration": 0.1,
}
RANDOM_REF = {"reference": "random_multisine", "excitation": "road", "plant_variation": "random", "duration": 0.1}


def run(kwargs: dict, steps: int, n: int = 3, partial: bool = False) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    venv = MRDamperForceTrackingVectorEnv(num_envs=n, **kwargs)
    venv.reset(seed=11)
    rng = np.random.default_rng(0)
    obs = []
    for k in range(steps):
        if partial and k == 37:  # row 1 starts over: its windows fall elsewhere on the steps
            venv.reset(seed=[None, 5, None], options={"reset_mask": np.array([False, True, False])})
        obs.append(venv.step(rng.uniform(-1, 1, (n, 1)))[0])
    ep = venv.episode
    return np.array(obs), {name: getattr(ep, name).copy() for name in SERIES + ("a0", "infeasible")}


@pytest.mark.parametrize("kwargs", [MIX, RANDOM_REF], ids=["reachable-road", "random-reference-road"])
@pytest.mark.parametrize("partial", [False, True])
def test_windows_give_the_whole_episodes_numbers(monkeypatch, kwargs, partial):
    obs, series = run(kwargs, 900, partial=partial)  # 1001 samples: windows of 256, 256, 489
    assert not np.any(series["reference_rate"] == 0.0)
    monkeypatch.setattr(episode, "WINDOW_FIRST", 10**6)  # one window: the whole episode at reset
    obs_one, series_one = run(kwargs, 900, partial=partial)
    np.testing.assert_array_equal(obs, obs_one)
    for name, value in series.items():
        np.testing.assert_array_equal(value, series_one[name], err_msg=name)


def test_small_windows_and_reading_early(monkeypatch):
    """Windows of the alignment's size, and series read before the steps reach them (the rest is evaluated)."""
    monkeypatch.setattr(episode, "WINDOW_FIRST", episode.WINDOW_ALIGN)
    monkeypatch.setattr(episode, "WINDOW_MAX", episode.WINDOW_ALIGN)
    obs, series = run(MIX, 300)
    venv = MRDamperForceTrackingVectorEnv(num_envs=3, **MIX)
    venv.reset(seed=11)
    assert venv.episode.valid.max() < venv.n_steps  # only a first window so far
    early = venv.episode.reference.copy()  # the whole episode, evaluated on reading
    assert np.all(venv.episode.valid == venv.n_steps + 1)
    np.testing.assert_array_equal(early, series["reference"])
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(venv.step(rng.uniform(-1, 1, (3, 1)))[0], obs[0])


def test_running_infeasible_fraction_ends_at_the_episodes():
    venv = MRDamperForceTrackingVectorEnv(num_envs=2, **RANDOM_REF)
    venv.reset(seed=3)
    infos = [venv.step(np.zeros((2, 1)))[4]["infeasible_fraction"] for _ in range(venv.n_steps)]
    np.testing.assert_array_equal(infos[-1], venv.episode.infeasible)
    assert np.all((infos[0] >= 0) & (infos[0] <= 1))


@pytest.mark.parametrize("a,b", [(0, 2), (0, 7), (3, 9), (5, 11), (0, 11)])
def test_rates_are_numpy_gradients(a, b):
    f = np.random.default_rng(1).standard_normal((2, 11))
    ts = 1e-4
    d1 = np.gradient(f, ts, axis=-1)
    d2 = np.gradient(d1, ts, axis=-1)
    lo, hi = max(a - 2, 0), min(b + 2, 11)
    r1, r2 = _rates(f[:, lo:hi], a, b, ts, 10, lo)
    np.testing.assert_array_equal(r1, d1[:, a:b])
    np.testing.assert_array_equal(r2, d2[:, a:b])


class LeavesTheStroke:
    """A random user excitation that leaves the ±37 mm stroke after 50 ms."""

    random = True
    level = 0.05

    def reset(self, rng):
        self.level = 0.05 + 0.01 * rng.random()

    def evaluate(self, t):
        return np.where(t > 0.05, self.level, 0.0), np.zeros_like(t)


def test_a_bad_motion_in_a_later_window_is_refused():
    """A random motion that leaves the stroke after the first window is refused when the steps reach it; a
    deterministic one at reset (it is evaluated on the whole grid once)."""
    venv = MRDamperForceTrackingVectorEnv(num_envs=1, excitation=LeavesTheStroke(), duration=0.1)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="stroke"):
        for _ in range(venv.n_steps):
            venv.step(np.zeros((1, 1)))
    fixed = MRDamperForceTrackingVectorEnv(num_envs=1, excitation=lambda t: LeavesTheStroke().evaluate(t), duration=0.1)
    with pytest.raises(ValueError, match="stroke"):
        fixed.reset(seed=0)
