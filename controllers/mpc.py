"""``mpc``: receding-horizon model-predictive force control with preview, on the identified Hammerstein model.

Semi-active suspension control by MPC is the field's standard answer to a damper that can only dissipate
(Giorgetti, Bemporad, Tseng, Hrovat 2006, "Hybrid model predictive control application towards optimal
semi-active suspension"; Canale, Milanese, Novara 2006, "Semi-active suspension control using 'fast'
model-predictive techniques"). Here the constraint is the coil current's box [0, I_max], the nonlinearity the
identified model's, and the dynamics between current and force are known to the controller:

    i ──► coil lag u_{k} = ρ u_{k-1} + (1 - ρ) i_k ──► w = a0 + a1 c + a2 c², c = u / i_s ──► G(s) (+ δ̂) ──► F

Every ``block`` samples, over the next ``horizon`` samples (both ≤ the env's ``preview``):

1. the memory's coefficients a_k along the previewed motion: the gated model's memory does not depend on the
   current (:mod:`mr_env.plants.gated`), so the policy runs its own copy of it ``preview`` samples ahead of the
   present, one sample per step on the newest preview entry, into a ring of coefficients;
2. the prediction from the present state: the ESO's ẑ (:mod:`controllers.eso`, fed the model's w for the current
   actually applied, as the cascade does) gives G(s)'s state and the disturbance estimate δ̂, held over the
   horizon as the model's correction; the coil lag's state comes from the applied currents;
3. the currents, one value per block (move blocking), minimise Σ_j (F*_{k+j} - F̂_{k+j})² + λ ‖q - q_prev‖²
   + μ Σ_b (q_b - q_{b-1})² (q_{-1} the current applied last; the move penalty keeps the plan from chattering
   between the bounds where the model is wrong, e.g. on the rig) subject to 0 ≤ q ≤ I_max: Gauss–Newton on the
   quadratic-in-c model (``iterations`` steps from the shifted previous plan), each step a box-constrained
   least-squares problem of ``horizon / block`` variables solved by an active-set method. The first block is
   applied, then the horizon recedes. The previewed reference is first clipped to the band the model itself
   predicts over the horizon (0 A or I_max held from the present state): the env's preview is the raw reference,
   part of which no current can reach (``project``).

On the linear block (``plant="linear"``, the action a force command) w is the command itself and the problem is a
convex QP (one Gauss–Newton step is exact): Table I's references with preview.

It needs the env's ``preview`` (F* and the piston motion ``preview`` samples ahead, every sample:
``preview=P``). State per row (float64, SB3 ``state``): ``[ẑ (3), u, step k, plan (m), ahead memory (H),
coefficient ring (3P)]``.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import lfilter

from controllers.base import N_OBS, EnvInterface, ObservationPolicy, env_interface
from controllers.cascade import OMEGA_O_TS, check_model
from controllers.eso import ExtendedStateObserver
from controllers.registry import register_policy
from mr_env.env_config import OBS, preview_scales
from mr_env.plants.gated import GatedModel
from mr_env.plants.gated_scalar import ScalarGatedStep
from mr_env.plants.linear_block import discrete_tf, zoh_discretize

#: default block length and re-solve interval (samples) and horizon (s)
DEFAULT_BLOCK = 10
DEFAULT_HORIZON = 0.02
#: mpc-causal's default horizon (s): its reference and motion are extrapolated, and beyond about 10 ms the
#: extrapolation's error costs more than the plan gains (``benchmarks/mpc_horizon.py``)
CAUSAL_HORIZON = 0.01
#: default Tikhonov weight on the change of the plan, relative to the mean curvature of the tracking term
DEFAULT_REGULARIZATION = 1e-4
#: default weight of the move penalty Σ (q_b - q_{b-1})² (the same relative scale): smooth current plans
DEFAULT_SMOOTHING = 1.0


def box_least_squares(
    H: np.ndarray, g: np.ndarray, low: float, high: float, start: np.ndarray, max_iter: int = 30
) -> np.ndarray:
    """min ½ qᵀ H q - gᵀ q over low ≤ q ≤ high (H symmetric positive definite, small): an active-set method.

    The active set starts from ``start`` (the bounds it touches with the gradient pointing out of the box: a warm
    start from the previous plan). Each pass solves the Newton system of the free variables; those that leave the
    box are fixed at the bound they cross, and once the free solution lies inside, the fixed variables whose
    multiplier has the wrong sign are released. It stops at a KKT point (or after ``max_iter`` passes)."""
    q = np.minimum(np.maximum(start, low), high)
    grad = H @ q - g
    fixed = ((q <= low) & (grad > 0)) | ((q >= high) & (grad < 0))
    for _ in range(max_iter):
        free = np.flatnonzero(~fixed)
        if free.size:
            lock = np.flatnonzero(fixed)
            Hf = H[free[:, None], free]
            rhs = g[free] - H[free[:, None], lock] @ q[lock] if lock.size else g[free]
            sol = np.linalg.solve(Hf, rhs)
            out_low, out_high = sol < low, sol > high
            if out_low.any() or out_high.any():
                sol[out_low], sol[out_high] = low, high
                q[free] = sol
                fixed[free[out_low | out_high]] = True
                continue
            q[free] = sol
        grad = H @ q - g
        wrong = fixed & (((q <= low) & (grad < 0)) | ((q >= high) & (grad > 0)))
        if not wrong.any():
            break
        fixed &= ~wrong
    return q


class MpcPolicy(ObservationPolicy):
    """Receding-horizon MPC with preview (see the module docstring). Build it with :meth:`from_env`.

    Args:
        interface: the env interface.
        observer: the ESO on G(s) (its ẑ3 is the model's correction δ̂).
        preview: P, the env's preview (samples ahead, every sample 1 … P).
        forward: the gated forward model (current-driven plants), or None on the linear block.
        current_max: I_max (A) (the action's upper bound; the linear block's range is the interface's).
        block: samples per block and between solves.
        horizon: samples predicted (a multiple of ``block``, ≤ P).
        regularization: λ relative to the mean diagonal of the Gauss–Newton matrix.
        iterations: Gauss–Newton steps per solve.
        smoothing: μ, the move penalty's weight on the same relative scale.
        preview_motion: whether the env's preview carries the motion (needed on a current-driven plant).
        project: track the preview clipped to the band the model predicts over the horizon (current-driven plants;
            default True): the forces from the present state with 0 A or I_max held. The env's preview is the raw
            reference (v1), and the part of it no current can reach would otherwise pull the plan.
    """

    def __init__(
        self,
        interface: EnvInterface,
        observer: ExtendedStateObserver,
        preview: int,
        forward: GatedModel | None = None,
        block: int = DEFAULT_BLOCK,
        horizon: int | None = None,
        regularization: float = DEFAULT_REGULARIZATION,
        iterations: int = 1,
        smoothing: float = DEFAULT_SMOOTHING,
        preview_motion: bool = True,
        project: bool = True,
    ) -> None:
        super().__init__(interface)
        self.observer = observer
        self.preview = P = int(preview)
        self.block = M = int(block)
        self.horizon = N = P if horizon is None else int(horizon)
        if M < 1 or N < M or N % M or N > P:
            raise ValueError(
                f"need 1 <= block <= horizon <= preview with horizon a multiple of block; got block={block}, "
                f"horizon={horizon}, preview={preview}"
            )
        if not (regularization >= 0) or int(iterations) < 1:
            raise ValueError(f"regularization must be >= 0 and iterations >= 1, got {regularization}, {iterations}")
        self.m = m = N // M
        if not (smoothing >= 0):
            raise ValueError(f"smoothing must be >= 0, got {smoothing!r}")
        self.regularization, self.iterations, self.smoothing = float(regularization), int(iterations), float(smoothing)
        #: track the preview projected onto the band the model predicts (current-driven plants only)
        self.project = bool(project) and forward is not None
        # the move penalty Σ_b (q_b - q_{b-1})², q_{-1} the current applied last: DᵀD, D the first difference
        D = np.eye(m) - np.eye(m, k=-1)
        self._DtD = D.T @ D
        self.forward = forward
        self.low, self.high = float(interface.action_low), float(interface.action_high)
        params = interface.linear_params
        Ad, Bd = zoh_discretize(params.A, params.B, self.ts)
        self.num, self.den = discrete_tf(Ad, Bd[:, 0], params.gain)
        # free response of F over the horizon from G(s)'s state (z1, z2): F_{k+j} = K [Ad^j z]_1, j = 1..N
        powers = [np.linalg.matrix_power(Ad, j)[0] for j in range(1, N + 1)]
        self._phi = params.gain * np.array(powers)  # (N, 2)
        self._step = lfilter(self.num, self.den, np.ones(N))  # F's response to a unit δ held from rest
        blocks = np.repeat(np.eye(m), M, axis=0)  # (N, m): sample j lies in block j // M
        motion = forward is not None
        if motion:
            self.rho = rho = forward.rho
            self.inv_is = 1.0 / forward.scales["current"]
            # u_{k+j} = ρ^{j+1} u_{k-1} + Σ_{t ≤ j} ρ^{j-t} (1 - ρ) i_{k+t}: linear in the blocks' currents
            self._lag_free = rho ** np.arange(1, N + 1)
            self._lag = lfilter([1.0 - rho], [1.0, -rho], blocks, axis=0)
            self._H = forward.n_hidden
            #: the lag's response over the horizon to one current held in every block (a constant plan)
            self._lag_hold = self._lag.sum(axis=1)
        else:
            self._lag_free, self._lag, self._H = np.zeros(N), blocks, 0
        # preview layout: F* at 1..P, then x and ẋ at 1..P (motion needed on a current-driven plant)
        if motion and not preview_motion:
            raise ValueError("mpc on a current-driven plant needs the piston motion ahead: preview_motion=True")
        expect = N_OBS + P * (3 if preview_motion else 1)
        if self.obs_dim != expect:
            raise ValueError(
                f"the env's observation has {self.obs_dim} entries; mpc with preview {P} expects {expect} "
                f"(8, then F*{', x, ẋ' if preview_motion else ''} at 1 … {P} samples ahead)"
            )
        self._scale = np.concatenate([self._scale, preview_scales(interface.scales, P, preview_motion)])
        self._ref = slice(N_OBS, N_OBS + N)
        self._xs, self._vs = slice(N_OBS + P, N_OBS + 2 * P), slice(N_OBS + 2 * P, N_OBS + 3 * P)
        # state layout
        self._u, self._k = 3, 4
        self._plan = slice(5, 5 + m)
        self._mem = slice(5 + m, 5 + m + self._H)
        self._ring = slice(self._mem.stop, self._mem.stop + 3 * P * motion)
        self.state_dim = self._ring.stop
        self._scalar = ScalarGatedStep(forward) if motion else None
        #: wall time of the solves (s) and their number, for compute reports
        self.solve_seconds, self.solves = 0.0, 0

    @classmethod
    def from_env(
        cls,
        env: Any,
        forward: GatedModel | str | Path = "forward",
        omega_o: float | None = None,
        block: int = DEFAULT_BLOCK,
        horizon: float = DEFAULT_HORIZON,
        regularization: float = DEFAULT_REGULARIZATION,
        iterations: int = 1,
        smoothing: float = DEFAULT_SMOOTHING,
        project: bool = True,
    ) -> MpcPolicy:
        """Build from an env with ``preview`` (current-driven or linear).

        Args:
            env: the env (wrapped or not), made with ``preview=P`` (every sample 1 … P ahead) and, on a current-driven
                plant, ``preview_motion=True``.
            forward: the gated forward model (shipped name, path or object); ignored on the linear block.
            omega_o: ESO bandwidth (rad/s), default the cascade's 0.16 / ts.
            block: samples per block and between re-solves.
            horizon: the prediction horizon (s), at most the preview; rounded down to whole blocks.
            project: clip the preview to the model's band (see the class).
        """
        interface = env_interface(env)
        cfg = getattr(getattr(env, "unwrapped", env), "config", None)
        offsets = getattr(cfg, "preview", None)
        P = 0 if offsets is None else len(offsets)
        if P == 0 or not np.array_equal(offsets, np.arange(1, P + 1)):
            raise ValueError(
                "mpc needs the env's preview of every sample ahead: make the env with preview=P (e.g. preview=200 for "
                f"20 ms at 0.1 ms); this env's preview is {None if offsets is None else list(offsets)}"
            )
        ts = interface.ts
        current = interface.action_unit == "A"
        model = check_model(forward, ts, "forward", interface.action_high) if current else None
        if model is not None and not isinstance(model, GatedModel):
            raise ValueError(f"mpc needs the gated forward model (current-independent memory), got {model!r}")
        omega_o = OMEGA_O_TS / ts if omega_o is None else omega_o
        observer = ExtendedStateObserver.bandwidth(interface.linear_params, ts, omega_o)
        steps = min(int(round(horizon / ts)), P)
        steps -= steps % block
        return cls(
            interface,
            observer,
            P,
            model,
            block,
            steps or block,
            regularization,
            iterations,
            smoothing,
            cfg.preview_motion,
            project,
        )

    @property
    def mean_solve_us(self) -> float:
        """Mean wall time of one solve (µs); × solves / samples for the amortised figure."""
        return 1e6 * self.solve_seconds / max(self.solves, 1)

    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        """Fresh rows: the old state may be anything (even NaN); the ESO on the measured force, the plan at its
        start, the memory's ring along the whole preview."""
        state[rows] = 0.0
        self.observer.reset(state[:, :3], phys[:, OBS.FORCE], rows)
        state[rows, self._plan] = 0.5 * (self.low + self.high) if self.forward is None else 0.0
        if self.forward is not None:
            for r in rows:
                self._fill_ring(phys[r], state[r])

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        # Row by row in floats: the solve is per row anyway, and a NumPy call on a tiny array costs about a
        # microsecond (the batched memory stepper makes some 30 per step).
        n, P, rho = phys.shape[0], self.preview, getattr(self, "rho", 0.0)
        command = np.empty(n)
        for r in range(n):
            row, ob = state[r], phys[r]
            if fresh is not None and fresh[r]:
                self._reset_rows(phys, state, np.array([r]))
            else:
                k = int(row[self._k])
                prev = float(ob[OBS.PREV_ACTION])
                if self.forward is not None:
                    # the applied current's effective value and the model's w over the last sample (the ESO's input)
                    u = float(row[self._u])
                    u += (1.0 - rho) * (prev - u)
                    row[self._u] = u
                    ring = row[self._ring].reshape(P, 3)
                    slot = (k - 1) % P
                    a0, a1, a2 = ring[slot].tolist()
                    c = u * self.inv_is
                    w_last = a0 + c * (a1 + c * a2)
                    # the memory one sample further ahead, from the newest preview entry (into the slot just used)
                    mem, _, coef = self._scalar.step(
                        row[self._mem].tolist(), 0.0, 0.0, float(ob[self._xs.stop - 1]), float(ob[self._vs.stop - 1])
                    )
                    row[self._mem] = mem
                    ring[slot] = coef
                else:
                    w_last = prev
                row[:3] = self.observer.update_one(row[:3].tolist(), float(ob[OBS.FORCE]), w_last)
            if int(row[self._k]) % self.block == 0:
                self._solve(ob, row)
            command[r] = row[self._plan.start]
            row[self._k] += 1
        return command

    def _fill_ring(self, ob: np.ndarray, row: np.ndarray) -> None:
        """A fresh row: the memory from rest along the whole preview (steps 0 … P-1 into ring slots 0 … P-1)."""
        ring = row[self._ring].reshape(self.preview, 3)
        mem = [0.0] * self._H
        for j, (x, v) in enumerate(zip(ob[self._xs].tolist(), ob[self._vs].tolist(), strict=True)):
            mem, _, ring[j] = self._scalar.step(mem, 0.0, 0.0, x, v)
        row[self._mem] = mem

    def _solve(self, obs: np.ndarray, row: np.ndarray) -> None:
        """Re-plan one row at its present sample (``obs`` physical, ``row`` its state, updated in place)."""
        tic = time.perf_counter()
        N, m = self.horizon, self.m
        k = int(row[self._k])
        ref = obs[self._ref]
        z = row[:3]
        free = self._phi @ z[:2] + self._step * z[2]  # F from the present state with δ̂ held, no input
        plan = row[self._plan]
        last = float(obs[OBS.PREV_ACTION])
        q = np.empty(m)
        if k > 0:  # warm start: the previous plan shifted by one block
            q[:-1], q[-1] = plan[1:], plan[-1]
        else:
            q[:] = plan
        L = self._lag
        if self.forward is not None:
            ring = row[self._ring].reshape(self.preview, 3)
            coef = ring[(k + np.arange(N)) % self.preview]
            u_free = self._lag_free * row[self._u]
            if self.project:
                ref = self._project(ref, free, coef, u_free)
        for _ in range(self.iterations):
            if self.forward is not None:
                c = (u_free + L @ q) * self.inv_is
                w = coef[:, 0] + c * (coef[:, 1] + c * coef[:, 2])
                dw = ((coef[:, 1] + 2.0 * coef[:, 2] * c) * self.inv_is)[:, None] * L
            else:
                w = L @ q
                dw = L
            e = ref - free - lfilter(self.num, self.den, w)
            J = lfilter(self.num, self.den, dw, axis=0)  # ∂F/∂q (N, m)
            Hm = J.T @ J
            scale = max(float(np.trace(Hm)) / m, 1e-30)
            # min ‖e - J (q' - q)‖² + λ ‖q' - q‖² + μ ‖D q' - q_{-1} e_0‖² over the box: H q' = g
            g = J.T @ e + Hm @ q
            Hm[np.diag_indices(m)] += self.regularization * scale
            g += self.regularization * scale * q
            mu = self.smoothing * scale
            Hm += mu * self._DtD
            g[0] += mu * last
            q = box_least_squares(Hm, g, self.low, self.high, q)
        plan[:] = q
        self.solve_seconds += time.perf_counter() - tic
        self.solves += 1

    def _project(self, ref: np.ndarray, free: np.ndarray, coef: np.ndarray, u_free: np.ndarray) -> np.ndarray:
        """The previewed reference clipped to the band the model predicts over the horizon: the forces from the
        present state (ẑ, δ̂ held, the coil lag's u) under 0 A and I_max held from now. The preview is the raw
        reference (v1); the part of it no current can reach would otherwise pull the plan (the band is the
        controller's own prediction, never the plant's)."""
        edges = []
        for held in (0.0, self.high):
            c = (u_free + self._lag_hold * held) * self.inv_is
            edges.append(free + lfilter(self.num, self.den, coef[:, 0] + c * (coef[:, 1] + c * coef[:, 2])))
        return np.clip(ref, np.minimum(*edges), np.maximum(*edges))


class CausalMpcPolicy(MpcPolicy):
    """``mpc`` without preview: the same MPC, its preview predicted from the present samples.

    Over the horizon the reference and the piston motion are extrapolated to second order from what the env's
    version-1 observation holds at t_k (the raw reference and its backward differences F*', F*''; x, ẋ and the
    acceleration ẍ ≈ (ẋ_k − ẋ_{k−1}) / ts)::

        F*(t_k + τ) ≈ F* + F*' τ + F*'' τ² / 2,   x(t_k + τ) ≈ x + ẋ τ + ẍ τ² / 2,   ẋ(t_k + τ) ≈ ẋ + ẍ τ

    and handed to :class:`MpcPolicy` in place of the env's preview. Nothing reads the future (an env's preview, if
    it has one, is ignored): it is the causal baseline a learned controller without preview has to beat.

    Args: those of :class:`MpcPolicy` but ``preview``: ``horizon`` (samples) is also the prediction's length;
    ``project`` defaults to False (see :meth:`from_env`).
    State per row: :class:`MpcPolicy`'s, then ẋ_{k−1}.
    """

    def __init__(self, interface: EnvInterface, observer: ExtendedStateObserver, horizon: int, project: bool = False,
                 **kwargs: Any) -> None:  # fmt: skip
        horizon = int(horizon)
        full = replace(interface, obs_dim=N_OBS + 3 * horizon)  # the layout the extrapolation fills
        super().__init__(full, observer, horizon, horizon=horizon, preview_motion=True, project=project, **kwargs)
        self.obs_dim = interface.obs_dim  # an env's preview, if it has one, is not read
        self._inner_dim = self.state_dim
        self.state_dim += 1
        self._tau = self.ts * np.arange(1, horizon + 1)
        self._half_tau2 = 0.5 * self._tau**2

    @classmethod
    def from_env(cls, env: Any, forward: GatedModel | str | Path = "forward", omega_o: float | None = None,
                 block: int = DEFAULT_BLOCK, horizon: float = CAUSAL_HORIZON,
                 regularization: float = DEFAULT_REGULARIZATION, iterations: int = 1,
                 smoothing: float = DEFAULT_SMOOTHING, project: bool = False) -> CausalMpcPolicy:  # fmt: skip
        """Build from an env without ``preview`` (current-driven); the arguments are :meth:`MpcPolicy.from_env`'s
        (``horizon`` in s, rounded down to whole blocks; 10 ms by default, half ``mpc``'s: the extrapolation
        drifts from the reference and the motion over a longer one, ``benchmarks/mpc_horizon.py``). ``project`` is
        off by default here: clipping the extrapolated reference to a band predicted on the extrapolated motion
        costs more than it gains at the higher velocities and on the road (``benchmarks/mpc_projection.py``)."""
        interface = env_interface(env)
        ts = interface.ts
        if interface.action_unit != "A":
            raise ValueError("mpc-causal is for the current-driven plants ('hammerstein', 'rig'); use mpc on 'linear'")
        model = check_model(forward, ts, "forward", interface.action_high)
        if not isinstance(model, GatedModel):
            raise ValueError(f"mpc-causal needs the gated forward model (current-independent memory), got {model!r}")
        observer = ExtendedStateObserver.bandwidth(interface.linear_params, ts, OMEGA_O_TS / ts if omega_o is None
                                                   else omega_o)  # fmt: skip
        steps = int(round(horizon / ts))
        steps -= steps % block
        return cls(interface, observer, steps or block, project, forward=model, block=block,
                   regularization=regularization, iterations=iterations, smoothing=smoothing)  # fmt: skip

    def physical(self, observation: np.ndarray) -> np.ndarray:
        """The first 8 entries in SI units (:meth:`ObservationPolicy.physical`): the preview, if any, is not read."""
        obs = np.asarray(observation, dtype=float)[..., :N_OBS]
        p = obs * self._scale[:N_OBS]
        p[..., OBS.PREV_ACTION] += self._mid
        return p

    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        v = phys[:, OBS.V]
        acc = (v - state[:, -1]) / self.ts
        if fresh is not None:
            acc[fresh] = 0.0  # no earlier sample of this episode
        tau, half = self._tau, self._half_tau2
        ahead = np.concatenate(
            [
                phys[:, OBS.REF, None] + phys[:, OBS.REF_RATE, None] * tau + phys[:, OBS.REF_ACC, None] * half,
                phys[:, OBS.X, None] + v[:, None] * tau + acc[:, None] * half,
                v[:, None] + acc[:, None] * tau,
            ],
            axis=1,
        )
        command = super()._command(np.concatenate([phys, ahead], axis=1), state[:, : self._inner_dim], fresh)
        state[:, -1] = v
        return command


#: the preview the registered ``mpc`` runs with: 20 ms at the default 0.1 ms sample time
MPC_PREVIEW = 200

register_policy(
    "mpc",
    MpcPolicy,
    family="controllers",
    default=False,
    env_kwargs={"preview": MPC_PREVIEW},
    description="receding-horizon MPC on the identified model with 20 ms of reference and motion preview",
)
register_policy(
    "mpc-causal",
    CausalMpcPolicy,
    family="controllers",
    default=False,
    description="mpc without preview: its 10 ms horizon predicted from the present reference, motion and their rates",
)
