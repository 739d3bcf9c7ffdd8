"""The paper's cascade controller on the MR damper: ESO-SMC force loop + inverse-RNN current feedforward.

    F*, F*', F*''  ──► ESO-SMC ──► u (N) ──► clip to the reachable band ──► u_sat ──► inverse RNN ──► i (A)
                          ▲                                                   │       (u_sat, x, ẋ)   clip [0, I_max]
                          └────────────── ESO fed u_sat (anti-windup) ◄───────┘

Per sample ``t_k`` (paper Sec. III, Fig. 8):

1. the ESO (:mod:`controllers.eso`) is updated with the measured force ``F_k`` and the force command
   *actually realised* over the last sample, ``u_sat``, not the raw SMC output: a semi-active damper
   cannot give what lies outside the band between its 0-A and I_max forces, and an observer fed the raw
   command would read the shortfall as a huge disturbance and wind up;
2. the sliding-mode law (:mod:`controllers.smc`) gives the command ``u`` (N) for the nonlinear block's
   output, from the ESO's estimates and F*', F*'' (from the observation);
3. ``u`` is clipped to the band ``[w(0 A), w(I_max)]`` the identified forward model predicts for the
   present piston motion (two copies of the forward RNN at constant current run inside the policy);
4. the inverse RNN maps ``(u_sat, x_k, ẋ_k)`` to the coil current, clipped to ``[0, I_max]``.

The lumped disturbance the ESO estimates thus holds δ(t), the forward model's error *and* the inverse
model's error (inverse ∘ forward ≠ identity), which is the point of the paper's design.

State per row (float64, SB3 ``state``): ``[ẑ1, ẑ2, ẑ3, u_sat, inverse state, forward states (2 copies)]``.
Inference is plain NumPy (each model's ``stepper``: :class:`mr_env.plants.gated.GatedStepper` for the
default models, :class:`mr_env.plants.rnn.RNNStepper` for the paper's Elman networks).

Default gains
-------------
``c = m = 2000 1/s``, ``omega_o = 5000 rad/s`` — slower than the linear-block tuning (6000, 20000; see
:mod:`controllers.eso_smc`): between the current and the force sits the coil's lag (the rig's
η = 190 1/s, an explicit block of the forward model), which the sliding-mode law does not model; at 6000 1/s the
loop chatters between 0 A and I_max. Sweep on the Hammerstein plant, sine reference made feasible,
0.131 m/s, paper δ (RMSE after 0.1 s, N; ``python benchmarks/cascade.py``), ω_o = 5000 / 20000:
c = m = 500: 101 / 138; 1000: 87 / 87; **2000: 73** / 78; 4000: 76 / 76; 6000: 75 / 76.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import EnvInterface, ObservationPolicy, env_interface
from controllers.eso import ExtendedStateObserver
from controllers.eso_smc import DEFAULT_EPS, DEFAULT_PHI
from controllers.smc import SlidingModeGains, SlidingModeLaw
from mr_env.env import OBS
from mr_env.plants.gated import GatedInverse, GatedModel
from mr_env.plants.rnn import RNNModel, check_current_range, load_model

#: The identified model types a controller can run (each has ``kind``, ``ts``, ``state_dim``, ``stepper(n)``).
Model = RNNModel | GatedModel | GatedInverse


def current_interface(env: Any) -> tuple[EnvInterface, float]:
    """The env interface and I_max (A) of a current-driven env; ``ValueError`` for any other."""
    interface = env_interface(env)
    current_max = getattr(getattr(env, "unwrapped", env), "current_max", None)
    if interface.action_unit != "A" or current_max is None:
        raise ValueError(
            "this controller commands the coil current: it needs plant='hammerstein' or 'rig' (an action in A); "
            f"this env's action unit is {interface.action_unit!r}"
        )
    return interface, float(current_max)


def check_model(spec: Model | str | Path, ts: float, kind: str, current_max: float | None = None) -> Model:
    """A model (or shipped name / path) checked to be a 3-input ``kind`` model identified at ``ts`` (s) and,
    if ``current_max`` is given, on currents covering [0, ``current_max``] A. A :class:`GatedInverse` is
    returned clipping at ``current_max``."""
    model = spec if isinstance(spec, (RNNModel, GatedModel, GatedInverse)) else load_model(spec, ts=ts)
    if abs(model.ts - ts) > 1e-9 * ts:
        raise ValueError(f"{kind} model identified at ts = {model.ts:g} s, the env runs at {ts:g} s")
    if model.kind != kind or len(model.inputs) != 3:
        raise ValueError(f"expected a {kind} model with 3 inputs, got {model!r}")
    if current_max is not None:
        check_current_range(model, current_max, f"{kind} model")
        if isinstance(model, GatedInverse):
            model = model.with_current_max(current_max)
    return model


#: Default gains (see the module docstring).
CASCADE_C = 2000.0
CASCADE_M = 2000.0
CASCADE_OMEGA_O = 5000.0


class RnnBank:
    """RNN steppers keyed by batch size, with their context in a slice of a policy's state array.

    Args:
        model: the network.
        copies: independent copies per row (e.g. 2 forward models at 0 A and I_max).
    """

    def __init__(self, model: Model, copies: int = 1) -> None:
        self.model = model
        self.copies = int(copies)
        self.width = int(model.state_dim)
        self.state_dim = self.width * self.copies
        self._steppers: dict[int, Any] = {}

    def stepper(self, n: int) -> Any:
        """The stepper for ``n`` rows × ``copies`` (rows of copy ``j`` are ``j*n .. (j+1)*n - 1``)."""
        st = self._steppers.get(n)
        if st is None:
            st = self._steppers[n] = self.model.stepper(n * self.copies)
        return st

    def step(self, state: np.ndarray, fill: Any) -> np.ndarray:
        """One step for all rows; ``state`` (n, state_dim) is updated in place, ``fill(inputs)`` writes the
        physical inputs (copies*n, k) into the stepper's buffer. Returns the outputs (copies*n,)."""
        n = state.shape[0]
        st = self.stepper(n)
        w = self.width
        blocks = [(slice(j * n, (j + 1) * n), state[:, j * w : (j + 1) * w]) for j in range(self.copies)]
        for rows, block in blocks:
            st.set_state(block, rows)
        fill(st.inputs)
        out = st.step()
        for rows, block in blocks:
            st.get_state(block, rows)
        return out


