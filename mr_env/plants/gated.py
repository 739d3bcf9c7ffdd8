"""The project's forward model of the MR damper's nonlinear block: a current-gated hysteretic RNN.

    i_k ──► coil lag u ─────────────────────────────────────────────┐
                                                                     ▼
    x_{k+1}, ẋ_{k+1} ──► recurrent layer of hysteresis units z ──► w = Σ_j b_j(u) (P_j · φ) ──► G(s) ──► F
                          (state z_{k+1} = cell(z_k, ẋ_{k+1}))          φ = [z; Δz; x; ẋ],  b = (1, c, c²)

The paper (Sec. II-B, Fig. 7) feeds current, displacement and velocity into one Elman layer. Under the
time-varying currents a controller commands, that network drives its context state with the current and
leaves the envelope a damper can produce (1.6 kN outside it, 1.2 kN at rest: ``benchmarks/plant_validity.py
--models forward-elman``); an Elman layer with tanh context units in place of the hysteresis units below,
trained in torch, stayed far from the paper's targets (``mr_env/models/README.md``). This model keeps the
paper's layout — a recurrent hidden layer whose units feed back their own previous state, then a linear
output, then G(s) — and changes what physics says:

* **The coil lag** is an explicit first-order block in front (the modified Bouc–Wen model's
  u̇ = -η (u - i); η = 190 1/s by default, or chosen from a grid on the data), exact for a held current:
  u_{k+1} = ρ u_k + (1 - ρ) i_k, ρ = exp(-η Ts). u stays inside [0, I_max] whatever i does.
* **The recurrent layer's units are hysteresis operators** driven by the piston motion only. Unit j has
  a state z_j ∈ (-1, 1), a flip rate κ_j (1/m) and a relaxation speed β_j (m/s); with r = ẋ - β_j z_j it
  follows dz/dt = κ_j r (1 - z²) while |z| grows and κ_j r while it shrinks (the Bouc–Wen law with
  n = 2, β = γ, in normalised form), integrated exactly over a sample for a held r:
  z' = (z + tanh s)/(1 + z tanh s) (towards saturation) or z + s, s = κ_j r Ts. A unit can neither leave
  (-1, 1) nor overshoot at any step size, and with the piston at rest it relaxes to 0.
  The units span a grid of (κ, β) (a Prandtl–Ishlinskii-like bank, the recurrent weights of an echo-state
  network): identification fits the output layer and η, which is linear least squares and deterministic.
* **The current gates the output**: w = f_s Σ_j b_j P_j φ, b = (1, c, c²), c = u / i_s — the Bouc–Wen
  force α(u) z + c0(u) ẋ with α and c0 quadratic in u. φ holds each unit's state and its increment per
  sample (Δz / (κ Ts v_s): G(s) smooths the output, so w needs the knee's rate as well), x and ẋ. (A basis
  in the lag's rate d = (i - u)/i_s fitted slightly better but left the envelope further under fast
  switching, so it is not used.)

What follows by construction, not by clamping:

* for any current sequence the memory z is the one of a constant current, so w(t) lies between the
  constant-current responses wherever w is monotone in c over [0, I_max] (measured, not assumed:
  ``benchmarks/plant_validity.py``);
* every feature is odd in the motion (a damper's F(-x, -ẋ) = -F(x, ẋ) about mid-stroke) and there is no
  bias: from rest with the piston at rest w = 0 at every current; after the piston stops the units relax
  to 0 and so does the force.

Inference is NumPy (:class:`GatedStepper`, no allocation per step) with the hysteresis units' step compiled
(:mod:`mr_env.plants.hysteresis` over :mod:`mr_env.plants.kernels`, bitwise the NumPy step); identification is
:mod:`mr_env.identification.gated_fit` (NumPy least squares, seconds). The matched inverse model is
:mod:`mr_env.plants.gated_inverse`, and one row in plain floats (the controllers' single-observation path)
:mod:`mr_env.plants.gated_scalar`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mr_env.plants.hysteresis import HysteresisWork, hysteresis_step
from mr_env.plants.model_file import SignalSpec, file_header, register_format

FORMAT = "mrdamper-gated"
FORMAT_VERSION = 1
#: Number of output basis functions: (1, c, c²).
N_BASIS = 3


class _Sequences:
    """What the gated models share: whole-sequence simulation through their stepper, and saving."""

    def stepper(self, n: int) -> Any:  # pragma: no cover - overridden
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:  # pragma: no cover - overridden
        raise NotImplementedError

    def simulate(self, inputs: np.ndarray) -> np.ndarray:
        """Sequences (T, 3) or (T, n, 3) of the stepper's inputs -> outputs (T,) or (T, n), from rest
        (a forward model: (i_k, x_{k+1}, ẋ_{k+1}) -> w_k; the inverse: (F_k, x_k, ẋ_k) -> current)."""
        x = np.asarray(inputs, dtype=float)
        squeeze = x.ndim == 2
        x = x[:, None] if squeeze else x
        out = self.stepper(x.shape[1]).simulate(x)
        return out[:, 0] if squeeze else out

    def save(self, path: str | Path) -> Path:
        """Write the model file (JSON)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        return path


