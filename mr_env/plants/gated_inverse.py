"""The inverse model matched to the gated forward model: (force N, x m, ẋ m/s) -> coil current (A)
(:class:`GatedInverse`, file format ``mrdamper-gated-inverse``) and its batched stepping
(:class:`GatedInverseStepper`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from mr_env.plants.gated import (
    FORMAT_VERSION,
    N_BASIS,
    GatedModel,
    GatedStepper,
    _Sequences,
    _solve_current,
    _Stepping,
)
from mr_env.plants.model_file import SignalSpec, register_format

INVERSE_FORMAT = "mrdamper-gated-inverse"


class GatedInverse(_Sequences):
    """The inverse model matched to a :class:`GatedModel`: (force N, x m, ẋ m/s) -> coil current (A).

    For a constant effective current c = u / i_s the forward model's force is F = G*a0 + c G*a1 + c² G*a2
    (G(s) is linear and the memory does not depend on the current). The inverse runs the forward model's
    memory on the motion, filters the three coefficient sequences through G(s), and solves that quadratic
    for the u in [0, I_max] whose force is closest to the measured (or desired) one. Where the damper's
    band F(I_max) - F(0) is narrow, at velocity reversal and at rest, the force says little about the
    current; there the estimate moves towards the new solution only by κ = Δ² / (Δ² + D²) per sample
    (Δ the band width in N, D :attr:`hold_force`, identified on the training data), and holds otherwise.
    The output is the current, clipped to [0, ``current_max``].

    Args:
        forward: the matched forward model.
        hold_force: D (N).
        current_max: the upper clip (A); default the forward model's identified range.
        metadata: free information (identification record, validation).
    """

    kind = "inverse"

    def __init__(
        self,
        forward: GatedModel,
        hold_force: float,
        current_max: float | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(forward, GatedModel):
            raise ValueError(f"GatedInverse needs a GatedModel, got {forward!r}")
        if not (math.isfinite(hold_force) and hold_force > 0):
            raise ValueError(f"hold_force must be a positive number of newtons, got {hold_force!r}")
        self.forward = forward
        self.hold_force = float(hold_force)
        self.current_max = float(forward.current_range[1] if current_max is None else current_max)
        if not 0 < self.current_max:
            raise ValueError(f"current_max must be positive (A), got {current_max!r}")
        self.ts = forward.ts
        self.current_range = (0.0, self.current_max)
        self.linear_block = None
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.source: str | None = None
        self.inputs = (SignalSpec("force", "N"), SignalSpec("displacement", "m"), SignalSpec("velocity", "m/s"))
        self.output = SignalSpec("current", "A")

    @property
    def hidden(self) -> tuple[int, ...]:
        return self.forward.hidden

    @property
    def state_dim(self) -> int:
        """Per copy: the memory z (H), the G(s) states of the three coefficients (6), the estimate u (1)."""
        return self.forward.n_hidden + 2 * N_BASIS + 1

    @property
    def n_params(self) -> int:
        return self.forward.n_params + 1

    def with_current_max(self, current_max: float) -> GatedInverse:
        """The same inverse clipping at ``current_max`` (A) (e.g. an env's I_max)."""
        return GatedInverse(self.forward, self.hold_force, current_max, self.metadata)

    def stepper(self, n: int) -> GatedInverseStepper:
        return GatedInverseStepper(self, n)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": INVERSE_FORMAT,
            "format_version": FORMAT_VERSION,
            "kind": self.kind,
            "ts": self.ts,
            "hold_force": self.hold_force,
            "current_max": self.current_max,
            "forward": self.forward.to_dict(),
            "metadata": self.metadata,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> GatedInverse:
        where = f"{source}: "
        for key in ("hold_force", "forward"):
            if key not in d:
                raise ValueError(f"{where}gated inverse model file lacks the field {key!r}")
        if d.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"{where}format_version {d.get('format_version')!r} is not supported (expected {FORMAT_VERSION})"
            )
        if not isinstance(d["forward"], Mapping):
            raise ValueError(f"{where}field 'forward' must be a forward model object")
        forward = GatedModel.from_dict(d["forward"], source=f"{source} (forward)")
        try:
            model = cls(forward, float(d["hold_force"]), d.get("current_max"), d.get("metadata"))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}{exc}") from None
        model.source = source
        return model

    def __repr__(self) -> str:
        return f"GatedInverse(hold_force={self.hold_force:g} N, 0-{self.current_max:g} A, {self.forward!r})"


