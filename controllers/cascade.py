"""The paper's cascade controller on the MR damper: ESO-SMC force loop + the identified model's inverse as
current feedforward — with what lies between current and force modelled (issue 9).

:class:`CascadePolicy` (``cascade``, the default)::

    F*, F*', F*'' ──► ESO-SMC ──► w_cmd (N) ──► inverse of the forward model ──► u_des ──► lag inverted ──► i (A)
                        ▲             (w = a0 + a1 c + a2 c², exact per sample)    (A)     (u_{k+1} = ρ u_k + (1-ρ) i_k)
                        └──── ESO fed ŵ: the forward model's w for the current actually applied ◄────┘

Per sample ``t_k``:

1. the forward model (:class:`mr_env.plants.gated.GatedModel`) runs inside the policy on the current the env
   actually applied over the last sample (the observation's PREV_ACTION, after clipping) and the measured
   motion: its memory z and its coil-lag state u (the effective current) are the plant's own on the
   Hammerstein plant, and its output ŵ_{k-1} is what the nonlinear block gave;
2. the ESO (:mod:`controllers.eso`) is updated with F_k and ŵ_{k-1}: not the command, so a saturated current
   cannot wind it up, and not the lag's shortfall either — on the exact plant ẑ3 is δ itself; on the rig it
   lumps δ and the model's error, which is the point of the paper's design;
3. the sliding-mode law (:mod:`controllers.smc`) gives the nonlinear block's output w_cmd (N) for the next sample;
4. the model's memory does not depend on the current, so its inverse is exact per sample: w is a quadratic in
   the effective current with coefficients a(φ) (extrapolated one sample ahead), solved for u_des in
   [0, I_max]. Where the band |w(I_max) - w(0)| is narrow — at a velocity reversal, where it collapses and
   flips sign — the correction u_des - u is weighted by Δ²/(Δ² + D²): the current is held across the
   reversal instead of thrown between the edges on a command the band cannot tell apart;
5. the coil lag is inverted: the current that moves u by the fraction ``1 - exp(-ω_i ts)`` of the gap
   u_des - u in one sample, clipped to [0, I_max] (beyond the band this is 0 A or I_max, the best the damper
   can do).

Default gains scale with the sample time — c = 0.22/ts, m = 0.3/ts (1/s), ω_o = 0.16/ts, ω_i = 0.12/ts (rad/s)
— and D = 200 N per A of I_max, chosen by ``python benchmarks/cascade.py --sweep`` over the whole scenario set
(not per scenario). They are far below the linear-block tuning (6000 / 20000, :mod:`controllers.eso_smc`) for
a reason the sweep shows: on the rig the force follows the effective current at once while the model's w
passes G(s), so the model inverts G(s) where the rig has none; the loop through ẑ3 has the gain of (G⁻¹ - 1),
above 1 beyond about 700 rad/s, and a fast observer turns that into chatter.

:class:`controllers.paper_cascade.PaperCascadePolicy` (``cascade-paper``) is the cascade as printed (Fig. 8),
kept as a variant: the band from two forward copies held at 0 A and I_max, the inverse network for the current,
the ESO fed the clipped command. It does not model the coil lag: on the Hammerstein plant it limit-cycles at about
60 Hz between the band edges (``tests/test_cascade.py::test_paper_cascade_limit_cycles_on_road``). Both build on
this module's ESO and sliding-mode law on the current and its checks of an identified model
(:func:`check_model`, :func:`current_interface`, :class:`RnnBank`, which the baselines and MPC use too).

State per row (float64, SB3 ``state``): :class:`CascadePolicy` ``[ẑ1, ẑ2, ẑ3, z (H), u, a_{k-1} (3),
started]``. Inference is plain NumPy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import EnvInterface, ObservationPolicy, env_interface
from controllers.eso import ExtendedStateObserver
from controllers.eso_smc import DEFAULT_EPS, DEFAULT_PHI
from controllers.kernels import BAD_COMMAND, BAD_OBSERVATION, BAD_STATE, cascade_constants, cascade_one
from controllers.registry import register_policy
from controllers.smc import SlidingModeGains, SlidingModeLaw
from mr_env.env_config import OBS
from mr_env.plants.gated import GatedModel, _solve_current, output_weights
from mr_env.plants.gated_inverse import GatedInverse
from mr_env.plants.hysteresis import _Z_LIMIT
from mr_env.plants.model_file import check_current_range, load_model
from mr_env.plants.rnn import RNNModel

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


#: Default gains of :class:`CascadePolicy`, per sample time (``gain = value / ts``; at ts = 0.1 ms:
#: c = 2200 1/s, m = 3000 1/s, ω_o = 1600 rad/s, ω_i = 1200 rad/s), chosen by ``python benchmarks/cascade.py
#: --sweep`` (its best trial, rounded).
C_TS = 0.22
M_TS = 0.3
OMEGA_O_TS = 0.16
OMEGA_I_TS = 0.12
#: D per A of I_max (N/A): the band width below which the current is held rather than re-solved.
HOLD_FORCE_PER_A = 200.0
#: the adaptive cascade's recursive least squares: forgetting factor per sample (a memory of about 1 / (1 - λ)
#: samples), the prior covariance (the scales' prior variance, in 1/N² of regressor), the scales' bounds
DEFAULT_FORGETTING = 0.99995
RLS_PRIOR = 1e-8
RLS_SCALE_MIN, RLS_SCALE_MAX = 0.3, 3.0


class _EsoSmcOnCurrent(ObservationPolicy):
    """What both cascades share: I_max, the ESO and the sliding-mode law on G(s); state ``[ẑ (3), …]``."""

    def __init__(
        self, interface: EnvInterface, current_max: float, observer: ExtendedStateObserver, law: SlidingModeLaw
    ) -> None:
        super().__init__(interface)
        self.current_max = float(current_max)
        self.observer, self.law = observer, law

    @staticmethod
    def _design(env: Any, omega_o: float, gains: dict[str, Any]) -> tuple[EnvInterface, float, Any, Any]:
        """(interface, I_max, ESO at bandwidth ``omega_o``, law with :class:`SlidingModeGains` ``gains``)."""
        interface, current_max = current_interface(env)
        params = interface.linear_params
        observer = ExtendedStateObserver.bandwidth(params, interface.ts, omega_o)
        return interface, current_max, observer, SlidingModeLaw(params, SlidingModeGains(**gains))

    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        self.observer.reset(state[:, :3], phys[:, OBS.FORCE], rows)
        state[rows, 3:] = 0.0


class CascadePolicy(_EsoSmcOnCurrent):
    """The paper's controller with the coil lag modelled (see the module docstring). The default ``cascade``.

    Build it with :meth:`from_env`. SB3 ``predict`` protocol (:mod:`controllers.base`).

    Args:
        interface: the env interface (action in A).
        current_max: I_max (A).
        observer, law: the ESO and the sliding-mode law on the linear block G(s).
        forward: the gated forward model (:class:`mr_env.plants.gated.GatedModel`) at the env's ts.
        inner_bandwidth: ω_i (rad/s), how fast the effective current is driven to the one that gives the
            command: each sample closes the fraction ``1 - exp(-ω_i ts)`` of the gap (∞: dead-beat).
        hold_force: D (N). Where the band |w(I_max) - w(0)| is narrow (velocity reversal) the current's
            correction is weighted by Δ²/(Δ² + D²), so it is held across the reversal instead of jumping
            between 0 and I_max on a command the band cannot tell apart.
    """

    poolable = True  # built from the env's interface alone; rows computed on their own

    def __init__(
        self,
        interface: EnvInterface,
        current_max: float,
        observer: ExtendedStateObserver,
        law: SlidingModeLaw,
        forward: GatedModel,
        inner_bandwidth: float,
        hold_force: float,
        adapt: bool = False,
        forgetting: float = DEFAULT_FORGETTING,
    ) -> None:
        super().__init__(interface, current_max, observer, law)
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting must lie in (0, 1], got {forgetting!r}")
        if not isinstance(forward, GatedModel):
            raise ValueError(
                "CascadePolicy needs the gated forward model (its memory does not depend on the current, so the "
                f"band and the inverse are exact per sample); got {forward!r}. For the paper's Elman networks use "
                "PaperCascadePolicy ('cascade-paper')"
            )
        for name, value in (("inner_bandwidth", inner_bandwidth), ("hold_force", hold_force)):
            if not (value > 0):  # also rejects NaN; inf is allowed (dead-beat / never hold)
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        self.forward = forward
        self.inner_bandwidth, self.hold_force = float(inner_bandwidth), float(hold_force)
        self._lam = -np.expm1(-self.inner_bandwidth * interface.ts)  # fraction of the gap closed per sample
        self._rho = forward.rho
        self._inv_is = 1.0 / forward.scales["current"]
        self._cmax = self.current_max * self._inv_is
        H = forward.n_hidden
        # state: [ẑ (3) | forward model: memory (H), effective current u (1) | a_{k-1} (3) | started (1)]
        self._fwd = slice(3, 4 + H)
        self._lag = 3 + H
        self._prev = slice(4 + H, 7 + H)
        self._started = 7 + H
        self.state_dim = 8 + H
        # online adaptation (adapt=True): the plant's viscous and yield scales v̂, ŷ and a bias by recursive least
        # squares, [θ (3) | P (9)] after the rest of the state
        self.adapt, self.forgetting = bool(adapt), float(forgetting)
        self._theta = slice(self.state_dim, self.state_dim + 3)
        self._cov = slice(self.state_dim + 3, self.state_dim + 12)
        if self.adapt:
            self.state_dim += 12
        self._steppers: dict[int, Any] = {}
        self.has_fast_path = not self.adapt
        self._kernel_constants = self._pack_kernel_constants()

    @classmethod
    def from_env(
        cls,
        env: Any,
        forward: GatedModel | str | Path = "forward",
        c: float | None = None,
        m: float | None = None,
        omega_o: float | None = None,
        inner_bandwidth: float | None = None,
        hold_force: float | None = None,
        eps: float = DEFAULT_EPS,
        switching: str = "sat",
        phi: float = DEFAULT_PHI,
        adapt: bool = False,
        forgetting: float = DEFAULT_FORGETTING,
    ) -> CascadePolicy:
        """Build from a current-driven env (``plant="hammerstein"`` or ``"rig"``) and the forward model.

        Gains left None scale with the env: c = 0.22/ts, m = 0.3/ts (1/s), ω_o = 0.16/ts, ω_i = 0.12/ts
        (rad/s), D = 200 N per A of I_max.

        Args:
            env: the env (wrapped or not); its ``ts``, ``obs_scales``, ``current_max``, ``linear_params``.
            forward: the gated forward model, or a shipped name/path (identified at the env's ts).
            c, m, eps, switching, phi: the sliding-mode gains (:mod:`controllers.smc`).
            omega_o: ESO bandwidth (rad/s). inner_bandwidth: ω_i (rad/s). hold_force: D (N).
            adapt: estimate the plant's viscous and yield scales online (``cascade-adaptive``): recursive least
                squares on y = ŵ + ẑ3 ≈ v_s a0 + y_s (a1 c + a2 c²) + d with forgetting factor ``forgetting``
                per sample; the model's coefficients are scaled by the estimates in the ESO's input and the inverse.
        """
        ts = env_interface(env).ts
        c = C_TS / ts if c is None else c
        m = M_TS / ts if m is None else m
        omega_o = OMEGA_O_TS / ts if omega_o is None else omega_o
        inner_bandwidth = OMEGA_I_TS / ts if inner_bandwidth is None else inner_bandwidth
        interface, current_max, observer, law = cls._design(
            env, omega_o, {"c": c, "eps": eps, "m": m, "switching": switching, "phi": phi}
        )
        hold_force = HOLD_FORCE_PER_A * current_max if hold_force is None else hold_force
        model = check_model(forward, ts, "forward", current_max)
        return cls(interface, current_max, observer, law, model, inner_bandwidth, hold_force, adapt, forgetting)

    def _pack_kernel_constants(self) -> np.ndarray:
        """The single-observation kernel's constants (:func:`controllers.kernels.cascade_constants`)."""
        model, obs, law = self.forward, self.observer, self.law
        g = law.gains
        Q, Px, Pv = output_weights(model)
        k_ts = model.kappa * model.ts
        values = {
            "mid": self._mid, "half": self._half, "eso_gain": obs._K, "law_gain": law.params.gain,
            "rho": model.rho, "inv_is": 1.0 / model.scales["current"], "current_max": self.current_max,
            "cmax": self._cmax, "hold2": self.hold_force**2, "inner": self._lam / (1.0 - self._rho),
            "c": g.c, "eps": g.eps, "m": g.m, "phi": g.phi, "sign": float(g.switching == "sign"),
            "a0_over_k": law._a0_over_K, "a1": law.params.a1, "z_limit": _Z_LIMIT,
        }  # fmt: skip
        return cascade_constants(values, self._scale, obs.Ad, obs.Bd, obs.gain, Px, Pv, k_ts, k_ts * model.beta, Q)

    def stepper(self, n: int) -> Any:
        st = self._steppers.get(n)
        if st is None:
            st = self._steppers[n] = self.forward.stepper(n)
        return st

    def _one_start(self, state: np.ndarray | None, episode_start: Any) -> tuple[np.ndarray, bool]:
        """The single-observation path's state (a fresh one for None) and whether its episode starts here."""
        if state is None:
            return np.zeros((1, self.state_dim)), True
        es = episode_start
        if es is None:
            return state, False
        if type(es) is np.ndarray and es.shape == (1,):
            return state, bool(es.item())
        return state, bool(self._check_episode_start(es, 1)[0])

    def _predict_one(
        self, observation: np.ndarray, state: np.ndarray | None, episode_start: Any
    ) -> tuple[np.ndarray, np.ndarray]:
        """The steps of :meth:`_command` for one row, compiled (:func:`controllers.kernels.cascade_one`: the same
        arithmetic up to rounding): the single-observation fast path of :meth:`ObservationPolicy.predict`."""
        if observation.dtype != np.float32:
            observation = observation.astype(np.float64)  # (exact: the kernel takes float32 or float64)
        state, fresh = self._one_start(state, episode_start)
        status, action = cascade_one(observation, state, fresh, self._kernel_constants)
        if status == BAD_OBSERVATION:
            raise ValueError("observation contains NaN or inf (rows [0])")
        if status == BAD_STATE:
            raise ValueError(
                f"{type(self).__name__} state contains NaN or inf in rows [0]; "
                "pass state=None or episode_start=True for them to start fresh"
            )
        if status == BAD_COMMAND:
            raise FloatingPointError(
                f"{type(self).__name__} produced a non-finite command in rows [0] (diverged state?)"
            )
        return np.array([action], dtype=np.float32), state

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        st = self.stepper(phys.shape[0])
        fw = state[:, self._fwd]
        if fresh is not None:
            fw[fresh] = 0.0  # a fresh row's old state may be anything (even NaN); it is discarded below
        # 1. the model's w over the last sample, for the current actually applied (PREV_ACTION, after the
        #    env's clipping) and the motion at its end: what the ESO is fed, so saturation cannot wind it up
        st.set_state(fw)
        inp = st.inputs
        inp[:, 0] = phys[:, OBS.PREV_ACTION]
        inp[:, 1] = phys[:, OBS.X]
        inp[:, 2] = phys[:, OBS.V]
        w_last = st.step()
        st.get_state(fw)
        coef = st.basis_coefficients
        z = state[:, :3]
        if self.adapt:
            theta = state[:, self._theta]
            if fresh is not None:
                theta[fresh] = (1.0, 1.0, 0.0)  # (the whole row is reset again below)
                state[fresh, self._cov] = np.eye(3).reshape(-1) * RLS_PRIOR
            gated = w_last - coef[:, 0]  # a1 c + a2 c²
            w_last = theta[:, 0] * coef[:, 0] + theta[:, 1] * gated
        self.observer.update(z, phys[:, OBS.FORCE], w_last)
        if self.adapt:
            self._rls(state, np.stack([coef[:, 0], gated, np.ones_like(gated)], axis=1), w_last + z[:, 2], fresh)
        prev = state[:, self._prev]
        started = state[:, self._started] > 0.5
        # 2. the coefficients of w = a0 + a1 c + a2 c² over the next sample, extrapolated one sample
        ahead = np.where(started[:, None], 2.0 * coef - prev, coef)
        prev[...] = coef
        if self.adapt:  # the plant's scales as estimated: v̂ a0, ŷ a1, ŷ a2
            ahead = ahead * state[:, self._theta][:, [0, 1, 1]]
        state[:, self._started] = 1.0
        if fresh is not None:
            self._reset_rows(phys, state, fresh)
            ahead[fresh] = 0.0  # no memory yet: 0 A
            if self.adapt:  # the nominal model to start with
                state[fresh, self._theta] = (1.0, 1.0, 0.0)
                state[fresh, self._cov] = np.eye(3).reshape(-1) * RLS_PRIOR
        # 3. the sliding-mode command for the nonlinear block's output (N)
        p = phys
        w_cmd = self.law(p[:, OBS.FORCE], p[:, OBS.ERROR], z[:, 1], z[:, 2], p[:, OBS.REF_RATE], p[:, OBS.REF_ACC])
        # 4. the effective current that gives it (the forward model's exact static inverse), held where the
        #    band is too narrow to tell currents apart
        u = state[:, self._lag]
        u_des = _solve_current(ahead.T, w_cmd, self._inv_is, self.current_max)
        width = np.abs(self._cmax * (ahead[:, 1] + self._cmax * ahead[:, 2]))
        width *= width
        u_des -= u
        u_des *= width / (width + self.hold_force**2)
        # 5. the coil lag inverted: the current that moves u by the fraction λ of the gap in one sample
        #    (u_{k+1} = ρ u_k + (1 - ρ) i_k)
        i = u_des
        i *= self._lam / (1.0 - self._rho)
        i += u
        return np.minimum(np.maximum(i, 0.0), self.current_max)

    def _rls(self, state: np.ndarray, phi: np.ndarray, y: np.ndarray, fresh: np.ndarray | None) -> None:
        """One recursive-least-squares step per row on y ≈ φ·θ, θ = (v̂, ŷ, d), with forgetting; the scales are kept
        within [RLS_SCALE_MIN, RLS_SCALE_MAX]."""
        n = state.shape[0]
        theta = state[:, self._theta]
        P = state[:, self._cov].reshape(n, 3, 3)
        Pphi = np.einsum("nij,nj->ni", P, phi)
        gain = Pphi / (self.forgetting + np.einsum("ni,ni->n", phi, Pphi))[:, None]
        err = y - np.einsum("ni,ni->n", phi, theta)
        if fresh is not None:
            err[fresh] = 0.0
        theta += gain * err[:, None]
        np.clip(theta[:, :2], RLS_SCALE_MIN, RLS_SCALE_MAX, out=theta[:, :2])
        P -= np.einsum("ni,nj->nij", gain, Pphi)
        P /= self.forgetting
        state[:, self._theta] = theta
        state[:, self._cov] = P.reshape(n, 9)


register_policy(
    "cascade",
    CascadePolicy.from_env,
    family="controllers",
    description="ESO-SMC + the model's inverse, coil lag",
    cost=6.0,
)
register_policy(
    "cascade-adaptive",
    lambda env: CascadePolicy.from_env(env, adapt=True),
    family="controllers",
    default=False,
    description="the cascade with the plant's viscous and yield scales estimated online (recursive least squares)",
    cost=7.0,
)