class _Stepping:
    """What the gated steppers share: running whole sequences (T, n, 3) from rest."""

    n: int
    inputs: np.ndarray

    def reset(self, rows: np.ndarray | slice = slice(None)) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def step(self) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def simulate(self, inputs: np.ndarray) -> np.ndarray:
        """Run sequences ``inputs`` (T, n, 3) from rest through this stepper; outputs (T, n)."""
        x = np.asarray(inputs, dtype=float)
        if x.ndim != 3 or x.shape[1:] != (self.n, 3):
            raise ValueError(f"inputs must have shape (T, {self.n}, 3), got {x.shape}")
        self.reset()
        out = np.empty(x.shape[:2])
        for t in range(x.shape[0]):
            self.inputs[...] = x[t]
            out[t] = self.step()
        return out


class GatedModel(_Sequences):
    """A current-gated hysteretic RNN forward model in physical units (see the module docstring).

    Args:
        kappa, beta: (H,) flip rates (1/m) and relaxation speeds (m/s) of the hysteresis units.
        P: (3, 2H + 2) output weights on φ = [z; Δz/(κ Ts v_s); x/x_s; ẋ/v_s] for the basis (1, c, c²),
            c = u / i_s.
        eta: coil-lag rate η (1/s).
        ts: sample time (s).
        scales: ``{"x": m, "v": m/s, "current": A, "force": N}`` normalisation constants.
        current_range: (low, high) currents (A) the model was identified on.
        linear_block: G(s) coefficients ``{"gain", "a0", "a1"}`` the output feeds, or None.
        metadata: free JSON-serialisable information (training, validation).
    """

    kind = "forward"

    def __init__(
        self,
        kappa: np.ndarray,
        beta: np.ndarray,
        P: np.ndarray,
        eta: float,
        ts: float,
        scales: Mapping[str, float],
        current_range: Sequence[float] = (0.0, 2.0),
        linear_block: Mapping[str, float] | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        self.kappa = np.array(kappa, dtype=float).reshape(-1)
        self.beta = np.array(beta, dtype=float).reshape(-1)
        self.P = np.array(P, dtype=float)
        H = self.kappa.size
        if self.beta.shape != (H,) or self.P.shape != (N_BASIS, 2 * H + 2):
            raise ValueError(
                f"gated model weights must have shapes kappa (H,), beta (H,), P ({N_BASIS}, 2H + 2); "
                f"got {self.kappa.shape}, {self.beta.shape}, {self.P.shape}"
            )
        for name, a in (("kappa", self.kappa), ("beta", self.beta), ("P", self.P)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"gated model weights {name} contain NaN or infinite values")
        if not (np.all(self.kappa > 0) and np.all(self.beta >= 0)):
            raise ValueError("hysteresis units need kappa > 0 (1/m) and beta >= 0 (m/s)")
        if not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
            raise ValueError(f"sample time ts must be a positive number of seconds, got {ts!r}")
        if not (math.isfinite(eta) and eta > 0):
            raise ValueError(f"coil-lag rate eta must be a positive number (1/s), got {eta!r}")
        self.ts, self.eta = float(ts), float(eta)
        try:
            self.scales = {k: float(scales[k]) for k in ("x", "v", "current", "force")}
        except (KeyError, TypeError):
            raise ValueError(f"scales must give x, v, current and force, got {scales!r}") from None
        if not all(math.isfinite(v) and v > 0 for v in self.scales.values()):
            raise ValueError(f"scales must be positive numbers, got {dict(scales)}")
        lo, hi = (float(c) for c in current_range)
        if not (0.0 <= lo < hi):
            raise ValueError(f"current_range must be (low, high) with 0 <= low < high (A), got {current_range!r}")
        self.current_range = (lo, hi)
        self.linear_block = dict(linear_block) if linear_block is not None else None
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.source: str | None = None
        self.inputs = (SignalSpec("current", "A"), SignalSpec("displacement", "m"), SignalSpec("velocity", "m/s"))
        self.output = SignalSpec("force_nl", "N")

    # -- structure -----------------------------------------------------------------------------------
    @property
    def n_hidden(self) -> int:
        return self.kappa.size

    @property
    def hidden(self) -> tuple[int, ...]:
        """Hidden layer sizes (for reports; the state also holds the lag, see :attr:`state_dim`)."""
        return (self.n_hidden,)

    @property
    def n_features(self) -> int:
        return 2 * self.n_hidden + 2

    @property
    def state_dim(self) -> int:
        """Per-copy state: the units z (H) and the effective current u (1)."""
        return self.n_hidden + 1

    @property
    def n_params(self) -> int:
        return self.P.size + 2 * self.n_hidden + 1

    @property
    def rho(self) -> float:
        """Per-sample decay of the coil lag, exp(-η Ts)."""
        return math.exp(-self.eta * self.ts)

    def stepper(self, n: int) -> GatedStepper:
        return GatedStepper(self, n)

    # -- offline ---------------------------------------------------------------------------------------
    def features(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """φ (T, n, 2H + 2) for motion sequences (T,) or (T, n) (m, m/s): the units start at rest at t_0 and
        step on ẋ_1, ẋ_2, … (φ_k uses the motion up to x_k, ẋ_k), as :class:`GatedStepper` does."""
        x, v = np.broadcast_arrays(np.asarray(x, float), np.asarray(v, float))
        x2 = x.reshape(x.shape[0], -1)
        v2 = v.reshape(v.shape[0], -1)
        T, n = x2.shape
        H = self.n_hidden
        out = np.empty((T, n, self.n_features))
        z = np.zeros((n, H))
        new = np.empty_like(z)
        dscale = 1.0 / (self.kappa * self.ts * self.scales["v"])
        out[0, :, : 2 * H] = 0.0  # at rest at t_0; z_k = cell(z_(k-1), ẋ_k), as the stepper
        work = HysteresisWork(z.shape, self.kappa, self.beta, self.ts)
        for k in range(1, T):
            hysteresis_step(z, v2[k][:, None], self.kappa, self.beta, self.ts, out=new, work=work)
            out[k, :, :H] = new
            out[k, :, H : 2 * H] = (new - z) * dscale
            z, new = new, z
        out[..., 2 * H] = x2 / self.scales["x"]
        out[..., 2 * H + 1] = v2 / self.scales["v"]
        return out

    def memory(self, x: np.ndarray, v: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        """The output's basis coefficients (T, n, 3) (N) along motion sequences ``x``, ``v`` (T, n) (m, m/s),
        from rest: row k is what :class:`GatedStepper` computes on (x_{k+1}, ẋ_{k+1}) = (x[k], v[k]), bitwise
        (the same stepper runs the sweep). With them a step needs only the coil lag and the quadratic in c.

        ``state`` (n, n_hidden), if given, holds the units' states to start from and receives the final ones
        (a sequence run a window at a time: bitwise the whole sequence's coefficients)."""
        x, v = np.asarray(x, float), np.asarray(v, float)
        if x.ndim != 2 or x.shape != v.shape:
            raise ValueError(f"x and v must be (T, n) arrays of the same shape, got {x.shape} and {v.shape}")
        st = self.stepper(max(x.shape[1], 1))
        if state is not None:
            st._z[...] = state
        out = np.empty((*x.shape, N_BASIS))
        for k in range(x.shape[0]):
            out[k] = st.step_memory(x[k], v[k])
        if state is not None:
            state[...] = st._z
        return out

    def effective_current(self, current: np.ndarray, u0: float | np.ndarray | None = None) -> np.ndarray:
        """u_k (A) for currents i_k held over each sample: u_{k+1} = ρ u_k + (1 - ρ) i_k, (T,) or (T, n).

        ``u0`` (u at the first sample) defaults to the first current: a data set's test settled at it."""
        from scipy.signal import lfilter

        i = np.asarray(current, dtype=float)
        u0 = np.broadcast_to(i[0] if u0 is None else np.asarray(u0, float), i.shape[1:])
        rho = self.rho
        # y_k = ρ y_{k-1} + (1 - ρ) s_k with s_k = i_{k-1} and s_0 = 0, initial condition y_0 = u0
        shifted = np.concatenate([np.zeros_like(i[:1]), i[:-1]], axis=0)
        u, _ = lfilter([1.0 - rho], [1.0, -rho], shifted, axis=0, zi=np.asarray(u0, float).reshape((1, *i.shape[1:])))
        return u

    def coefficients(self, phi: np.ndarray) -> np.ndarray:
        """The output's basis coefficients (…, 3) in N: w = a0 + a1 c + a2 c²."""
        return self.scales["force"] * (phi @ self.P.T)

    def gated_output(self, coef: np.ndarray, u: np.ndarray) -> np.ndarray:
        """w (N) = a0 + a1 c + a2 c², c = u / i_s, from basis coefficients (…, 3) and the effective current u (A)."""
        c = np.asarray(u, float) / self.scales["current"]
        return coef[..., 0] + c * (coef[..., 1] + c * coef[..., 2])

    def nonlinear_force(self, current: np.ndarray, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """w (N) aligned with a data set's samples (T,) or (T, n): w_k from u_k (the currents before t_k,
        :meth:`effective_current`) and the motion up to x_k, ẋ_k."""
        current = np.asarray(current, float)
        shape = np.broadcast_shapes(current.shape, np.shape(x), np.shape(v))
        phi = self.features(np.broadcast_to(x, shape), np.broadcast_to(v, shape)).reshape((*shape, self.n_features))
        return self.gated_output(self.coefficients(phi), self.effective_current(np.broadcast_to(current, shape)))

    # -- files -------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            **file_header(FORMAT, FORMAT_VERSION, self),
            "current_range": list(self.current_range),
            "scales": self.scales,
            "eta": self.eta,
            "kappa": self.kappa.tolist(),
            "beta": self.beta.tolist(),
            "P": self.P.tolist(),
            "linear_block": self.linear_block,
            "metadata": self.metadata,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> GatedModel:
        where = f"{source}: "
        if not isinstance(d, Mapping):
            raise ValueError(f"{where}a gated model must be a JSON object")
        for key in ("kappa", "beta", "P", "eta", "ts", "scales", "current_range"):
            if key not in d:
                raise ValueError(f"{where}gated model file lacks the field {key!r}")
        if d.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"{where}format_version {d.get('format_version')!r} is not supported (expected {FORMAT_VERSION})"
            )
        if d.get("kind") != "forward":
            raise ValueError(f"{where}a gated model is a forward model, got kind {d.get('kind')!r}")
        try:
            model = cls(
                np.asarray(d["kappa"], float), np.asarray(d["beta"], float), np.asarray(d["P"], float),
                float(d["eta"]), float(d["ts"]), d["scales"], d["current_range"], d.get("linear_block"),
                d.get("metadata"),
            )  # fmt: skip
        except (TypeError, ValueError, KeyError) as exc:
            raise ValueError(f"{where}{exc}") from None
        model.source = source
        return model

    def __repr__(self) -> str:
        lo, hi = self.current_range
        units = f"{self.n_hidden} hysteresis units"
        return f"GatedModel(forward, {units}, eta={self.eta:.1f}/s, {lo:g}-{hi:g} A, ts={self.ts:g} s)"


class GatedStepper(_Stepping):
    """Batched one-sample stepping of a :class:`GatedModel`, no allocation per step.

    Same interface as :class:`mr_env.plants.rnn.RNNStepper`: fill :attr:`inputs` (n, 3) with
    (i_k, x_{k+1}, ẋ_{k+1}), call :meth:`step` for w_k (n,). Every operation is elementwise per row (no
    matrix product across rows), so a row gives bitwise the same numbers at any batch size. The state per
    copy is [z (H), u].
    """

    def __init__(self, model: GatedModel, n: int) -> None:
        if int(n) != n or n < 1:
            raise ValueError(f"batch size n must be a positive integer, got {n!r}")
        self.model = model
        self.n = int(n)
        H = model.n_hidden
        s = model.scales
        self._H = H
        self._kappa, self._beta, self._ts = model.kappa, model.beta, model.ts
        # state buffer [z_new | z_old] (n, 2H): the coefficients are one elementwise product and row sum
        self._zz = np.zeros((self.n, 2 * H))
        self._z, self._zold = self._zz[:, :H], self._zz[:, H:]
        self._Q, self._Px, self._Pv = output_weights(model)
        self._v = np.zeros((self.n, 1))
        self._work = HysteresisWork((self.n, H), model.kappa, model.beta, model.ts)
        self._inv_is = 1.0 / s["current"]
        self._rho = model.rho
        self._u = np.zeros(self.n)
        self._c = np.zeros(self.n)
        self._coef = np.zeros((self.n, N_BASIS))
        self._tmp = np.zeros((self.n, N_BASIS))
        self._y = np.zeros(self.n)
        #: writable view of the next step's physical inputs (n, 3): current (A), x (m), ẋ (m/s)
        self.inputs = np.zeros((self.n, 3))
        self.state_dim = model.state_dim

    def reset(self, rows: np.ndarray | slice = slice(None)) -> None:
        """Put copies ``rows`` at rest: z = 0, u = 0."""
        self._zz[rows] = 0.0
        self._u[rows] = 0.0

    def step(self) -> np.ndarray:
        """Advance every copy one sample on :attr:`inputs`; returns w (n,) in N (an internal buffer)."""
        inp = self.inputs
        coef = self.step_memory(inp[:, 1], inp[:, 2])
        return self.output(inp[:, 0], coef[:, 0], coef[:, 1], coef[:, 2])

    def step_memory(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Advance the hysteresis units one sample on the motion ``x``, ``v`` (n,) at its end (m, m/s); returns
        the coefficients (n, 3) of w = a0 + a1 c + a2 c² (N, an internal buffer). The current plays no part:
        a whole episode's memory can be run ahead of the controller (:meth:`GatedModel.memory`)."""
        self._v[:, 0] = v
        self._zold[...] = self._z
        hysteresis_step(self._zold, self._v, self._kappa, self._beta, self._ts, out=self._z, work=self._work)
        coef, tmp = self._coef, self._tmp
        # a = [z_new | z_old] Q^T: einsum's own loop (no BLAS), so a row's sum is the same at any batch size
        np.einsum("nk,jk->nj", self._zz, self._Q, out=coef)
        np.multiply(x[:, None], self._Px, out=tmp)
        coef += tmp
        np.multiply(v[:, None], self._Pv, out=tmp)
        coef += tmp
        return coef

    def output(self, i: np.ndarray, a0: np.ndarray, a1: np.ndarray, a2: np.ndarray) -> np.ndarray:
        """Advance the coil lag one sample on the currents ``i`` (n,) (A) and return w (n,) (N, an internal
        buffer) for the memory's coefficients ``a0, a1, a2`` (n,) each (:meth:`output_one`: one row in floats)."""
        # coil lag: u_{k+1} = ρ u_k + (1 - ρ) i_k
        self._u -= i
        self._u *= self._rho
        self._u += i
        np.multiply(self._u, self._inv_is, out=self._c)
        # w = a0 + c (a1 + c a2)
        y, c = self._y, self._c
        np.multiply(a2, c, out=y)
        y += a1
        y *= c
        y += a0
        return y

    def output_one(self, i: float, a0: float, a1: float, a2: float) -> float:
        """:meth:`output` for row 0 in plain floats (the single env's step): the same operations in the same
        order, so bitwise the same number."""
        u = (float(self._u[0]) - i) * self._rho + i
        self._u[0] = u
        c = u * self._inv_is
        return (a2 * c + a1) * c + a0

    @property
    def w_zero(self) -> np.ndarray:
        """After :meth:`step`: w (N) at zero effective current for the present memory, (n,), a live view."""
        return self._coef[:, 0]

    @property
    def basis_coefficients(self) -> np.ndarray:
        """After :meth:`step`: the coefficients (n, 3) of w = a0 + a1 c + a2 c² (N), a live view."""
        return self._coef

    def band(self, current_max: float) -> tuple[np.ndarray, np.ndarray]:
        """After :meth:`step`: w (N) the same memory gives at u = 0 and at u = ``current_max`` (n,) each.

        Exact for this structure (the memory does not depend on the current): no second network copy."""
        coef = self._coef
        c = current_max * self._inv_is
        return coef[:, 0].copy(), coef[:, 0] + c * (coef[:, 1] + c * coef[:, 2])

    def current_for(self, w: np.ndarray, current_max: float) -> np.ndarray:
        """After :meth:`step`: the effective current u in [0, ``current_max``] (A) whose output is closest
        to ``w`` (N) for the present memory (the model's static inverse)."""
        return _solve_current(self._coef.T, np.asarray(w, float), self._inv_is, current_max)

    def get_state(self, out: np.ndarray, rows: slice | None = None) -> None:
        rows = slice(0, self.n) if rows is None else rows
        out[:, : self._H] = self._z[rows]
        out[:, self._H] = self._u[rows]

    def set_state(self, state: np.ndarray, rows: slice | None = None) -> None:
        rows = slice(0, self.n) if rows is None else rows
        self._z[rows] = state[:, : self._H]
        self._u[rows] = state[:, self._H]


def output_weights(model: GatedModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The output layer in physical units: ``a = Q [z_new | z_old] + Px x + Pv ẋ`` (N), Q (3, 2H), Px, Pv (3,)."""
    H, s = model.n_hidden, model.scales
    Pn = model.P * s["force"]  # (3, 2H + 2)
    dscale = 1.0 / (model.kappa * model.ts * s["v"])
    # a_j = z_new·(Pz_j + Pd_j/d) - z_old·(Pd_j/d) + x Px_j + v Pv_j
    Q = np.ascontiguousarray(np.hstack([Pn[:, :H] + Pn[:, H : 2 * H] * dscale, -Pn[:, H : 2 * H] * dscale]))
    return Q, Pn[:, 2 * H] / s["x"], Pn[:, 2 * H + 1] / s["v"]


def _solve_current(coef: np.ndarray, w: np.ndarray, inv_is: float, current_max: float) -> np.ndarray:
    """Per row, the u in [0, current_max] minimising |a0 + a1 c + a2 c² - w| (c = u inv_is)."""
    a0, a1, a2 = coef[0], coef[1], coef[2]
    cmax = current_max * inv_is
    # candidates: both ends and the real roots of a2 c² + a1 c + (a0 - w) = 0 inside [0, cmax]
    d = a1 * a1 - 4.0 * a2 * (a0 - w)
    sq = np.sqrt(np.maximum(d, 0.0))
    small = np.abs(a2) < 1e-12 * (np.abs(a1) + 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        lin = np.where(np.abs(a1) > 0, (w - a0) / a1, 0.0)
        r1 = np.where(small, lin, (-a1 + sq) / (2.0 * a2))
        r2 = np.where(small, lin, (-a1 - sq) / (2.0 * a2))
    # the first candidate with the least error (argmin's choice), candidate by candidate: no stacked copies
    best = np.zeros_like(w)
    err = np.abs(a0 + best * (a1 + best * a2) - w)
    for c in (np.full_like(w, cmax), np.minimum(np.maximum(r1, 0.0), cmax), np.minimum(np.maximum(r2, 0.0), cmax)):
        np.copyto(c, 0.0, where=c != c)  # NaN (a 0/0 root) -> 0
        e = np.abs(a0 + c * (a1 + c * a2) - w)
        better = e < err
        np.copyto(best, c, where=better)
        np.copyto(err, e, where=better)
    return best / inv_is


register_format(FORMAT, lambda d, path: GatedModel.from_dict(d, source=f"model file {path}"))
