"""The hysteresis units of the gated hysteretic RNN (:mod:`mr_env.plants.gated`): one sample of their states,
exact for a held velocity (:func:`hysteresis_step`), and its scratch buffers (:class:`HysteresisWork`).

Unit j has a state z_j ∈ (-1, 1), a flip rate κ_j (1/m) and a relaxation speed β_j (m/s); with r = ẋ - β_j z_j
it follows dz/dt = κ_j r (1 - z²) while |z| grows and κ_j r while it shrinks (the Bouc–Wen law with n = 2,
β = γ, in normalised form).
"""

from __future__ import annotations

import numpy as np

from mr_env.plants.kernels import hysteresis_post, hysteresis_pre

#: Keeps a unit's state strictly inside (-1, 1) against rounding.
_Z_LIMIT = 1.0 - 1e-12


def hysteresis_step(
    z: np.ndarray,
    v: np.ndarray,
    kappa: np.ndarray,
    beta: np.ndarray,
    ts: float,
    out: np.ndarray | None = None,
    work: HysteresisWork | None = None,
) -> np.ndarray:
    """One sample of the hysteresis units: states ``z`` (n, H) under velocity ``v`` (n, 1) or (n,) m/s held.

    Exact for a held r = ẋ - β z: with s = κ Ts r, towards saturation (z s ≥ 0) z' = tanh(atanh z + s)
    = (z + tanh s)/(1 + z tanh s); away from it z' = z + s, or tanh(z + s) once z has crossed 0. Two compiled
    passes (:func:`~mr_env.plants.kernels.hysteresis_pre`, :func:`~mr_env.plants.kernels.hysteresis_post`) with
    NumPy's ``tanh`` between them, bitwise the NumPy version they replaced (``tests/plant_oracle.py``).
    ``work`` holds the scratch buffers (no allocation per step). Returns the new states (written into ``out``
    if given; ``out`` may be ``z``: each value is read before it is written)."""
    w = work if work is not None else HysteresisWork(z.shape, kappa, beta, ts)
    out = np.empty_like(z) if out is None else out
    v = np.asarray(v, dtype=float)
    v = v.reshape(-1) if v.size == z.shape[0] else np.broadcast_to(v.reshape(-1), z.shape[:1])
    hysteresis_pre(z, v, w.k_ts, w.kb_ts, w.s, w.arg)
    np.tanh(w.arg, out=w.arg)
    hysteresis_post(z, w.s, w.arg, out, _Z_LIMIT)
    return out


class HysteresisWork:
    """Scratch buffers and constants of :func:`hysteresis_step` for states of one shape (n, H): κ Ts and
    κ β Ts (H,), and the kernels' s and tanh argument (n, H)."""

    def __init__(self, shape: tuple[int, ...], kappa: np.ndarray, beta: np.ndarray, ts: float) -> None:
        self.k_ts = np.ascontiguousarray(np.asarray(kappa, float) * ts)
        self.kb_ts = np.ascontiguousarray(self.k_ts * np.asarray(beta, float))
        self.s, self.arg = np.empty(shape), np.empty(shape)
