"""Current profiles of the identification tests: functions of (time array in s, generator) -> current in A, held
per sample. The varying-current tests' ``steps``, ``random`` and ``bandlimited`` (:data:`PROFILES`) and the
controller-like tests' bang-bang switching, random levels, PRBS and chirps.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

#: The staircase of the ``steps`` profile (A), repeated: large and small steps, up and down.
STEP_LEVELS = (0.0, 1.0, 0.0, 0.5, 1.0, 0.2, 0.8, 0.4, 0.0, 0.6, 0.1, 0.9, 0.3, 0.7)


def step_profile(t: np.ndarray, rng: np.random.Generator | None = None, hold: float = 0.3) -> np.ndarray:
    """The fixed staircase :data:`STEP_LEVELS`, each level held ``hold`` s (0.3 s is no multiple of any
    test period, so the steps fall at varied phases of the motion)."""
    k = np.floor(np.asarray(t) / hold + 1e-9).astype(int) % len(STEP_LEVELS)
    return np.asarray(STEP_LEVELS)[k]


def random_profile(
    t: np.ndarray,
    rng: np.random.Generator,
    hold: tuple[float, float] = (0.02, 0.4),
    levels: tuple[float, float] = (0.0, 1.0),
) -> np.ndarray:
    """Random piecewise-constant current: levels uniform in ``levels`` (A), holds uniform in ``hold`` (s)."""
    t = np.asarray(t, dtype=float)
    span = t[-1] - t[0]
    holds = rng.uniform(*hold, size=int(span / hold[0]) + 2)
    edges = t[0] + np.concatenate([[0.0], np.cumsum(holds)])
    values = rng.uniform(*levels, size=holds.size)
    return values[np.searchsorted(edges, t, side="right") - 1]


def bandlimited_profile(
    t: np.ndarray, rng: np.random.Generator, bandwidth: float = 5.0, mean: float = 0.5, std: float = 0.25
) -> np.ndarray:
    """Gaussian noise low-passed at ``bandwidth`` Hz (4th-order Butterworth, zero phase), scaled to ``mean``
    ± ``std`` A and clipped to 0-1 A."""
    from scipy.signal import butter, sosfiltfilt

    t = np.asarray(t, dtype=float)
    ts = float(t[1] - t[0])
    if not 0 < bandwidth < 0.5 / ts:
        raise ValueError(f"bandwidth {bandwidth} Hz must lie below the Nyquist frequency {0.5 / ts} Hz")
    sos = butter(4, bandwidth, fs=1.0 / ts, output="sos")
    w = sosfiltfilt(sos, rng.standard_normal(t.size + 2000))[1000:-1000]  # trim the filter's edges
    return np.clip(mean + std * (w - w.mean()) / w.std(), 0.0, 1.0)


PROFILES: dict[str, Callable[..., np.ndarray]] = {
    "steps": step_profile,
    "random": random_profile,
    "bandlimited": bandlimited_profile,
}


def switching_profile(
    t: np.ndarray, rng: np.random.Generator, hold: int = 1, levels: Sequence[float] = (0.0, 1.0)
) -> np.ndarray:
    """Random bang-bang current: every ``hold`` samples a fresh uniform choice among ``levels`` (A).

    What a sliding-mode controller or an RL agent commands at the band's edges; ``hold`` = 1 switches at
    every sample (the fastest a 10 kHz controller can), 1000 every 0.1 s."""
    n = np.asarray(t).size
    picks = rng.integers(0, len(levels), size=-(-n // int(hold)))
    return np.repeat(np.asarray(levels, dtype=float)[picks], int(hold))[:n]


def levels_profile(
    t: np.ndarray, rng: np.random.Generator, hold: tuple[float, float] = (1e-4, 0.1), top: float = 2.0
) -> np.ndarray:
    """Random piecewise-constant current uniform in [0, ``top``] A, hold times log-uniform in ``hold`` (s):
    every switching rate from every sample to every 0.1 s in one test."""
    t = np.asarray(t, dtype=float)
    span = t[-1] - t[0]
    holds = np.exp(rng.uniform(*np.log(hold), size=int(span / hold[0]) + 2))
    edges = t[0] + np.concatenate([[0.0], np.cumsum(holds)])
    values = rng.uniform(0.0, top, size=holds.size)
    return values[np.searchsorted(edges, t, side="right") - 1]


def prbs_profile(t: np.ndarray, rng: np.random.Generator, mean_hold: float = 0.01, top: float = 2.0) -> np.ndarray:
    """Pseudo-random binary current 0 / ``top`` A: the level flips after geometric hold times (mean
    ``mean_hold`` s, at least one sample)."""
    t = np.asarray(t, dtype=float)
    ts = float(t[1] - t[0])
    holds = rng.geometric(min(1.0, ts / mean_hold), size=t.size)
    flips = np.zeros(t.size, dtype=int)
    edges = np.cumsum(holds)
    flips[edges[edges < t.size]] = 1
    return top * (np.cumsum(flips) % 2)


def chirp_profile(t: np.ndarray, rng: np.random.Generator, f0: float = 1.0, f1: float = 200.0, top: float = 2.0):
    """Current sweeping 0-``top`` A at a frequency rising log-linearly from ``f0`` to ``f1`` Hz over the
    test, with a random start phase."""
    t = np.asarray(t, dtype=float)
    span = max(float(t[-1] - t[0]), 1e-12)
    k = math.log(f1 / f0) / span
    phase = 2 * math.pi * f0 * (np.exp(k * (t - t[0])) - 1.0) / k + rng.uniform(0, 2 * math.pi)
    return 0.5 * top * (1.0 - np.cos(phase))
