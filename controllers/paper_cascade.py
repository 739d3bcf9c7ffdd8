"""The paper's cascade as printed (Fig. 8), ``cascade-paper``: the band from two forward Elman copies held at 0 A
and I_max, the inverse network for the current, the ESO fed the clipped command. It does not model the coil lag:
on the Hammerstein plant it limit-cycles at about 60 Hz between the band edges
(``tests/test_cascade.py::test_paper_cascade_limit_cycles_on_road``); :mod:`controllers.cascade` is the cascade
with the lag modelled, the default.

State per row (float64, SB3 ``state``): ``[ẑ1, ẑ2, ẑ3, u_sat, inverse state, forward states (2 copies)]``.
Inference is plain NumPy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import EnvInterface
from controllers.cascade import Model, RnnBank, _EsoSmcOnCurrent, check_model
from controllers.eso import ExtendedStateObserver
from controllers.eso_smc import DEFAULT_EPS, DEFAULT_PHI
from controllers.registry import register_policy
from controllers.smc import SlidingModeLaw
from mr_env.env_config import OBS

#: Gains of :class:`PaperCascadePolicy` (see the module docstring).
PAPER_C = 2000.0
PAPER_M = 2000.0
PAPER_OMEGA_O = 5000.0


class PaperCascadePolicy(_EsoSmcOnCurrent):
    """The paper's cascade as printed (Fig. 8): the band from two forward copies held at 0 A and I_max, the
    inverse network for the current, the ESO fed the clipped command. ``mrdamper evaluate --policies
    cascade-paper``; kept beside :class:`CascadePolicy` to show what modelling the coil lag buys.

    Build it with :meth:`from_env`. SB3 ``predict`` protocol (:mod:`controllers.base`).

    Args:
        interface: the env interface (action in A).
        current_max: I_max (A).
        observer, law: the ESO and the sliding-mode law on the linear block G(s).
        inverse: the inverse RNN (force, x, v → current), at the env's ts.
        forward: the forward RNN (current, x, v → nonlinear-block force) for the reachable band.
    """

    def __init__(
        self,
        interface: EnvInterface,
        current_max: float,
        observer: ExtendedStateObserver,
        law: SlidingModeLaw,
        inverse: Model,
        forward: Model,
    ) -> None:
        super().__init__(interface, current_max, observer, law)
        self.inverse = RnnBank(inverse)
        self.forward = RnnBank(forward, copies=2)
        self._inv = slice(4, 4 + self.inverse.state_dim)
        self._fwd = slice(self._inv.stop, self._inv.stop + self.forward.state_dim)
        self.state_dim = self._fwd.stop

    @classmethod
    def from_env(
        cls,
        env: Any,
        inverse: Model | str | Path = "inverse",
        forward: Model | str | Path = "forward",
        omega_o: float = PAPER_OMEGA_O,
        c: float = PAPER_C,
        eps: float = DEFAULT_EPS,
        m: float = PAPER_M,
        switching: str = "sat",
        phi: float = DEFAULT_PHI,
    ) -> PaperCascadePolicy:
        """Build from a current-driven env (``plant="hammerstein"`` or ``"rig"``) and the identified models.

        Args:
            env: the env (wrapped or not); its ``ts``, ``obs_scales``, ``current_max``, ``linear_params``.
            inverse, forward: models or shipped names/paths (must be identified at the env's ts).
            omega_o: ESO bandwidth (rad/s); c, eps, m, switching, phi: the sliding-mode gains
                (defaults and reasoning: :mod:`controllers.eso_smc`).
        """
        gains = {"c": c, "eps": eps, "m": m, "switching": switching, "phi": phi}
        interface, current_max, observer, law = cls._design(env, omega_o, gains)
        return cls(
            interface,
            current_max,
            observer,
            law,
            check_model(inverse, interface.ts, "inverse", current_max),
            check_model(forward, interface.ts, "forward", current_max),
        )

    def band(self, phys: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nonlinear-block force (N) the forward model predicts at 0 A and at I_max for the present motion."""
        n = phys.shape[0]

        def fill(inp: np.ndarray) -> None:
            inp[:n, 0], inp[n:, 0] = 0.0, self.current_max
            inp[:n, 1:] = inp[n:, 1:] = phys[:, OBS.X : OBS.V + 1]

        w = self.forward.step(state[:, self._fwd], fill)
        return w[:n].copy(), w[n:].copy()

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        force = phys[:, OBS.FORCE]
        z = state[:, :3]
        self.observer.update(z, force, state[:, 3])
        if fresh is not None:
            self._reset_rows(phys, state, fresh)
        u = self.law(force, phys[:, OBS.ERROR], z[:, 1], z[:, 2], phys[:, OBS.REF_RATE], phys[:, OBS.REF_ACC])
        w0, w1 = self.band(phys, state)
        lo, hi = np.minimum(w0, w1), np.maximum(w0, w1)
        u_sat = np.minimum(np.maximum(u, lo), hi)
        state[:, 3] = u_sat
        current = np.minimum(np.maximum(self.inverse_current(phys, state, u_sat), 0.0), self.current_max)
        # Beyond the band the best the damper can do is the edge's own current (not the inverse model's
        # estimate of it): 0 A on the 0-A edge, I_max on the other.
        beyond = u != u_sat
        if beyond.any():
            at_max = np.abs(u - w1) < np.abs(u - w0)
            current[beyond] = np.where(at_max, self.current_max, 0.0)[beyond]
        return current

    def inverse_current(self, phys: np.ndarray, state: np.ndarray, force: np.ndarray) -> np.ndarray:
        """The inverse model's current (A, unclipped) for the desired force (N) and the present motion."""

        def fill(inp: np.ndarray) -> None:
            inp[:, 0] = force
            inp[:, 1:] = phys[:, OBS.X : OBS.V + 1]

        return self.inverse.step(state[:, self._inv], fill)


register_policy(
    "cascade-paper",
    PaperCascadePolicy.from_env,
    family="controllers",
    default=False,
    description="as printed",
    cost=6.0,
)
