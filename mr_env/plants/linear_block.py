"""The linear block of the Hammerstein model, eqs. (1)-(3) of the paper.

    G(s) = K / (s^2 + a1 s + a0),   K = 579800, a0 = 579900, a1 = 671.5

State space (eq. 2/3), with the lumped disturbance δ entering beside the input u::

    z1' = z2
    z2' = -a0 z1 - a1 z2 + u + δ
    F   = K z1

``u`` and ``δ`` are forces in newtons (the nonlinear block's output), ``F`` is the damper force in N.
The plant is discretised *exactly* for a zero-order-hold input (matrix exponential), for any sample time,
so a step of the discrete model equals the continuous model sampled at ``Ts`` with u, δ held constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

#: The paper's identified coefficients (eq. 1).
K_GAIN = 579800.0
A0 = 579900.0
A1 = 671.5


@dataclass(frozen=True)
class LinearBlockParams:
    """Coefficients of G(s) = gain / (s^2 + a1 s + a0) (SI: gain, a0 in s^-2, a1 in s^-1)."""

    gain: float = K_GAIN
    a0: float = A0
    a1: float = A1

    def __post_init__(self) -> None:
        for name in ("gain", "a0", "a1"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"LinearBlockParams.{name} must be a positive finite number, got {v!r}")

    @property
    def A(self) -> np.ndarray:
        """Continuous state matrix of eq. (2)."""
        return np.array([[0.0, 1.0], [-self.a0, -self.a1]])

    @property
    def B(self) -> np.ndarray:
        """Input matrix of eq. (2) (u and δ share it)."""
        return np.array([[0.0], [1.0]])

    @property
    def C(self) -> np.ndarray:
        """Output matrix, F = gain * z1."""
        return np.array([[self.gain, 0.0]])

    @property
    def dc_gain(self) -> float:
        """G(0) = gain / a0 (dimensionless)."""
        return self.gain / self.a0

    def poles(self) -> np.ndarray:
        """Poles of G(s) in rad/s."""
        return np.roots([1.0, self.a1, self.a0])


def zoh_discretize(A: np.ndarray, B: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: ``x[k+1] = Ad x[k] + Bd u[k]``.

    Uses the block matrix exponential ``expm([[A, B], [0, 0]] ts)`` (Van Loan), valid for singular ``A``
    (the ESO's augmented model has an integrator). ``ts`` in seconds, must be positive.
    """
    if not np.isfinite(ts) or ts <= 0:
        raise ValueError(f"sample time ts must be a positive finite number of seconds, got {ts!r}")
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * ts)
    return E[:n, :n].copy(), E[:n, n:].copy()