class CascadePolicy(ObservationPolicy):
    """The paper's controller for the current-driven plants (see the module docstring).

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
        super().__init__(interface)
        self.current_max = float(current_max)
        self.observer, self.law = observer, law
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
        omega_o: float = CASCADE_OMEGA_O,
        c: float = CASCADE_C,
        eps: float = DEFAULT_EPS,
        m: float = CASCADE_M,
        switching: str = "sat",
        phi: float = DEFAULT_PHI,
    ) -> CascadePolicy:
        """Build from a current-driven env (``plant="hammerstein"`` or ``"rig"``) and the identified models.

        Args:
            env: the env (wrapped or not); its ``ts``, ``obs_scales``, ``current_max``, ``linear_params``.
            inverse, forward: models or shipped names/paths (must be identified at the env's ts).
            omega_o: ESO bandwidth (rad/s); c, eps, m, switching, phi: the sliding-mode gains
                (defaults and reasoning: :mod:`controllers.eso_smc`).
        """
        interface, current_max = current_interface(env)
        params = interface.linear_params
        observer = ExtendedStateObserver.bandwidth(params, interface.ts, omega_o)
        law = SlidingModeLaw(params, SlidingModeGains(c=c, eps=eps, m=m, switching=switching, phi=phi))
        return cls(
            interface,
            current_max,
            observer,
            law,
            check_model(inverse, interface.ts, "inverse", current_max),
            check_model(forward, interface.ts, "forward", current_max),
        )

    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        self.observer.reset(state[:, :3], phys[:, OBS.FORCE], rows)
        state[rows, 3:] = 0.0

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
