"""The controllers' single-observation step compiled (Numba ``njit``, cached on disk).

Issue 26's decision covers the cascade's single-observation path: :meth:`CascadePolicy.predict
<controllers.cascade.CascadePolicy.predict>` on one observation (a user's single-env loop) is one call of
:func:`cascade_one`, in place of some forty Python-level float operations and list builds per step. It is the
plain-float path it replaced (kept as the tests' oracle, ``tests/cascade_oracle.py``) operation for operation:
the gated model's memory (:class:`~mr_env.plants.gated_scalar.ScalarGatedStep`, libm's ``tanh`` as Python's
``math.tanh``, its sums in order), the ESO's update (:meth:`ExtendedStateObserver.update_one
<controllers.eso.ExtendedStateObserver.update_one>`), the sliding-mode law (:meth:`SlidingModeLaw.command_one
<controllers.smc.SlidingModeLaw.command_one>`), the static inverse
(:func:`~mr_env.plants.gated_scalar.solve_current_scalar`) and the inner loop; bitwise on Python 3.11 (from 3.12,
Python's ``sum`` of floats compensates, and the plain-float path rounds its three sums differently).

Every kernel is self-contained (Numba's cache checks only the file of the function it compiled). The constants
travel in one float64 array (:func:`cascade_constants`: one argument to type per call instead of a dozen).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Layout of :func:`cascade_one`'s ``consts`` (then 8 observation scales, the ESO's A_d (9, row-major), B_d (3),
#: L (3), the output layer's Px (3), Pv (3), then κ Ts (H), κ β Ts (H) and Q (3 × 2H, row-major))
CASCADE_CONSTS = ("mid", "half", "eso_gain", "law_gain", "rho", "inv_is", "current_max", "cmax", "hold2", "inner",
                  "c", "eps", "m", "phi", "sign", "a0_over_k", "a1", "z_limit")  # fmt: skip
_SCALES = len(CASCADE_CONSTS)
_AD, _BD, _L, _PX, _PV, _UNITS = _SCALES + 8, _SCALES + 17, _SCALES + 20, _SCALES + 23, _SCALES + 26, _SCALES + 29

#: :func:`cascade_one`'s status: a command, a non-finite observation, a non-finite state (not fresh), a
#: non-finite command
OK, BAD_OBSERVATION, BAD_STATE, BAD_COMMAND = 0, 1, 2, 3


def cascade_constants(values: dict[str, float], scales, ad, bd, gain_l, px, pv, k_ts, kb_ts, q) -> np.ndarray:
    """Pack :func:`cascade_one`'s constants (SI) into one contiguous float64 array."""
    head = [float(values[name]) for name in CASCADE_CONSTS]
    parts = [np.asarray(p, dtype=float).ravel() for p in (scales, ad, bd, gain_l, px, pv, k_ts, kb_ts, q)]
    if parts[0].size != 8 or parts[1].size != 9 or any(p.size != 3 for p in parts[2:6]):
        raise ValueError("cascade constants: 8 observation scales, a 3 × 3 A_d, and B_d, L, Px, Pv of 3 each")
    if not (parts[6].size == parts[7].size and parts[8].size == 6 * parts[6].size):
        raise ValueError("cascade constants: κ Ts and κ β Ts of H each and Q of 3 × 2H")
    return np.ascontiguousarray(np.concatenate([np.array(head), *parts]))


