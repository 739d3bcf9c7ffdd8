"""Offline simulation of the virtual rig (:mod:`mr_env.plants.rig`): whole tests from rest on a time grid, with
analytic or sampled piston motion (:func:`simulate`, :func:`simulate_sine`), by the rig's own fixed-step RK4
or by LSODA (``solve_ivp``, rtol 1e-6, max_step 1 ms), and the exact effective current of a held command
(:func:`effective_current`).

Sample convention (the rig's and the data sets'): ``force[k]`` is the force at ``t[k]``; ``current[k]`` is
commanded at ``t[k]`` and held until ``t[k+1]``, so ``force[k]`` depends on ``current[:k]`` only (through u)
and on ``x[k]``, ``v[k]`` directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from mr_env.plants.rig import BoucWenParams, _check_substeps, _Coef


class RigRun(NamedTuple):
    """Result of :func:`simulate_sine`: time (s), displacement (m), velocity (m/s), current (A), force (N)."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    current: np.ndarray
    force: np.ndarray


MotionInput = np.ndarray | Sequence[float] | Callable[[np.ndarray], np.ndarray]


def _motion_function(t: np.ndarray, x: MotionInput, name: str) -> Callable[[np.ndarray], np.ndarray]:
    """A function of time for ``x``: the callable itself, or linear interpolation of samples at ``t``.

    Linear because measured velocities are noisy: it never overshoots between samples.
    """
    if callable(x):
        return x
    arr = np.asarray(x, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[0] != t.shape[0]:
        raise ValueError(f"{name} must have shape (T,) or (T, n) with T = len(t) = {t.shape[0]}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if arr.ndim == 1:
        return lambda tq: np.interp(tq, t, arr)
    return lambda tq: np.stack([np.interp(tq, t, col) for col in arr.T], axis=-1)


def _check_time(t: np.ndarray) -> float:
    """Validate a uniform, increasing time grid; return its sample time (s)."""
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError("t must be a 1-D array of at least two times (s)")
    dt = np.diff(t)
    ts = float(np.median(dt))
    if not (ts > 0 and np.all(np.abs(dt - ts) <= 1e-3 * ts)):
        raise ValueError("t must be uniformly sampled and increasing (resample the test first)")
    return ts


def effective_current(
    current: np.ndarray, ts: float, eta: float | np.ndarray = BoucWenParams.eta, u0: float | np.ndarray = 0.0
) -> np.ndarray:
    """Exact effective current u (A) at the sample times, for commanded ``current`` (A) held per sample.

    u[0] = u0, u[k+1] = i[k] + (u[k] - i[k]) e^{-η ts}: a first-order filter (``scipy.signal.lfilter``).
    ``current`` has shape ``(T,)`` or ``(T, n)``; ``eta`` (s⁻¹) a scalar or one per column.
    """
    from scipy.signal import lfilter

    cur = np.asarray(current, dtype=float)
    cols = cur.reshape(cur.shape[0], -1)
    etas = np.broadcast_to(np.asarray(eta, dtype=float), cols.shape[1:])
    u0s = np.broadcast_to(np.asarray(u0, dtype=float), cols.shape[1:])
    u = np.empty_like(cols)
    for j in range(cols.shape[1]):
        e = math.exp(-float(etas[j]) * ts)
        nxt, _ = lfilter([1.0 - e], [1.0, -e], cols[:, j], zi=[e * float(u0s[j])])
        u[0, j] = u0s[j]
        u[1:, j] = nxt[:-1]
    return u.reshape(cur.shape)


def simulate(
    t: np.ndarray,
    x: MotionInput,
    v: MotionInput,
    current: float | np.ndarray,
    params: BoucWenParams | Sequence[BoucWenParams] | None = None,
    method: str = "rk4",
    noise_std: float = 0.0,
    rng: np.random.Generator | int | None = None,
    u0: float | np.ndarray = 0.0,
    substeps: int | None = None,
    progress: Callable[[int], object] | None = None,
) -> np.ndarray:
    """Simulate the rig offline from rest (y = z = 0, u = ``u0``); return the force (N) at the times ``t``.

    Args:
        t: uniform sample times (s), shape ``(T,)``.
        x, v: piston displacement (m) and velocity (m/s): arrays sampled at ``t`` (shape ``(T,)`` or
            ``(T, n)``; linearly interpolated between samples) or functions of a time array returning
            arrays of its shape (or its shape + ``(n,)``): analytic motion, preferred.
        current: commanded current (A), scalar or ``(T,)``/``(T, n)`` samples, each held until the next.
        params: as for :class:`BoucWenRig`; a sequence of n sets makes a batch of n.
        method: ``"rk4"`` (fixed step ≤ 100 µs, the rig's own integrator) or ``"lsoda"``
            (``solve_ivp``, rtol 1e-6, atol 1e-9 m, max_step 1 ms; the accurate offline reference).
        noise_std, rng: load-cell noise (N) added to the returned force, and its generator/seed.
        u0: initial effective current (A), scalar or ``(n,)``.
        substeps: RK4 substeps per sample (default: step ≤ 100 µs).
        progress: called with the number of samples done after each block (e.g. ``tqdm.update``).

    Returns:
        ``(T,)`` force for a single damper, ``(T, n)`` when any input is batched.
    """
    t = np.asarray(t, dtype=float)
    ts = _check_time(t)
    T = t.shape[0]
    xf, vf = _motion_function(t, x, "x"), _motion_function(t, v, "v")
    cur = np.asarray(current, dtype=float)
    if cur.ndim == 0:
        cur = np.full(T, float(cur))
    if cur.ndim not in (1, 2) or cur.shape[0] != T:
        raise ValueError(f"current must be a scalar or have shape (T,) or (T, n), T = {T}; got {cur.shape}")
    if not np.all(np.isfinite(cur)):
        raise ValueError("current contains NaN or inf")
    # Batch size from whichever input is 2-D (probing the motion functions at t[0]).
    batch = np.broadcast_shapes(cur.shape[1:], np.shape(xf(t[:1]))[1:], np.shape(vf(t[:1]))[1:])
    params = BoucWenParams() if params is None else params
    if not isinstance(params, BoucWenParams):  # one parameter set per damper also makes a batch
        params = list(params)
        batch = np.broadcast_shapes(batch, (len(params),))
    n = int(batch[0]) if batch else 1
    c = _Coef(params, n)
    cur = np.broadcast_to(cur.reshape(T, -1), (T, n))
    u = effective_current(cur, ts, c.eta, np.broadcast_to(np.asarray(u0, dtype=float), (n,)))
    if method == "rk4":
        force = _simulate_rk4(c, t, ts, xf, vf, cur, u, _check_substeps(ts, substeps), progress)
    elif method == "lsoda":
        force = _simulate_lsoda(c, t, ts, xf, vf, cur, u)
    else:
        raise ValueError(f"method must be 'rk4' or 'lsoda', got {method!r}")
    if noise_std:
        force = force + np.random.default_rng(rng).normal(0.0, float(noise_std), force.shape)
    return force if batch else force[:, 0]


def _grid_motion(f: Callable, tq: np.ndarray, n: int) -> np.ndarray:
    """Motion function ``f`` evaluated on the time grid ``tq`` (shape S), broadcast to S + (n,)."""
    a = np.asarray(f(tq), dtype=float)
    return np.broadcast_to(a if a.ndim > tq.ndim else a[..., None], (*tq.shape, n))


def _simulate_rk4(c: _Coef, t, ts, xf, vf, cur, u, m, progress) -> np.ndarray:
    T, n = cur.shape
    h, m2 = ts / m, 2 * m
    eta = np.asarray(c.eta, dtype=float)
    offs = np.arange(m2 + 1) * (0.5 * h)  # half-substep offsets within a sample
    decay = np.exp(-np.multiply.outer(offs, eta))  # (m2+1,) or (m2+1, n)
    decay = decay[:, None] if decay.ndim == 1 else decay
    chunk = max(64, 400_000 // ((m2 + 1) * n))  # bounds the block arrays to a few MB each
    y, z = np.zeros(n), np.zeros(n)
    force = np.empty((T, n))
    for start in range(0, T, chunk):
        stop = min(start + chunk, T)
        # Everything that does not depend on the state, vectorised over the block: u, coefficients and
        # motion at every half-substep (axes: sample, stage point, damper).
        tq = t[start:stop, None] + offs[None, :]
        xs, vs = _grid_motion(xf, tq, n), _grid_motion(vf, tq, n)
        i = cur[start:stop, None, :]
        g = c.at(i + (u[start:stop, None, :] - i) * decay[None])
        ga, w, gk = np.broadcast_arrays(*c.drive(g, xs, vs)[:3])
        ys, zs = np.empty((stop - start, n)), np.empty((stop - start, n))
        for k in range(stop - start):
            ys[k], zs[k] = y, z
            if start + k + 1 == T:
                break
            gak, wk, gkk, xk, vk = ga[k], w[k], gk[k], xs[k], vs[k]
            for s in range(m):
                j = 2 * s
                y, z = c.rk4(
                    h, y, z,
                    (gak[j], wk[j], gkk[j], xk[j], vk[j]),
                    (gak[j + 1], wk[j + 1], gkk[j + 1], xk[j + 1], vk[j + 1]),
                    (gak[j + 2], wk[j + 2], gkk[j + 2], xk[j + 2], vk[j + 2]),
                    np.copysign,
                )  # fmt: skip
        force[start:stop] = c.force(tuple(a[:, 0] for a in g), ys, zs, xs[:, 0], vs[:, 0])
        if progress is not None:
            progress(stop - start)
    return force


def _simulate_lsoda(c: _Coef, t, ts, xf, vf, cur, u) -> np.ndarray:
    from scipy.integrate import solve_ivp

    T, n = cur.shape
    eta = np.broadcast_to(np.asarray(c.eta, dtype=float), (n,))

    def rhs(tq: float, s: np.ndarray) -> np.ndarray:
        # u inside sample k relaxes exactly from u[k] towards the held current[k].
        k = min(max(int((tq - t[0]) / ts), 0), T - 1)
        uq = cur[k] + (u[k] - cur[k]) * np.exp(-eta * (tq - t[k]))
        y, z = s[:n], s[n:]
        tq1 = np.array([tq])
        d = c.drive(c.at(uq), _grid_motion(xf, tq1, n)[0], _grid_motion(vf, tq1, n)[0])
        r = c.rel(d, y, z)
        return np.concatenate([d[4] - r, c.zdot(r, z, np.copysign)])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.zeros(2 * n), method="LSODA", t_eval=t, rtol=1e-6, atol=1e-9, max_step=1e-3)
    if not sol.success:
        raise RuntimeError(f"LSODA failed: {sol.message}")
    return c.force(c.at(u), sol.y[:n].T, sol.y[n:].T, _grid_motion(xf, t, n), _grid_motion(vf, t, n))


def simulate_sine(
    amplitude: float,
    frequency: float,
    current: float | np.ndarray,
    duration: float,
    ts: float = 1e-4,
    params: BoucWenParams | Sequence[BoucWenParams] | None = None,
    method: str = "rk4",
    noise_std: float = 0.0,
    rng: np.random.Generator | int | None = None,
    u0: float | np.ndarray | None = None,
) -> RigRun:
    """The rig under x = X sin(2π f t) with analytic x, ẋ, from rest, sampled every ``ts`` s.

    ``amplitude`` X in m, ``frequency`` in Hz, ``duration`` in s. ``current`` (A): a scalar, an ``(n,)``
    array (n dampers, one constant current each: a batch) or ``(T,)``/``(T, n)`` samples. ``u0``
    defaults to the first commanded current (so constant-current tests have no current transient).
    ``force`` and ``current`` have shape ``(T,)`` or ``(T, n)``.
    """
    from mr_env.signals.excitation import SineExcitation

    exc = SineExcitation(amplitude, frequency)
    T = int(round(duration / ts)) + 1
    t = np.arange(T) * ts
    cur = np.asarray(current, dtype=float)
    if cur.ndim == 0:
        cur = np.full(T, float(cur))
    elif cur.ndim == 1 and cur.shape[0] != T:
        cur = np.broadcast_to(cur, (T, cur.shape[0]))  # one constant current per damper
    force = simulate(
        t, lambda tq: exc.evaluate(tq)[0], lambda tq: exc.evaluate(tq)[1], cur, params, method,
        noise_std, rng, cur[0] if u0 is None else u0,
    )  # fmt: skip
    x, v = exc.evaluate(t)
    return RigRun(t, x, v, np.array(cur), force)
