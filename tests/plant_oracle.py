"""The NumPy implementations the compiled plant kernels (:mod:`mr_env.plants.kernels`) replaced, kept as the
tests' oracle: the kernels must give bitwise their numbers (``tests/test_plant_kernels.py``)."""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from mr_env.plants.hysteresis import _Z_LIMIT
from mr_env.plants.linear_block import LinearBlock


def hysteresis_step(z: np.ndarray, v: np.ndarray, kappa: np.ndarray, beta: np.ndarray, ts: float) -> np.ndarray:
    """One sample of the hysteresis units in NumPy ufuncs (branch-free): states ``z`` (n, H), velocity ``v`` (n, 1)."""
    w = _Work(z.shape, kappa, beta, ts)
    s, lin, arg, t, g, tmp, grow, cross = w.s, w.lin, w.arg, w.t, w.g, w.tmp, w.grow, w.cross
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
    return g


class _Work:
    """Scratch buffers and constants of :func:`hysteresis_step` for states of one shape (n, H): the constants
    κ Ts and κ β Ts tiled to the shape, so that no operation broadcasts."""

    def __init__(self, shape: tuple[int, ...], kappa: np.ndarray, beta: np.ndarray, ts: float) -> None:
        k_ts = np.asarray(kappa, float) * ts
        self.k_ts = np.ascontiguousarray(np.broadcast_to(k_ts, shape))
        self.kb_ts = np.ascontiguousarray(np.broadcast_to(k_ts * np.asarray(beta, float), shape))
        self.s, self.lin, self.arg, self.t, self.g, self.tmp, self.z, self.v = (np.empty(shape) for _ in range(8))
        self.grow, self.cross = np.empty(shape, dtype=bool), np.empty(shape, dtype=bool)


def forced_from_memory(plant, coef, current, delta, scales=None, start=0, lag=None, block=None) -> np.ndarray:
    """:meth:`HammersteinPlant.forced_from_memory` in NumPy and SciPy (``lfilter``), updating ``lag`` and ``block``."""
    T = coef.shape[0]
    model = plant.model
    rho = model.rho
    if np.ndim(current) == 0:
        u = (float(current) * -np.expm1(np.arange(start + 1, start + T + 1) * math.log(rho)))[:, None]
    else:
        current = np.asarray(current, dtype=float)
        if lag is None:
            u = lfilter([1.0 - rho], [1.0, -rho], current, axis=0)
        else:
            u, lag[...] = lfilter([1.0 - rho], [1.0, -rho], current, axis=0, zi=lag)
    w = model.gated_output(coef, u)
    if scales is not None:
        scales = np.asarray(scales, dtype=float).reshape(-1, 2)
        w = scales[:, 1] * coef[..., 0] + scales[:, 0] * (w - coef[..., 0])
    return LinearBlock(plant.ts, plant.linear_params).simulate(w + delta, state=block)
