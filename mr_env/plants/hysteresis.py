"""The hysteresis units of the gated hysteretic RNN (:mod:`mr_env.plants.gated`): one sample of their states,
exact for a held velocity (:func:`hysteresis_step`), and its scratch buffers (:class:`HysteresisWork`).

Unit j has a state z_j ∈ (-1, 1), a flip rate κ_j (1/m) and a relaxation speed β_j (m/s); with r = ẋ - β_j z_j
it follows dz/dt = κ_j r (1 - z²) while |z| grows and κ_j r while it shrinks (the Bouc–Wen law with n = 2,
β = γ, in normalised form).
"""

from __future__ import annotations

import numpy as np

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
    """One sample of the hysteresis units: states ``z`` (n, H) under velocity ``v`` (n, 1) m/s held.

    Exact for a held r = ẋ - β z: with s = κ Ts r, towards saturation (z s ≥ 0) z' = tanh(atanh z + s)
    = (z + tanh s)/(1 + z tanh s); away from it z' = z + s, or tanh(z + s) once z has crossed 0. Written
    without branches or masks (``np.where`` is slow on the env's hot path): the tanh argument is
    z + s - [z s ≥ 0] z. ``work`` holds scratch buffers (no allocation per step) and the constants tiled to
    (n, H): every operation then runs on contiguous arrays of one shape, one loop over all n H values rather
    than one per row (the same numbers: elementwise operations). Returns the new states (written into ``out``
    if given)."""
    w = work if work is not None else HysteresisWork(z.shape, kappa, beta, ts)
    s, lin, arg, t, g, tmp, grow, cross = w.s, w.lin, w.arg, w.t, w.g, w.tmp, w.grow, w.cross
    out = np.empty_like(z) if out is None else out
    zc = z if z.flags.c_contiguous else w.z
    if zc is w.z:
        np.copyto(zc, z)
    np.copyto(w.v, v)  # ẋ per row, tiled over the units
    np.multiply(w.v, w.k_ts, out=s)
    np.multiply(zc, w.kb_ts, out=tmp)
    s -= tmp  # s = κ Ts (ẋ - β z)
    np.multiply(zc, s, out=tmp)
    np.greater_equal(tmp, 0.0, out=grow)
    np.add(zc, s, out=lin)
    np.multiply(lin, zc, out=tmp)
    np.less(tmp, 0.0, out=cross)
    np.multiply(grow, zc, out=tmp)
    np.subtract(lin, tmp, out=arg)  # s where growing, z + s where shrinking
    np.tanh(arg, out=t)
    np.multiply(zc, t, out=tmp)
    tmp += 1.0
    np.add(zc, t, out=g)
    g /= tmp  # the growing branch
    np.subtract(t, lin, out=tmp)
    tmp *= cross
    tmp += lin  # the shrinking branch: z + s, or tanh(z + s) past 0
    np.subtract(g, tmp, out=g)
    g *= grow
    np.add(tmp, g, out=g)
    np.clip(g, -_Z_LIMIT, _Z_LIMIT, out=g)
    np.copyto(out, g)
    return out


class HysteresisWork:
    """Scratch buffers and constants of :func:`hysteresis_step` for states of one shape (n, H): the constants
    κ Ts and κ β Ts tiled to the shape, so that no operation broadcasts."""

    def __init__(self, shape: tuple[int, ...], kappa: np.ndarray, beta: np.ndarray, ts: float) -> None:
        k_ts = np.asarray(kappa, float) * ts
        self.k_ts = np.ascontiguousarray(np.broadcast_to(k_ts, shape))
        self.kb_ts = np.ascontiguousarray(np.broadcast_to(k_ts * np.asarray(beta, float), shape))
        self.s, self.lin, self.arg, self.t, self.g, self.tmp, self.z, self.v = (np.empty(shape) for _ in range(8))
        self.grow, self.cross = np.empty(shape, dtype=bool), np.empty(shape, dtype=bool)