@njit(cache=True)
def cascade_one(obs, state, fresh, k):  # pragma: no cover - compiled (the tests run it)
    """One step of the cascade for one observation ``obs`` (8,) (float32, the env's scaled entries) from ``state``
    (1, 8 + H) (updated in place, :class:`~controllers.cascade.CascadePolicy`'s layout [ẑ (3) | memory (H) | u |
    a_{k-1} (3) | started]); ``fresh``: the episode starts here. ``k``: :func:`cascade_constants`. Returns (status,
    normalised action): the status :data:`OK`, or why there is no command (the state is then untouched)."""
    for j in range(8):
        if not math.isfinite(obs[j]):
            return BAD_OBSERVATION, 0.0
    row = state[0]
    H = row.size - 8
    if not fresh:
        for j in range(row.size):
            if not math.isfinite(row[j]):
                return BAD_STATE, 0.0
    sc = _SCALES
    ref_rate, ref_acc = obs[1] * k[sc + 1], obs[2] * k[sc + 2]
    force, error, x, v = obs[3] * k[sc + 3], obs[4] * k[sc + 4], obs[5] * k[sc + 5], obs[6] * k[sc + 6]
    prev = obs[7] * k[sc + 7] + k[0]
    current_max, z_limit = k[6], k[17]
    new = np.empty(H)
    if fresh:
        z0, z1, z2 = force / k[3], 0.0, 0.0
        for j in range(H):
            new[j] = 0.0
        u, p0, p1, p2 = 0.0, 0.0, 0.0, 0.0
        i = 0.0  # no memory yet: 0 A
    else:
        # the gated model's memory (ScalarGatedStep.step)
        u = (row[3 + H] - prev) * k[4] + prev
        for j in range(H):
            zj = row[3 + j]
            s = k[_UNITS + j] * v - k[_UNITS + H + j] * zj
            if zj * s >= 0.0:  # towards saturation: tanh(atanh z + s)
                t = math.tanh(s)
                n = (zj + t) / (1.0 + zj * t)
            else:
                n = zj + s
                if n * zj < 0.0:  # crossed 0: on the growing branch again
                    n = math.tanh(n)
            new[j] = z_limit if n > z_limit else (-z_limit if n < -z_limit else n)
        q = _UNITS + 2 * H
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        for j in range(2 * H):  # [z_new | z_old]
            zz = new[j] if j < H else row[3 + j - H]
            c0 += k[q + j] * zz
            c1 += k[q + 2 * H + j] * zz
            c2 += k[q + 4 * H + j] * zz
        c0 = c0 + x * k[_PX] + v * k[_PV]
        c1 = c1 + x * k[_PX + 1] + v * k[_PV + 1]
        c2 = c2 + x * k[_PX + 2] + v * k[_PV + 2]
        # the ESO (ExtendedStateObserver.update_one) on the model's w for the current applied
        c = u * k[5]
        w_prev = c0 + c * (c1 + c * c2)
        a = _AD
        zb0 = k[a] * row[0] + k[a + 1] * row[1] + k[a + 2] * row[2] + k[_BD] * w_prev
        zb1 = k[a + 3] * row[0] + k[a + 4] * row[1] + k[a + 5] * row[2] + k[_BD + 1] * w_prev
        zb2 = k[a + 6] * row[0] + k[a + 7] * row[1] + k[a + 8] * row[2] + k[_BD + 2] * w_prev
        innov = force - k[2] * zb0
        z0, z1, z2 = zb0 + k[_L] * innov, zb1 + k[_L + 1] * innov, zb2 + k[_L + 2] * innov
        if row[7 + H] > 0.5:  # a step ahead, linearly
            a0, a1, a2 = 2.0 * c0 - row[4 + H], 2.0 * c1 - row[5 + H], 2.0 * c2 - row[6 + H]
        else:
            a0, a1, a2 = c0, c1, c2
        p0, p1, p2 = c0, c1, c2
        # the sliding-mode law (SlidingModeLaw.command_one)
        gain = k[3]
        e_rate = ref_rate - gain * z1
        s = k[10] * error + e_rate
        if k[14] > 0.5:
            sw = float((s > 0.0) - (s < 0.0))
        else:
            sw = min(max(s / k[13], -1.0), 1.0)
        w_cmd = (k[10] * e_rate + ref_acc + k[11] * sw + k[12] * s) / gain + k[15] * force + k[16] * z1 - z2
        # the static inverse (solve_current_scalar) and the inner loop
        u_des = _solve_current(a0, a1, a2, w_cmd, k[5], current_max)
        width = k[7] * (a1 + k[7] * a2)
        width *= width
        i = u + (u_des - u) * (width / (width + k[8])) * k[9]
        i = 0.0 if i < 0.0 else (current_max if i > current_max else i)
        if not math.isfinite(i):
            return BAD_COMMAND, 0.0
    row[0], row[1], row[2] = z0, z1, z2
    for j in range(H):
        row[3 + j] = new[j]
    row[3 + H], row[4 + H], row[5 + H], row[6 + H] = u, p0, p1, p2
    row[7 + H] = 0.0 if fresh else 1.0
    act = (i - k[0]) / k[1]
    return OK, min(max(act, -1.0), 1.0)


@njit(cache=True)
def _solve_current(a0, a1, a2, w, inv_is, current_max):  # pragma: no cover - compiled
    """The u in [0, current_max] (A) minimising |a0 + a1 c + a2 c² − w|, c = u inv_is: the ends and the real roots,
    the first of the least error (:func:`~mr_env.plants.gated_scalar.solve_current_scalar`)."""
    cmax = current_max * inv_is
    cands = np.empty(4)
    cands[0], cands[1] = 0.0, cmax
    nc = 2
    if abs(a2) < 1e-12 * (abs(a1) + 1e-300):
        if a1 != 0.0:
            cands[2] = (w - a0) / a1
            nc = 3
    else:
        d = a1 * a1 - 4.0 * a2 * (a0 - w)
        sq = math.sqrt(d) if d > 0.0 else 0.0
        cands[2], cands[3] = (-a1 + sq) / (2.0 * a2), (-a1 - sq) / (2.0 * a2)
        nc = 4
    best, err = 0.0, math.inf
    for j in range(nc):
        c = cands[j]
        c = 0.0 if c < 0.0 else (cmax if c > cmax else c)
        e = abs(a0 + c * (a1 + c * a2) - w)
        if e < err:
            best, err = c, e
    return best / inv_is