class GatedInverseStepper(_Stepping):
    """Batched stepping of a :class:`GatedInverse`: fill :attr:`inputs` (n, 3) with (F_k, x_k, ẋ_k), then
    :meth:`step` gives the current (n,) in A. State per copy: [z (H), G(s) states of a0, a1, a2 (6), u]."""

    def __init__(self, model: GatedInverse, n: int) -> None:
        from mr_env.plants.linear_block import LinearBlock, LinearBlockParams

        self.model = model
        self.n = int(n)
        fwd = model.forward
        self._fwd = GatedStepper(fwd, self.n)
        lb = LinearBlockParams(**fwd.linear_block) if fwd.linear_block else LinearBlockParams()
        self._g = LinearBlock(fwd.ts, lb, N_BASIS * self.n)
        self._u = np.zeros(self.n)
        self._cmax = model.current_max / fwd.scales["current"]
        self._is = fwd.scales["current"]
        self._d2 = model.hold_force**2
        self.inputs = np.zeros((self.n, 3))
        self.state_dim = model.state_dim
        self._H = fwd.n_hidden

    def _g_rows(self, rows) -> np.ndarray:
        idx = np.arange(self.n)[rows]
        return np.concatenate([j * self.n + idx for j in range(N_BASIS)])

    def reset(self, rows: np.ndarray | slice = slice(None)) -> None:
        self._fwd.reset(rows)
        self._g.z[self._g_rows(rows)] = 0.0
        self._u[rows] = 0.0

    def step(self) -> np.ndarray:
        fw = self._fwd.inputs
        fw[:, 1:] = self.inputs[:, 1:]
        self._fwd.step()
        a = self._fwd.basis_coefficients
        fa = self._g.step(a.T.reshape(-1)).reshape(N_BASIS, self.n)  # G * a_j: force-level coefficients
        cm = self._cmax
        band = cm * (fa[1] + cm * fa[2])  # F(I_max) - F(0) for the present motion (N)
        u_new = _solve_current(fa, self.inputs[:, 0], 1.0 / self._is, self.model.current_max)
        kappa = band * band / (band * band + self._d2)
        self._u += kappa * (u_new - self._u)
        return self._u

    def get_state(self, out: np.ndarray, rows: slice | None = None) -> None:
        rows = slice(0, self.n) if rows is None else rows
        H = self._H
        out[:, :H] = self._fwd._z[rows]
        gz = self._g.z[self._g_rows(rows)].reshape(N_BASIS, -1, 2)
        out[:, H : H + 2 * N_BASIS] = gz.transpose(1, 0, 2).reshape(gz.shape[1], -1)
        out[:, H + 2 * N_BASIS] = self._u[rows]

    def set_state(self, state: np.ndarray, rows: slice | None = None) -> None:
        rows = slice(0, self.n) if rows is None else rows
        H = self._H
        self._fwd._z[rows] = state[:, :H]
        m = state.shape[0]
        gz = state[:, H : H + 2 * N_BASIS].reshape(m, N_BASIS, 2).transpose(1, 0, 2).reshape(-1, 2)
        self._g.z[self._g_rows(rows)] = gz
        self._u[rows] = state[:, H + 2 * N_BASIS]


register_format(INVERSE_FORMAT, lambda d, path: GatedInverse.from_dict(d, source=f"model file {path}"))
