"""A plain discrete PID on the force error: the first baseline for the ESO-SMC and the RL agents.

Per sample, with ``e = F* - F`` (N) from the observation::

    D_k = α D_{k-1} + kd (e_k - e_{k-1}) / (Tf + Ts),       α = Tf / (Tf + Ts)
    v_k = kp e_k + I_k + D_k                                 (physical command, e.g. N)
    u_k = clip(v_k, action_low, action_high)
    I_{k+1} = I_k + Ts [ ki e_k + (u_k - v_k) / Tt ]

The derivative is filtered (``kd s / (Tf s + 1)``, backward Euler) and taken on the error, initialised
on the first error so there is no kick at reset. Anti-windup is back-calculation with tracking time
``Tt``: while the command saturates, the integrator is pulled back towards the admissible range.

:func:`pole_placement_gains` tunes it for the linear block: with ``G = K/(s² + a1 s + a0)`` the loop
``s (s² + a1 s + a0) + K (kd s² + kp s + ki)`` (filter neglected) gets all three poles at ``-ω``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.base import EnvInterface, ObservationPolicy, env_interface
from mr_env.env_config import OBS
from mr_env.plants.linear_block import LinearBlockParams

#: Default closed-loop pole for the pole-placement tuning (rad/s), see :meth:`PidPolicy.from_env`.
DEFAULT_PID_OMEGA = 3000.0


@dataclass(frozen=True)
class PidGains:
    """PID gains on the force error (physical units for a force command in N).

    Attributes:
        kp: proportional gain (N/N). ki: integral gain (N/(N·s)). kd: derivative gain (N·s/N).
        tf: derivative filter time constant (s), > 0.
        tt: back-calculation tracking time (s), > 0.
    """

    kp: float
    ki: float
    kd: float
    tf: float
    tt: float

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PID gain {name} must be a finite number >= 0, got {v!r}")
        for name in ("tf", "tt"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PID time constant {name} must be a positive number of seconds, got {v!r}")


def pole_placement_gains(params: LinearBlockParams, omega: float, filter_ratio: float = 10.0) -> PidGains:
    """PID gains placing the loop's three poles at ``-omega`` (rad/s) on the linear block.

    ``kd = (3ω - a1)/K``, ``kp = (3ω² - a0)/K``, ``ki = ω³/K``; the derivative filter is ``filter_ratio``
    times faster than ω (``Tf = 1/(filter_ratio ω)``) and the tracking time is ``Tt = sqrt(Ti Td)``
    (clamped to at least ``Tf``), the usual choice. Raises if ω is too slow for non-negative gains.
    """
    if not (math.isfinite(omega) and omega > 0):
        raise ValueError(f"omega must be a positive number of rad/s, got {omega!r}")
    K, a0, a1 = params.gain, params.a0, params.a1
    kp, ki, kd = (3 * omega**2 - a0) / K, omega**3 / K, (3 * omega - a1) / K
    if kp < 0 or kd < 0:
        raise ValueError(
            f"omega = {omega} rad/s is too slow to place all poles at -omega with non-negative gains "
            f"(needs omega >= {max(math.sqrt(a0 / 3), a1 / 3):.1f} rad/s)"
        )
    tf = 1.0 / (filter_ratio * omega)
    tt = max(math.sqrt((kp / ki) * (kd / kp)) if kp > 0 else tf, tf)
    return PidGains(kp=kp, ki=ki, kd=kd, tf=tf, tt=tt)


class PidPolicy(ObservationPolicy):
    """Discrete PID (filtered derivative, back-calculation anti-windup), SB3 ``predict`` protocol.

    State per row: ``[I, D, e_prev]`` (integrator and derivative in command units, previous error in N).

    Args:
        interface: the env interface (:func:`controllers.base.env_interface`).
        gains: :class:`PidGains` in the env's physical action unit per N of error.
    """

    state_dim = 3

    def __init__(self, interface: EnvInterface, gains: PidGains) -> None:
        super().__init__(interface)
        ts = interface.ts
        if gains.tt < ts:  # the discrete back-calculation I += (ts/tt)(u - v) overshoots for ts/tt > 1
            raise ValueError(f"tracking time tt = {gains.tt} s must be at least the sample time {ts} s")
        self.gains = gains
        self._alpha = gains.tf / (gains.tf + ts)
        self._beta = gains.kd / (gains.tf + ts)
        self._ki_ts = gains.ki * ts
        self._ts_tt = ts / gains.tt

    @classmethod
    def from_env(
        cls,
        env: Any,
        kp: float | None = None,
        ki: float | None = None,
        kd: float | None = None,
        tf: float | None = None,
        tt: float | None = None,
        omega: float = DEFAULT_PID_OMEGA,
    ) -> PidPolicy:
        """Build from an env's documented interface.

        Gains left as None come from :func:`pole_placement_gains` with ``omega`` (rad/s) on the env's
        ``linear_params``. The default ω = 3000 rad/s is four times the plant's 761 rad/s natural
        frequency (ω Ts = 0.3 at 10 kHz) and puts the derivative filter at 10 ω = 30000 rad/s, just
        inside the 31416 rad/s Nyquist limit; faster tunings track better without noise (ω = 4000 gives
        0.8 N RMSE on the Table I sine) but leave the filter above Nyquist. Explicit gains are in action
        units per N of error.
        """
        interface = env_interface(env)
        given = {"kp": kp, "ki": ki, "kd": kd, "tf": tf, "tt": tt}
        if any(v is None for v in given.values()):
            if interface.linear_params is None:
                raise ValueError("give kp, ki, kd, tf and tt explicitly: this env exposes no linear_params to tune on")
            tuned = pole_placement_gains(interface.linear_params, omega)
            given = {k: (getattr(tuned, k) if v is None else float(v)) for k, v in given.items()}
        return cls(interface, PidGains(**given))

    @property
    def _limits(self) -> tuple[float, float]:
        """Output limits of the PID (for the back-calculation anti-windup): the action range."""
        return self.interface.action_low, self.interface.action_high

    def _error(self, phys: np.ndarray) -> np.ndarray:
        """The error the PID acts on (N): the tracking error e = F* - F."""
        return phys[:, OBS.ERROR]

    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        state[rows, 0:2] = 0.0
        state[rows, 2] = self._error(phys)[rows]

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        if fresh is not None:
            self._reset_rows(phys, state, fresh)
        e = self._error(phys)
        g = self.gains
        state[:, 1] = self._alpha * state[:, 1] + self._beta * (e - state[:, 2])
        v = g.kp * e + state[:, 0] + state[:, 1]
        lo, hi = self._limits
        u = np.clip(v, lo, hi)
        state[:, 0] += self._ki_ts * e + self._ts_tt * (u - v)
        state[:, 2] = e
        return u
