"""The gated forward model's single-observation fast path: one row of a :class:`~mr_env.plants.gated.GatedModel`
stepped in plain Python floats (:class:`ScalarGatedStep`) and its static inverse for one row
(:func:`solve_current_scalar`), for the controllers' single-env steps: the MPC's memory ahead of the present, and
the tests' oracle of the cascade's compiled single-observation step (:func:`controllers.kernels.cascade_one`, which
computes the same numbers).
"""

from __future__ import annotations

import math
import operator

from mr_env.plants.gated import GatedModel, output_weights
from mr_env.plants.hysteresis import _Z_LIMIT


class ScalarGatedStep:
    """One row of a :class:`GatedModel` stepped in plain Python floats (``math``, no NumPy).

    The single-observation fast path of the controllers: a NumPy call on a tiny array costs about a
    microsecond, and :class:`GatedStepper` makes some 30 of them per step. Same arithmetic as
    :class:`GatedStepper` up to rounding (the sums run in another order: about 1e-15 relative).
    """

    def __init__(self, model: GatedModel) -> None:
        Q, Px, Pv = output_weights(model)
        self.n_hidden = model.n_hidden
        self._k_ts = (model.kappa * model.ts).tolist()
        self._kb_ts = (model.kappa * model.ts * model.beta).tolist()
        self._Q = [row.tolist() for row in Q]
        self._Px, self._Pv = Px.tolist(), Pv.tolist()
        self._rho = model.rho
        self.inv_is = 1.0 / model.scales["current"]

    def step(self, z: list[float], u: float, i: float, x: float, v: float) -> tuple[list[float], float, list[float]]:
        """From memory ``z`` (H floats) and effective current ``u`` (A), one sample on current ``i`` (A) and the
        motion ``x`` (m), ``v`` (m/s) at its end: returns the new memory, the new u and the coefficients
        ``[a0, a1, a2]`` (N) of w = a0 + a1 c + a2 c², c = u / i_s."""
        u = (u - i) * self._rho + i
        new = []
        tanh = math.tanh
        for zj, k, kb in zip(z, self._k_ts, self._kb_ts, strict=True):
            s = k * v - kb * zj
            if zj * s >= 0.0:  # towards saturation: tanh(atanh z + s)
                t = tanh(s)
                n = (zj + t) / (1.0 + zj * t)
            else:
                n = zj + s
                if n * zj < 0.0:  # crossed 0: on the growing branch again
                    n = tanh(n)
            new.append(_Z_LIMIT if n > _Z_LIMIT else (-_Z_LIMIT if n < -_Z_LIMIT else n))
        zz = new + z
        (q0, q1, q2), (px0, px1, px2), (pv0, pv1, pv2) = self._Q, self._Px, self._Pv
        mul = operator.mul
        coef = [
            sum(map(mul, q0, zz)) + x * px0 + v * pv0,
            sum(map(mul, q1, zz)) + x * px1 + v * pv1,
            sum(map(mul, q2, zz)) + x * px2 + v * pv2,
        ]
        return new, u, coef


def solve_current_scalar(a0: float, a1: float, a2: float, w: float, inv_is: float, current_max: float) -> float:
    """:func:`_solve_current` for one row in floats: the u in [0, current_max] (A) minimising |w(u) - w| (the
    reference of the compiled cascade step's inverse, :func:`controllers.kernels.cascade_one`)."""
    cmax = current_max * inv_is
    cands = [0.0, cmax]
    if abs(a2) < 1e-12 * (abs(a1) + 1e-300):
        if a1 != 0.0:
            cands.append((w - a0) / a1)
    else:
        d = a1 * a1 - 4.0 * a2 * (a0 - w)
        sq = math.sqrt(d) if d > 0.0 else 0.0
        cands += [(-a1 + sq) / (2.0 * a2), (-a1 - sq) / (2.0 * a2)]
    best, err = 0.0, math.inf
    for c in cands:
        c = 0.0 if c < 0.0 else (cmax if c > cmax else c)
        e = abs(a0 + c * (a1 + c * a2) - w)
        if e < err:
            best, err = c, e
    return best / inv_is
