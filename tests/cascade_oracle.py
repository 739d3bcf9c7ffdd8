"""The cascade's single-observation path in plain Python floats, as it was before it was compiled
(:func:`controllers.kernels.cascade_one`): the tests' oracle (``tests/test_cascade_kernel.py``)."""

from __future__ import annotations

import math
import operator
from typing import Any

import numpy as np

from mr_env.plants.gated_scalar import ScalarGatedStep, solve_current_scalar


def predict_one(policy: Any, observation: np.ndarray, state: np.ndarray | None, episode_start: Any):
    """``CascadePolicy.predict`` on one observation, in floats (the steps of its batched ``_command``)."""
    obs = observation.tolist()
    if not all(map(math.isfinite, obs)):
        raise ValueError("observation contains NaN or inf (rows [0])")
    ref, ref_rate, ref_acc, force, error, x, v, prev = map(operator.mul, obs, policy._scale.tolist())
    prev += policy._mid
    state, fresh = policy._one_start(state, episode_start)
    row = state[0].tolist()
    if not fresh and not all(map(math.isfinite, row)):
        raise ValueError(
            f"{type(policy).__name__} state contains NaN or inf in rows [0]; "
            "pass state=None or episode_start=True for them to start fresh"
        )
    sc, lag = ScalarGatedStep(policy.forward), policy._lag
    if fresh:
        zhat, mem, u, ahead = [force / policy.law.params.gain, 0.0, 0.0], [0.0] * sc.n_hidden, 0.0, None
        prev_coef = [0.0] * 3
    else:
        mem, u, coef = sc.step(row[3:lag], row[lag], prev, x, v)
        c0, c1, c2 = coef
        c = u * sc.inv_is
        zhat = policy.observer.update_one(row[:3], force, c0 + c * (c1 + c * c2))
        if row[policy._started] > 0.5:
            o0, o1, o2 = row[policy._prev]
            ahead = [2.0 * c0 - o0, 2.0 * c1 - o1, 2.0 * c2 - o2]
        else:
            ahead = coef
        prev_coef = coef
    if ahead is None:
        i = 0.0  # no memory yet: 0 A
    else:
        w_cmd = policy.law.command_one(force, error, zhat[1], zhat[2], ref_rate, ref_acc)
        a0, a1, a2 = ahead
        u_des = solve_current_scalar(a0, a1, a2, w_cmd, sc.inv_is, policy.current_max)
        width = policy._cmax * (a1 + policy._cmax * a2)
        width *= width
        i = u + (u_des - u) * (width / (width + policy.hold_force**2)) * (policy._lam / (1.0 - policy._rho))
        i = 0.0 if i < 0.0 else (policy.current_max if i > policy.current_max else i)
    if not math.isfinite(i):
        raise FloatingPointError(f"{type(policy).__name__} produced a non-finite command in rows [0] (diverged state?)")
    state[0] = [*zhat, *mem, u, *prev_coef, 0.0 if fresh else 1.0]
    a = (i - policy._mid) / policy._half
    return np.array([min(max(a, -1.0), 1.0)], dtype=np.float32), state
