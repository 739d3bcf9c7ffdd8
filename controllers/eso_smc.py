"""The paper's controller: ESO-based sliding-mode force tracking (Section III-B), as an SB3-style policy.

Per sample ``t_k`` the policy

1. updates the ESO (:mod:`controllers.eso`) with the input actually applied over the last sample (the
   observation's ``PREV_ACTION``, de-normalised, so saturation cannot wind the observer up) and the
   measured force ``F_k``;
2. takes F*' and F*'' from the observation (``derivatives="exact"``, the paper's "ideal conditions") or
   from a tracking differentiator on F* (``derivatives="td"``, :mod:`controllers.differentiator`);
3. evaluates the sliding-mode law (:mod:`controllers.smc`) and normalises the command ``u`` (N).

State per row: ``[ẑ1, ẑ2, ẑ3]`` (ESO), followed by the TD's ``order`` states when ``derivatives="td"``.

Default gains (Ts = 1e-4 s) and why
-----------------------------------
* ``c = m = 6000 1/s``. With exact estimates the error obeys ``e'' + (c+m) e' + c m e = 0`` (poles -c,
  -m), and an error ℓ3 in the disturbance estimate leaves ``e ≈ K ℓ3 / (c m)``: ``c m`` should be as
  large as the sampling allows. Through the zero-order hold the loop (exact ZOH plant, this law) has the
  discrete poles, for c = m = ω: ω = 5000 → 0.69, 0.22; **6000 → 0.647, 0.015**; 7000 → 0.61, -0.20;
  8000 → 0.57, -0.43. 6000 is the fastest choice without a negative pole (ringing at the Nyquist
  frequency), with the second pole nearly dead-beat. (At 10000 the negative pole is at -0.92, and
  the loop goes unstable near 10500.)
* ``omega_o = 20000 rad/s`` (all three discrete poles at exp(-2) ≈ 0.135, about 3.3 times the
  control poles, the usual 3-5x rule). The observer runs on the exact discrete model, so its speed is
  bounded by measurement noise, not stability — and the paper's study has none. Its lag on a changing
  δ scales like ``3 |δ'| / ω_o`` (|δ'| ≤ 1000 N/s for eq. 22), and with it the step error in Table I:
  0.0089 N max at ω_o = 10000 (just under the paper's 0.0091 N, RMSE 0.0063 N above its 0.0047 N),
  0.0041 N at 20000. With
  ``force_noise_std > 0`` choose a lower ω_o.
* ``eps = 1e4 N/s²``, ``switching="sat"``, ``phi = 50 N/s``. ERRATA.md: a switching gain that rejects δ
  on its own would need ε > 4.6e7 N/s² and would chatter under sampling; the ESO compensation and the
  ``m s`` term do the work. Inside the boundary layer the switching term only adds ``ε/φ = 200 1/s``
  to ``m``; ``"sign"`` gives the same Table I figures to within 5 %.
* TD (``derivatives="td"``): ``td_omega = 5000 rad/s``, ``td_order = 5`` — F*'' of the composite signal
  within 0.06 %, so the Table I figures match the exact-derivative ones except at the triangle's
  corners, where any differentiator rings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import EnvInterface, ObservationPolicy, env_interface
from controllers.differentiator import TrackingDifferentiator
from controllers.eso import ExtendedStateObserver
from controllers.smc import SlidingModeGains, SlidingModeLaw
from mr_env.env_config import OBS

DERIVATIVES = ("exact", "td")
OBSERVER_GAINS = ("bandwidth", "paper")

#: Default gains (see the module docstring for the reasoning).
DEFAULT_C = 6000.0
DEFAULT_M = 6000.0
DEFAULT_EPS = 1e4
DEFAULT_PHI = 50.0
DEFAULT_OMEGA_O = 20000.0
DEFAULT_TD_OMEGA = 5000.0
DEFAULT_TD_ORDER = 5


class EsoSmcPolicy(ObservationPolicy):
    """ESO + sliding-mode controller for the linear block (``plant="linear"``), SB3 ``predict`` protocol.

    Build it with :meth:`from_env`. The action is the force command ``u`` (N) into the linear block.

    Args:
        interface: the env interface (:func:`controllers.base.env_interface`); needs ``linear_params``.
        observer: the ESO (its model must be ``interface.linear_params``'s sample time).
        law: the sliding-mode law.
        differentiator: a TD for F*', F*'' (``derivatives="td"``), or None to use the observation's values.
    """

    def __init__(
        self,
        interface: EnvInterface,
        observer: ExtendedStateObserver,
        law: SlidingModeLaw,
        differentiator: TrackingDifferentiator | None = None,
    ) -> None:
        super().__init__(interface)
        if abs(observer.ts - interface.ts) > 1e-12 * interface.ts:
            raise ValueError(f"observer sample time {observer.ts} s differs from the env's {interface.ts} s")
        self.observer = observer
        self.law = law
        self.differentiator = differentiator
        self.state_dim = 3 + (differentiator.state_dim if differentiator is not None else 0)

    @classmethod
    def from_env(
        cls,
        env: Any,
        gains: str = "bandwidth",
        omega_o: float = DEFAULT_OMEGA_O,
        c: float = DEFAULT_C,
        eps: float = DEFAULT_EPS,
        m: float = DEFAULT_M,
        switching: str = "sat",
        phi: float = DEFAULT_PHI,
        derivatives: str = "exact",
        td_omega: float = DEFAULT_TD_OMEGA,
        td_order: int = DEFAULT_TD_ORDER,
    ) -> EsoSmcPolicy:
        """Build the policy from an env's documented interface (``ts``, ``obs_scales``, action range,
        ``linear_params``).

        Args:
            env: a ``MRDamperForceTracking-v1`` env with ``plant="linear"`` (wrapped or not).
            gains: ``"bandwidth"`` (all ESO poles at exp(-omega_o ts)) or ``"paper"`` (L = (1e-3, 2, 1)).
            omega_o: ESO bandwidth (rad/s), for ``gains="bandwidth"``.
            c: sliding-surface slope (1/s). eps: switching gain (N/s²). m: reaching-law gain (1/s).
            switching: ``"sign"`` or ``"sat"``; phi: boundary-layer half-width (N/s) for ``"sat"``.
            derivatives: ``"exact"`` (F*', F*'' from the observation) or ``"td"`` (tracking differentiator).
            td_omega: TD bandwidth (rad/s); td_order: TD states (>= 3).
        """
        interface = env_interface(env)
        params = interface.linear_params
        if params is None or interface.action_unit != "N":
            raise ValueError(
                "EsoSmcPolicy commands the linear block's input force: it needs plant='linear' (an action in N "
                f"and linear_params); this env's action unit is {interface.action_unit!r}"
            )
        if gains == "bandwidth":
            observer = ExtendedStateObserver.bandwidth(params, interface.ts, omega_o)
        elif gains == "paper":
            observer = ExtendedStateObserver.paper(params, interface.ts)
        else:
            raise ValueError(f"gains must be one of {OBSERVER_GAINS}, got {gains!r}")
        if derivatives not in DERIVATIVES:
            raise ValueError(f"derivatives must be one of {DERIVATIVES}, got {derivatives!r}")
        td = TrackingDifferentiator(td_omega, interface.ts, td_order) if derivatives == "td" else None
        law = SlidingModeLaw(params, SlidingModeGains(c=c, eps=eps, m=m, switching=switching, phi=phi))
        return cls(interface, observer, law, td)

    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        self.observer.reset(state[:, :3], phys[:, OBS.FORCE], rows)
        if self.differentiator is not None:
            self.differentiator.reset(state[:, 3:], phys[:, OBS.REF], rows)

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        force = phys[:, OBS.FORCE]
        z = state[:, :3]
        self.observer.update(z, force, phys[:, OBS.PREV_ACTION])
        if self.differentiator is not None:
            self.differentiator.update(state[:, 3:], phys[:, OBS.REF])
        if fresh is not None:
            self._reset_rows(phys, state, fresh)
        if self.differentiator is None:
            ref_rate, ref_acc = phys[:, OBS.REF_RATE], phys[:, OBS.REF_ACC]
        else:
            ref_rate, ref_acc = state[:, 4], state[:, 5]
        return self.law(force, phys[:, OBS.ERROR], z[:, 1], z[:, 2], ref_rate, ref_acc)
