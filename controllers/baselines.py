"""Baselines beside the cascade controller, all on the coil current (``plant="hammerstein"`` or ``"rig"``).

* :class:`InverseOnlyPolicy` — open-loop feedforward: the force the linear block needs to output F*
  exactly, ``u_ff = (F*'' + a1 F*' + a0 F*) / K``, mapped to a current by the inverse RNN. No feedback.
* :class:`CurrentPidPolicy` — PID on the current. A damper's force grows with the current in the
  direction of the piston velocity, so the loop acts on ``e · sign(ẋ)`` and adds the result to a bias
  current; gains from the effective force gain ``k_f`` (N/A).
* :class:`ClippedOptimalPolicy` — the clipped-optimal (on/off) law of Dyke et al. 1996, the standard
  semi-active force-tracking law: ``i = I_max · H((F* - F) · F)``.
* :class:`ConstantCurrentPolicy` — the passive damper at a fixed current (0 A: "passive-off", I_max:
  "passive-on").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import ObservationPolicy
from controllers.cascade import Model, RnnBank, check_model, current_interface
from controllers.pid import PidGains, PidPolicy
from controllers.registry import register_policy
from mr_env.env_config import OBS


class InverseOnlyPolicy(ObservationPolicy):
    """Open-loop inverse-model feedforward (see the module docstring). State: the inverse RNN's context.

    Args:
        env: a current-driven env; inverse: the inverse model (or a shipped name / path).
    """

    poolable = True  # built from the env's interface alone; rows computed on their own

    def __init__(self, env: Any, inverse: Model | str | Path = "inverse") -> None:
        interface, self.current_max = current_interface(env)
        super().__init__(interface)
        p = interface.linear_params
        self._a0, self._a1, self._K = float(p.a0), float(p.a1), float(p.gain)
        self.inverse = RnnBank(check_model(inverse, interface.ts, "inverse", self.current_max))
        self.state_dim = self.inverse.state_dim

    @classmethod
    def from_env(cls, env: Any, inverse: Model | str | Path = "inverse") -> InverseOnlyPolicy:
        return cls(env, inverse)

    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        state[rows] = 0.0

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        if fresh is not None:
            self._reset_rows(phys, state, fresh)
        u_ff = (phys[:, OBS.REF_ACC] + self._a1 * phys[:, OBS.REF_RATE] + self._a0 * phys[:, OBS.REF]) / self._K

        def fill(inp: np.ndarray) -> None:
            inp[:, 0] = u_ff
            inp[:, 1:] = phys[:, OBS.X : OBS.V + 1]

        return np.minimum(np.maximum(self.inverse.step(state, fill), 0.0), self.current_max)


#: Effective force gain of the RD-8041-1 around 0.131 m/s (N/A): F(1 A) - F(0 A) ≈ 1.2 kN.
DEFAULT_FORCE_GAIN = 1200.0


class CurrentPidPolicy(PidPolicy):
    """PID on the coil current acting on ``e · sign(ẋ)`` around a bias current (A).

    Gains default to an integral-dominant tuning on the effective gain ``force_gain`` k_f (N/A): with the
    damper as ``k_f G(s)``, ``ki = omega_c / k_f`` puts the integral loop's crossover at ``omega_c`` (rad/s),
    well below G(s)'s 761 rad/s; ``kp = 0.2 / k_f``; no derivative (the measured force is not smooth).
    """

    poolable = True  # built from the env's interface alone; rows computed on their own

    def __init__(self, env: Any, gains: PidGains, bias: float) -> None:
        interface, self.current_max = current_interface(env)
        super().__init__(interface, gains)
        self.bias = float(bias)

    @classmethod
    def from_env(
        cls, env: Any, force_gain: float = DEFAULT_FORCE_GAIN, omega_c: float = 300.0, bias: float | None = None
    ) -> CurrentPidPolicy:
        """Build from a current-driven env; ``bias`` defaults to I_max / 2 (A)."""
        _, current_max = current_interface(env)
        if not (np.isfinite(force_gain) and force_gain > 0 and np.isfinite(omega_c) and omega_c > 0):
            raise ValueError(f"force_gain (N/A) and omega_c (rad/s) must be positive, got {force_gain!r}, {omega_c!r}")
        b = 0.5 * current_max if bias is None else float(bias)
        # the PID's output is the current offset from the bias, limited to [-bias, I_max - bias]
        gains = PidGains(kp=0.2 / force_gain, ki=omega_c / force_gain, kd=0.0, tf=1e-3, tt=1e-3)
        return cls(env, gains, b)

    def _error(self, phys: np.ndarray) -> np.ndarray:
        return phys[:, OBS.ERROR] * np.sign(phys[:, OBS.V])

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        return self.bias + super()._command(phys, state, fresh)

    @property
    def _limits(self) -> tuple[float, float]:
        return -self.bias, self.current_max - self.bias


class ConstantCurrentPolicy(ObservationPolicy):
    """A passive damper: the same current (A) at every step (no state)."""

    state_dim = 0

    def __init__(self, env: Any, current: float) -> None:
        interface, current_max = current_interface(env)
        super().__init__(interface)
        if not (0.0 <= float(current) <= current_max):
            raise ValueError(f"current must lie in [0, I_max = {current_max:g}] A, got {current!r}")
        self.current = float(current)

    @classmethod
    def from_env(cls, env: Any, current: float = 0.0) -> ConstantCurrentPolicy:
        return cls(env, current)

    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        pass

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        return np.full(phys.shape[0], self.current)


class ClippedOptimalPolicy(ObservationPolicy):
    """The clipped-optimal law (Dyke, Spencer, Sain, Carlson 1996): ``i = I_max · H((F* - F) · F)``.

    When the measured force F must grow in magnitude to reach F* (``(F* - F) F > 0``) the coil gets
    I_max, otherwise 0 A. ``H`` is the Heaviside step (``H(0) = 0``). No state, no model.

    Args:
        env: a current-driven env (``plant="hammerstein"`` or ``"rig"``).
    """

    state_dim = 0

    def __init__(self, env: Any) -> None:
        interface, self.current_max = current_interface(env)
        super().__init__(interface)

    @classmethod
    def from_env(cls, env: Any) -> ClippedOptimalPolicy:
        return cls(env)

    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        pass

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        on = phys[:, OBS.ERROR] * phys[:, OBS.FORCE] > 0.0
        return np.where(on, self.current_max, 0.0)


register_policy(
    "clipped-optimal", ClippedOptimalPolicy.from_env, family="controllers", description="Dyke et al. 1996 on/off law"
)
register_policy(
    "inverse", InverseOnlyPolicy.from_env, family="controllers", description="open-loop feedforward", cost=6.0
)
register_policy("pid", CurrentPidPolicy.from_env, family="controllers", description="PID on e·sign(ẋ)")
register_policy(
    "passive-off", lambda env: ConstantCurrentPolicy.from_env(env, 0.0), family="controllers", description="0 A"
)
register_policy(
    "passive-on",
    lambda env: ConstantCurrentPolicy.from_env(env, current_interface(env)[1]),
    family="controllers",
    description="I_max",
)
