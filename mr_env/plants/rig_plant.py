"""The virtual test rig (modified Bouc–Wen, RIG.md) as the env's plant: true model mismatch.

Every model-based controller in this project is built on the identified Hammerstein model; running it
on ``plant="rig"`` measures what identification error costs, as a test on the real damper would.
The lumped disturbance δ enters as in eq. (3): through the linear block G(s), added to the rig's force.
"""

from __future__ import annotations

import numpy as np

from mr_env.plants.base import CURRENT_CONTINUOUS, CurrentPlant, ResponseCache
from mr_env.plants.linear_block import LinearBlock, LinearBlockParams
from mr_env.plants.rig import BoucWenParams, BoucWenRig


class RigPlant(CurrentPlant):
    """The Bouc–Wen rig driven by the coil current (A), batched.

    The current is held over each sample (the rig's effective current follows it with its first-order
    lag); the piston motion is interpolated linearly between both ends of the sample inside the RK4
    substeps. Plant variation scales α(u) (yield) and c0(u), c1(u) (viscosity) per damper.

    Args:
        ts: sample time (s).
        current_max: I_max in A, in (0, 2].
        params: Bouc–Wen parameters (default RIG.md's set).
        substeps: RK4 substeps per sample (default: step ≤ 100 µs).
        linear: the G(s) that δ passes through and that controllers may assume (default eq. 1).
    """

    def __init__(
        self,
        ts: float,
        current_max: float = CURRENT_CONTINUOUS,
        params: BoucWenParams | None = None,
        substeps: int | None = None,
        linear: LinearBlockParams | None = None,
    ) -> None:
        super().__init__(ts, current_max)
        self.params = params or BoucWenParams()
        self.substeps = substeps
        self.linear_params = linear or LinearBlockParams()
        self._cache = ResponseCache()
        self.configure(1)

    def configure(self, n: int) -> None:
        self.n = int(n)
        self.rig = BoucWenRig(self.ts, self.params, self.n, self.substeps)
        self.block = LinearBlock(self.ts, self.linear_params, self.n)  # δ through G(s)
        self._row_params = [self.params] * self.n

    def reset(self, rows: np.ndarray, scales: np.ndarray | None = None) -> None:
        rows = np.atleast_1d(np.asarray(rows))
        if scales is not None:
            scales = np.asarray(scales, dtype=float).reshape(-1, 2)
            for r, (ys, vs) in zip(np.arange(self.n)[rows], scales, strict=True):
                self._row_params[r] = self.params.scaled(ys, vs)
            self.rig.set_params(self._row_params[0] if self.n == 1 else list(self._row_params))
        self.rig.y[rows] = 0.0
        self.rig.z[rows] = 0.0
        self.rig.u[rows] = 0.0
        self.rig.force_true[rows] = -self.params.k1 * self.params.x0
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
        params = [self.params.scaled(*s) for s in scales]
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
        scales = np.ones((m, 2)) if scales is None else np.asarray(scales, dtype=float).reshape(m, 2)
        # the key includes the motion's end sample through x, v of length T + 1
        force = self._cache.columns(current, np.asarray(x, float), np.asarray(v, float), self._simulate, scales)
        force = force.copy()
        force[1:] += LinearBlock(self.ts, self.linear_params).simulate(delta)
        return force
