"""Tracking metrics — the one definition every report, test and benchmark uses.

All inputs in SI (N for forces, s for time). The paper's Table I quotes maximum |error| and RMSE in N.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def max_abs_error(error: np.ndarray) -> float:
    """max |e| (same unit as ``error``)."""
    e = np.asarray(error, dtype=float)
    if e.size == 0:
        raise ValueError("max_abs_error needs at least one sample")
    return float(np.max(np.abs(e)))


def rmse(error: np.ndarray) -> float:
    """sqrt(mean(e²)) (same unit as ``error``)."""
    e = np.asarray(error, dtype=float)
    if e.size == 0:
        raise ValueError("rmse needs at least one sample")
    return float(np.sqrt(np.mean(e * e)))


def window_mask(t: np.ndarray, window: Sequence[float] | None) -> np.ndarray:
    """Boolean mask of samples with ``window[0] <= t <= window[1]`` (all samples for None)."""
    t = np.asarray(t, dtype=float)
    if window is None:
        return np.ones(t.shape, dtype=bool)
    t0, t1 = window
    mask = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    if not mask.any():
        raise ValueError(f"metrics window {tuple(window)} s contains no samples (t spans {t.min()}..{t.max()} s)")
    return mask


def tracking_metrics(
    t: np.ndarray, reference: np.ndarray, force: np.ndarray, window: Sequence[float] | None = None
) -> dict[str, float]:
    """Max |e|, RMSE (N) and RMSE relative to the reference's RMS, with e = F* - F, over ``window`` (s)."""
    ref = np.asarray(reference, dtype=float)
    f = np.asarray(force, dtype=float)
    if ref.shape != f.shape or ref.shape != np.shape(t):
        raise ValueError(f"t, reference and force must have equal shapes, got {np.shape(t)}, {ref.shape}, {f.shape}")
    m = window_mask(t, window)
    e = ref[m] - f[m]
    ref_rms = rmse(ref[m])
    return {
        "max_error": max_abs_error(e),
        "rmse": rmse(e),
        "relative_rmse": rmse(e) / ref_rms if ref_rms > 0 else float("nan"),
        "n_samples": int(m.sum()),
    }
