"""The virtual test rig (modified Bouc–Wen, RIG.md) as the env's plant: true model mismatch.

Every model-based controller in this project is built on the identified Hammerstein model; running it
on ``plant="rig"`` measures what identification error costs, as a test on the real damper would.
The lumped disturbance δ enters as in eq. (3): through the linear block G(s), added to the rig's force.

``perturbation`` p makes the rig itself differ from its nominal parameters (RIG.md's set, which the shipped
Hammerstein model was identified on): every Bouc–Wen parameter of
:data:`~mr_env.plants.rig.PERTURBABLE` is multiplied by its own factor drawn uniformly in [1 - p, 1 + p],
per damper and per episode from the env's episode generator (after every other draw of the row, see
:mod:`mr_env.episode`), or once for all episodes from ``perturbation_seed``. Plant variation (yield and
viscosity scales) applies on top of the perturbed parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from mr_env.plants.base import CURRENT_CONTINUOUS, CurrentPlant, ResponseCache
from mr_env.plants.linear_block import LinearBlock, LinearBlockParams
from mr_env.plants.rig import PERTURBABLE, BoucWenParams, BoucWenRig

#: Perturbations are accepted in [0, PERTURBATION_MAX): every factor stays above 0.1.
PERTURBATION_MAX = 0.9


def check_perturbation(perturbation: Any) -> float:
    """``perturbation`` as a float; ``ValueError`` unless it is a finite number in [0, 0.9)."""
    if isinstance(perturbation, bool) or not isinstance(perturbation, (int, float, np.integer, np.floating)):
        value = math.nan
    else:
        value = float(perturbation)
    if not (math.isfinite(value) and 0.0 <= value < PERTURBATION_MAX):
        raise ValueError(
            f"perturbation must be a finite number in [0, {PERTURBATION_MAX:g}) (the relative half-width of the "
            f"factors on the Bouc–Wen parameters, drawn in [1 - p, 1 + p]); got {perturbation!r}"
        )
    return value


def check_perturbation_seed(seed: Any) -> int | None:
    """``seed`` as an int, or None; ``ValueError`` unless it is None or a non-negative integer."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"perturbation_seed must be None or a non-negative int, got {seed!r}")
    return int(seed)