class LinearBlock:
    """The linear block (eq. 3) as a discrete plant, batched over ``n`` independent copies.

    ``step(u, delta)`` advances the state by one sample with ``u`` and ``delta`` (N) held constant and
    returns the new force ``F = gain * z1`` (N). ``u``/``delta`` may be scalars or arrays of shape
    ``(n,)``. The state is stored in ``self.z`` with shape ``(n, 2)``; for ``n == 1`` scalar helpers
    avoid array allocation on the hot path.

    Args:
        ts: sample time in s (> 0).
        params: coefficients of G(s); defaults to the paper's eq. (1).
        n: batch size (number of independent plants).
    """

    def __init__(self, ts: float, params: LinearBlockParams | None = None, n: int = 1) -> None:
        if int(n) != n or n < 1:
            raise ValueError(f"batch size n must be a positive integer, got {n!r}")
        self.params = params or LinearBlockParams()
        self.ts = float(ts)
        self.n = int(n)
        self.Ad, self.Bd = zoh_discretize(self.params.A, self.params.B, self.ts)
        self.Bd = self.Bd[:, 0].copy()
        # Plain floats for the scalar hot path (no array work per step).
        (self._a11, self._a12), (self._a21, self._a22) = self.Ad.tolist()
        self._b1, self._b2 = self.Bd.tolist()
        self._gain = float(self.params.gain)
        self.z = np.zeros((self.n, 2))

    def reset(self, force: float | np.ndarray = 0.0) -> None:
        """Reset to the steady state that holds ``force`` (N) with zero rate (rest for 0)."""
        self.z[:, 0] = np.asarray(force, dtype=float) / self._gain
        self.z[:, 1] = 0.0

    @property
    def force(self) -> np.ndarray:
        """Present output force F = gain * z1 (N), shape ``(n,)``."""
        return self._gain * self.z[:, 0]

    @property
    def force_rate(self) -> np.ndarray:
        """Present dF/dt = gain * z2 (N/s), shape ``(n,)``."""
        return self._gain * self.z[:, 1]

    def step(self, u: float | np.ndarray, delta: float | np.ndarray = 0.0) -> np.ndarray:
        """Advance one sample with input ``u`` and disturbance ``delta`` (N) held; return F (N), ``(n,)``."""
        w = np.asarray(u, dtype=float) + delta
        z1 = self.z[:, 0].copy()
        z2 = self.z[:, 1]
        self.z[:, 0] = self._a11 * z1 + self._a12 * z2 + self._b1 * w
        self.z[:, 1] = self._a21 * z1 + self._a22 * z2 + self._b2 * w
        return self._gain * self.z[:, 0]

    def step_scalar(self, u: float, delta: float = 0.0) -> float:
        """Scalar fast path for ``n == 1``: advance one sample, return F (N) as a float."""
        w = u + delta
        z = self.z[0]
        z1, z2 = float(z[0]), float(z[1])
        n1 = self._a11 * z1 + self._a12 * z2 + self._b1 * w
        z[1] = self._a21 * z1 + self._a22 * z2 + self._b2 * w
        z[0] = n1
        return self._gain * n1

    def simulate(self, w: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        """Simulate a whole input sequence ``w = u + δ`` (N) from rest, offline; F after each step (N).

        ``w`` has shape ``(T,)`` or ``(T, ...)`` (time first). Equivalent to calling :meth:`step` ``T``
        times from ``z = 0`` but runs as one ``scipy.signal.lfilter`` over the exact discrete transfer
        function (used by identification, where it is applied to Jacobian columns too). ``state`` (2, ...)
        (the filter's, zero at rest), if given, is the state to start from and receives the final one: a
        sequence simulated a window at a time gives bitwise the whole sequence's forces.
        """
        from scipy.signal import lfilter

        num, den = discrete_tf(self.Ad, self.Bd, self._gain)
        if state is None:
            return lfilter(num, den, np.asarray(w, dtype=float), axis=0)
        force, state[...] = lfilter(num, den, np.asarray(w, dtype=float), axis=0, zi=state)
        return force


def discrete_tf(Ad: np.ndarray, Bd: np.ndarray, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """z-domain coefficients (in z^-1) of ``y[k] = gain * x1[k+1]``, ``x[k+1] = Ad x[k] + Bd u[k]``.

    From the Markov parameters h0 = C Bd, h1 = C Ad Bd and the characteristic polynomial
    [1, a1, a2] of Ad (Cayley-Hamilton): H(z) = (h0 + (h1 + a1 h0) z^-1) / (1 + a1 z^-1 + a2 z^-2).
    """
    C = np.array([gain, 0.0])
    Bd = np.asarray(Bd, dtype=float).reshape(2)
    den = np.poly(Ad)
    h0 = float(C @ Bd)
    h1 = float(C @ Ad @ Bd)
    return np.array([h0, h1 + den[1] * h0]), den


class LinearPlant:
    """The paper's simulation plant (Section IV, ERRATA.md): the action is the force command ``u`` (N) into
    the linear block, δ is added at the same input, the piston motion is ignored.

    Args:
        ts: sample time (s).
        action_range: physical range (N) that the normalised action [-1, 1] spans.
        params: coefficients of G(s) (eq. 1 by default).
    """

    action_unit = "N"
    action_name = "force command u"
    supports_variation = False

    def __init__(
        self,
        ts: float,
        action_range: tuple[float, float] = (-5000.0, 5000.0),
        params: LinearBlockParams | None = None,
    ) -> None:
        lo, hi = (float(v) for v in action_range)
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ValueError(
                f"action_range must be a finite (low, high) pair with high > low (N), got {action_range!r}"
            )
        self.action_low, self.action_high = lo, hi
        self.ts = float(ts)
        self.linear_params = params or LinearBlockParams()
        self.configure(1)

    def configure(self, n: int) -> None:
        self.n = int(n)
        self.block = LinearBlock(self.ts, self.linear_params, self.n)

    def reset(self, rows: np.ndarray, scales: np.ndarray | None = None) -> None:
        self.block.z[rows] = 0.0

    @property
    def force(self) -> np.ndarray:
        return self.block.force

    def step(self, action, delta, x0, v0, x1, v1) -> np.ndarray:
        return self.block.step(action, delta)

    def step_scalar(self, action: float, delta: float, x0: float, v0: float, x1: float, v1: float) -> float:
        return self.block.step_scalar(action, delta)