class RigPlant(CurrentPlant):
    """The Bouc–Wen rig driven by the coil current (A), batched.

    The current is held over each sample (the rig's effective current follows it with its first-order
    lag); the piston motion is interpolated linearly between both ends of the sample inside the RK4
    substeps. Plant variation scales α(u) (yield) and c0(u), c1(u) (viscosity) per damper; a perturbation
    multiplies the Bouc–Wen parameters first.

    Args:
        ts: sample time (s).
        current_max: I_max in A, in (0, 2].
        params: the nominal Bouc–Wen parameters (default RIG.md's set).
        substeps: RK4 substeps per sample (default: step ≤ 100 µs).
        linear: the G(s) that δ passes through and that controllers may assume (default eq. 1).
        perturbation: relative half-width p (dimensionless) in [0, 0.9), default 0 (the nominal rig, bitwise).
            Each parameter of :data:`~mr_env.plants.rig.PERTURBABLE` (αa, αb, αc in N/m, N/(m·A), N/(m·A²);
            c0a, c1a in N·s/m and c0b, c1b in N·s/(m·A); k0, k1 in N/m; β, γ in m⁻ⁿ; A; η in s⁻¹) is
            multiplied by an independent factor uniform in [1 - p, 1 + p]; n and x0 stay nominal, and
            k0 = 0 (nominal) stays 0. Without ``perturbation_seed`` the factors are drawn for every damper
            at every reset from the env's episode generator (:meth:`draw_param_factors`: same seed, same
            rig); the feasible band and reachable references are computed with them.
        perturbation_seed: None (default: factors drawn per episode), or an int k: one fixed perturbed rig,
            its factors drawn once from ``np.random.default_rng(k)`` (the same rig every episode and row).
            Ignored when ``perturbation`` is 0.

    Attributes:
        nominal_params: the parameters before the perturbation.
        params: the parameters every episode starts from: ``nominal_params``, or the fixed perturbed rig.
        fixed_factors: the fixed rig's factors (order of ``PERTURBABLE``), else None.
        n_param_factors: extra columns the env appends to the plant scales at every reset (the drawn
            factors; 0 unless the perturbation is drawn per episode).
    """

    def __init__(
        self,
        ts: float,
        current_max: float = CURRENT_CONTINUOUS,
        params: BoucWenParams | None = None,
        substeps: int | None = None,
        linear: LinearBlockParams | None = None,
        perturbation: float = 0.0,
        perturbation_seed: int | None = None,
    ) -> None:
        super().__init__(ts, current_max)
        self.perturbation = check_perturbation(perturbation)
        self.perturbation_seed = check_perturbation_seed(perturbation_seed)
        self.nominal_params = params or BoucWenParams()
        self.fixed_factors: np.ndarray | None = None
        self.params = self.nominal_params
        self.n_param_factors = 0
        if self.perturbation > 0.0:
            if self.perturbation_seed is None:
                self.n_param_factors = len(PERTURBABLE)
            else:
                self.fixed_factors = self.draw_param_factors(np.random.default_rng(self.perturbation_seed))
                self.params = self.nominal_params.perturbed(self.fixed_factors)
        self.substeps = substeps
        self.linear_params = linear or LinearBlockParams()
        self._cache = ResponseCache()
        self.configure(1)

    def configure(self, n: int) -> None:
        self.n = int(n)
        self.rig = BoucWenRig(self.ts, self.params, self.n, self.substeps)
        self.block = LinearBlock(self.ts, self.linear_params, self.n)  # δ through G(s)
        self._row_params = [self.params] * self.n

    def draw_param_factors(self, rng: np.random.Generator) -> np.ndarray:
        """One damper's perturbation factors (dimensionless, order of ``PERTURBABLE``), each uniform in
        [1 - p, 1 + p]: one ``rng.uniform`` call of ``len(PERTURBABLE)`` draws."""
        p = self.perturbation
        return rng.uniform(1.0 - p, 1.0 + p, len(PERTURBABLE))

    def params_for(self, scales: Sequence[float] | np.ndarray) -> BoucWenParams:
        """The parameters of a damper with plant scales ``(yield, viscosity[, factors...])``: ``params``
        perturbed by the factors (when given), then scaled."""
        s = np.asarray(scales, dtype=float).ravel()
        base = self.params if s.size == 2 else self.params.perturbed(s[2:])
        return base.scaled(s[0], s[1])

    @property
    def row_params(self) -> tuple[BoucWenParams, ...]:
        """The parameters each damper runs with this episode (perturbed and scaled)."""
        return tuple(self._row_params)

    def reset(self, rows: np.ndarray, scales: np.ndarray | None = None) -> None:
        """Put dampers ``rows`` at rest; ``scales`` (len(rows), 2 + ``n_param_factors``): yield, viscosity and
        the drawn perturbation factors, per row (None: keep the rows' parameters)."""
        rows = np.atleast_1d(np.asarray(rows))
        idx = np.arange(self.n)[rows]
        if scales is not None:
            scales = np.asarray(scales, dtype=float).reshape(idx.size, -1)
            for r, s in zip(idx, scales, strict=True):
                self._row_params[r] = self.params_for(s)
            self.rig.set_params(self._row_params[0] if self.n == 1 else list(self._row_params))
        self.rig.y[rows] = 0.0
        self.rig.z[rows] = 0.0
        self.rig.u[rows] = 0.0
        self.rig.force_true[idx] = [-self._row_params[r].k1 * self._row_params[r].x0 for r in idx]
        self.block.z[rows] = 0.0

    @property
    def force(self) -> np.ndarray:
        return self.rig.force_true + self.block.force

    def step(self, action, delta, x0, v0, x1, v1) -> np.ndarray:
        return self.rig.step(action, x0, v0, x1, v1) + self.block.step(0.0, delta)

    def step_scalar(self, action: float, delta: float, x0: float, v0: float, x1: float, v1: float) -> float:
        return self.rig.step_scalar(action, x0, v0, x1, v1) + self.block.step_scalar(0.0, delta)

    def _simulate(self, current: np.ndarray, x: np.ndarray, v: np.ndarray, scales: np.ndarray) -> np.ndarray:
        m = current.shape[1]
        params = [self.params_for(s) for s in scales]
        rig = BoucWenRig(self.ts, params if m > 1 else params[0], m, self.substeps)
        force = np.empty((current.shape[0] + 1, m))
        force[0] = rig.force_true
        for k in range(current.shape[0]):
            force[k + 1] = rig.step(current[k], x[k], v[k], x[k + 1], v[k + 1])
        return force

    def response(
        self, current: np.ndarray, x: np.ndarray, v: np.ndarray, delta: np.ndarray, scales: np.ndarray | None = None
    ) -> np.ndarray:
        """Force (T + 1, m) from rest for currents (T, m), motion (T + 1, m) and δ (T, m); see the Plant protocol."""
        current = np.asarray(current, dtype=float)
        m = current.shape[1]
        scales = np.ones((m, 2)) if scales is None else np.asarray(scales, dtype=float).reshape(m, -1)
        # the key includes the motion's end sample through x, v of length T + 1
        force = self._cache.columns(current, np.asarray(x, float), np.asarray(v, float), self._simulate, scales)
        force = force.copy()
        force[1:] += LinearBlock(self.ts, self.linear_params).simulate(delta)
        return force
