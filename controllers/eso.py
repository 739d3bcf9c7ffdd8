"""Discrete linear extended state observer (ESO) for the linear block, eqs. (4)-(7) of the paper.

Augmented model (eq. 4 with φ = z3' = 0, ERRATA.md), state ``z = (z1, z2, z3)``::

    z1' = z2                                  z1 = F / K        (N·s², K in 1/s²)
    z2' = -a0 z1 - a1 z2 + z3 + u             z2 = F' / K       (N·s)
    z3' = 0                                   z3 = δ            (N, the lumped disturbance)
    F   = K z1                                u: force command  (N)

The observer corrects with ``+L (F - F̂)`` (ERRATA sign convention; the paper's ``-v (F̂ - F)`` with
``C = [-K, 0, 0]`` is unstable for its printed gains). It runs on the *exact zero-order-hold*
discretisation ``(Ad, Bd)`` of the augmented model (``mr_env.plants.linear_block.zoh_discretize``), in
the *current-estimator* (correct-then-predict) form, so the estimate used at ``t_k`` already contains the
measurement ``F_k``::

    predict:  z̄_k = Ad ẑ_{k-1} + Bd u_{k-1}
    correct:  ẑ_k = z̄_k + L (F_k - K z̄_k,1)

The estimation error obeys ``ε_{k+1} = (I - L C) Ad ε_k`` (plus the unmodelled change of δ over a
sample), so the observer poles are the eigenvalues of ``(I - L C) Ad``.

Gain presets
------------
``bandwidth`` (default, ``omega_o`` in rad/s): all three discrete poles at ``exp(-ω_o Ts)``.
``paper``: the printed gains read as a correction, L_c = (1e-3, 2, 1) (ERRATA.md). They are continuous
gains; they are discretised by *pole mapping*: the eigenvalues ``s_i`` of the continuous error matrix
``A - L_c C`` (-625.5 ± 1318j and -0.272 rad/s) are mapped to ``z_i = exp(s_i Ts)`` and placed on the
exact ZOH model, so the discrete observer has the continuous observer's error dynamics sampled at
``Ts``. Both presets go through :func:`current_estimator_gain`, which handles the repeated poles of the
bandwidth design with Ackermann's formula (``scipy.signal.place_poles`` cannot place a pole with
multiplicity above the rank of ``C``, which is 1 here).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mr_env.plants.linear_block import LinearBlockParams, zoh_discretize

#: The paper's printed observer gains, read as the correction ``+L (F - F̂)`` (ERRATA.md).
PAPER_GAINS = (1e-3, 2.0, 1.0)


def augmented_model(params: LinearBlockParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous ``(A, B, C)`` of eq. (4) (φ = 0): A is 3×3, B is 3×1 (u in N), C is 1×3 (F = K z1)."""
    A = np.zeros((3, 3))
    A[:2, :2] = params.A
    A[1, 2] = 1.0  # δ enters beside u
    B = np.array([[0.0], [1.0], [0.0]])
    C = np.array([[params.gain, 0.0, 0.0]])
    return A, B, C


def _format_eigs(eigs: np.ndarray) -> str:
    return "[" + ", ".join(f"{complex(e):.6g}" for e in np.sort_complex(np.asarray(eigs, dtype=complex))) + "]"


def continuous_error_poles(params: LinearBlockParams, gains: Sequence[float]) -> np.ndarray:
    """Eigenvalues (rad/s) of ``A - L C`` for continuous correction gains ``L`` (``ẑ' = … + L (F - F̂)``)."""
    A, _, C = augmented_model(params)
    L = np.asarray(gains, dtype=float).reshape(3, 1)
    return np.linalg.eigvals(A - L @ C)


def current_estimator_gain(Ad: np.ndarray, C: np.ndarray, ts: float, poles: Sequence[complex]) -> np.ndarray:
    """Gain ``L`` (shape (n,)) of the current estimator ``x̂ = x̄ + L (y - C x̄)`` for ``x_{k+1} = Ad x_k``,
    ``y = C x`` (single output), such that ``(I - L C) Ad`` has the discrete ``poles``.

    Ackermann's formula gives the predictor gain ``L' = p(Ad) O⁻¹ e_n`` (``O`` the observability matrix);
    then ``L = Ad⁻¹ L'``, since ``(I - L C) Ad = Ad⁻¹ (Ad - L' C) Ad``. With a fast sample rate ``Ad ≈ I``
    and ``O`` is numerically singular (cond ~ 1e15 for the ESO at 10 kHz), so the formula is evaluated in
    the δ-operator form ``D = (Ad - I) / ts``: ``p(Ad) = ts^n q(D)`` with ``q(s) = Π (s - (z_i - 1)/ts)``,
    and ``O = T O_D`` with ``T`` lower triangular, ``T[n-1, n-1] = ts^(n-1)``, which gives
    ``L' = ts q(D) O_D⁻¹ e_n`` with a well-conditioned ``O_D``. Unlike ``scipy.signal.place_poles`` this
    places repeated poles (the gain of a single-output observer is unique).

    Args:
        Ad: discrete state matrix (n, n).
        C: output row (n,) or (1, n).
        ts: sample time (s).
        poles: n discrete poles (complex ones in conjugate pairs), each of modulus < 1.
    """
    n = Ad.shape[0]
    C = np.asarray(C, dtype=float).reshape(1, n)
    z = np.asarray(poles, dtype=complex).ravel()
    if z.size != n:
        raise ValueError(f"the model has {n} states: give {n} discrete poles, got {z.size}")
    if not np.all(np.isfinite(z)):
        raise ValueError(f"discrete observer poles must be finite, got {_format_eigs(z)}")
    if np.any(np.abs(z) >= 1.0):
        raise ValueError(f"discrete observer poles must lie inside the unit circle, got {_format_eigs(z)}")
    q = np.poly((z - 1.0) / ts)
    if np.max(np.abs(q.imag)) > 1e-9 * np.max(np.abs(q)):
        raise ValueError(f"complex poles must come in conjugate pairs, got {_format_eigs(z)}")
    q = q.real
    D = (Ad - np.eye(n)) / ts
    rows = [C]
    for _ in range(n - 1):
        rows.append(rows[-1] @ D)
    O_D = np.vstack(rows)
    qD = np.zeros((n, n))
    for coef in q:  # Horner: q(D)
        qD = qD @ D + coef * np.eye(n)
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    L_pred = ts * qD @ np.linalg.solve(O_D, e_n)
    return np.linalg.solve(Ad, L_pred)


def observer_gain(params: LinearBlockParams, ts: float, poles: Sequence[complex]) -> np.ndarray:
    """ESO current-estimator gain ``L`` (3,) placing the eigenvalues of ``(I - L C) Ad`` at ``poles``
    (three discrete poles inside the unit circle) on the exact ZOH augmented model."""
    A, B, C = augmented_model(params)
    Ad, _ = zoh_discretize(A, B, ts)
    return current_estimator_gain(Ad, C, ts, poles)


class ExtendedStateObserver:
    """Discrete third-order linear ESO of the linear block, batched; the state lives with the caller.

    The observer holds only constant matrices and scratch buffers; its state ``z`` (shape ``(n, 3)``,
    columns ẑ1 = F̂/K in N·s², ẑ2 = F̂'/K in N·s, ẑ3 = δ̂ in N) is passed in and updated in place, so a policy can
    keep it in its SB3-style ``state`` array.

    Use a constructor classmethod: :meth:`bandwidth`, :meth:`paper`, :meth:`from_continuous_gains` or
    :meth:`from_poles`; or pass a discrete current-estimator gain directly.

    Args:
        params: the linear block the observer models (K, a0, a1).
        ts: sample time (s).
        gain: discrete current-estimator gain ``L`` (3,). Raises ``ValueError`` naming the eigenvalues of
            ``(I - L C) Ad`` when they are not all inside the unit circle.
    """

    def __init__(self, params: LinearBlockParams, ts: float, gain: Sequence[float]) -> None:
        self.params = params
        self.ts = float(ts)
        A, B, C = augmented_model(params)
        self.Ad, Bd = zoh_discretize(A, B, self.ts)
        self.Bd = Bd[:, 0].copy()
        L = np.asarray(gain, dtype=float).ravel()
        if L.shape != (3,) or not np.all(np.isfinite(L)):
            raise ValueError(f"observer gain must be 3 finite numbers, got {gain!r}")
        self.gain = L
        self.C = C[0].copy()
        eigs = self.poles
        if np.any(np.abs(eigs) >= 1.0):
            raise ValueError(
                "unstable observer: eigenvalues of (I - L C) Ad must lie inside the unit circle, got "
                f"{_format_eigs(eigs)} (moduli {np.round(np.abs(eigs), 6).tolist()})"
            )
        self._K = float(params.gain)
        self._AdT = np.ascontiguousarray(self.Ad.T)
        self._Ad_rows, self._Bd_list, self._L_list = self.Ad.tolist(), self.Bd.tolist(), self.gain.tolist()
        self._buf: np.ndarray | None = None  # scratch, resized to the batch on first use
        self._innov = np.empty(0)

    # -- constructors -------------------------------------------------------------------------------
    @classmethod
    def from_poles(cls, params: LinearBlockParams, ts: float, poles: Sequence[complex]) -> ExtendedStateObserver:
        """Observer with the given discrete poles (inside the unit circle)."""
        return cls(params, ts, observer_gain(params, ts, poles))

    @classmethod
    def bandwidth(cls, params: LinearBlockParams, ts: float, omega_o: float) -> ExtendedStateObserver:
        """Bandwidth-parameterised observer: all three discrete poles at ``exp(-omega_o ts)`` (rad/s)."""
        if not np.isfinite(omega_o) or omega_o <= 0:
            raise ValueError(f"observer bandwidth omega_o must be a positive number of rad/s, got {omega_o!r}")
        return cls.from_poles(params, ts, [np.exp(-omega_o * ts)] * 3)

    @classmethod
    def from_continuous_gains(
        cls, params: LinearBlockParams, ts: float, gains: Sequence[float]
    ) -> ExtendedStateObserver:
        """Discretise continuous correction gains ``L_c`` (``ẑ' = Aẑ + Bu + L_c (F - F̂)``) by pole mapping.

        Raises ``ValueError`` naming the eigenvalues of ``A - L_c C`` when any is not in the open left
        half-plane (e.g. the paper's printed ``v = (-1e-3, -2, -1)`` taken literally).
        """
        s = continuous_error_poles(params, gains)
        if np.any(s.real >= 0):
            raise ValueError(
                "unstable observer: eigenvalues of A - L C must have negative real parts, got "
                f"{_format_eigs(s)} rad/s for L = {tuple(float(g) for g in gains)}"
            )
        return cls.from_poles(params, ts, np.exp(s * ts))

    @classmethod
    def paper(cls, params: LinearBlockParams, ts: float) -> ExtendedStateObserver:
        """The paper's printed gains, L_c = (1e-3, 2, 1), discretised by pole mapping (see module doc)."""
        return cls.from_continuous_gains(params, ts, PAPER_GAINS)

    # -- properties ---------------------------------------------------------------------------------
    @property
    def error_matrix(self) -> np.ndarray:
        """``(I - L C) Ad``: the discrete estimation-error transition matrix."""
        return (np.eye(3) - np.outer(self.gain, self.C)) @ self.Ad

    @property
    def poles(self) -> np.ndarray:
        """Discrete observer poles (eigenvalues of :attr:`error_matrix`)."""
        return np.linalg.eigvals(self.error_matrix)

    @property
    def continuous_poles(self) -> np.ndarray:
        """Equivalent continuous poles ``log(z) / Ts`` (rad/s)."""
        return np.log(self.poles.astype(complex)) / self.ts

    # -- the hot path -------------------------------------------------------------------------------
    def reset(self, z: np.ndarray, force: np.ndarray, rows: np.ndarray | slice = slice(None)) -> None:
        """Initialise ``z[rows]`` at rest on the measured force ``force[rows]`` (N): ẑ = (F/K, 0, 0)."""
        z[rows, 0] = force[rows] / self._K
        z[rows, 1:] = 0.0

    def update(self, z: np.ndarray, force: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """One step in place: predict with the input applied over the last sample, correct with ``F_k``.

        Args:
            z: estimate at ``t_{k-1}``, shape ``(n, 3)``, float64; overwritten with the estimate at ``t_k``.
            force: measured force ``F_k`` (N), shape ``(n,)``.
            u_prev: input actually applied over ``[t_{k-1}, t_k)`` (N), shape ``(n,)``.

        Returns:
            ``z`` (the same array).
        """
        if self._buf is None or self._buf.shape != z.shape:
            self._buf = np.empty_like(z)
            self._innov = np.empty(z.shape[0])
        buf, innov = self._buf, self._innov
        np.matmul(z, self._AdT, out=buf)  # Ad ẑ, in row-vector form
        np.multiply.outer(u_prev, self.Bd, out=z)
        z += buf  # z̄_k = Ad ẑ_{k-1} + Bd u_{k-1}
        np.multiply(z[:, 0], -self._K, out=innov)
        innov += force  # F_k - F̄_k
        np.multiply.outer(innov, self.gain, out=buf)
        z += buf  # ẑ_k = z̄_k + L (F_k - F̄_k)
        return z

    def update_one(self, z: list[float], force: float, u_prev: float) -> list[float]:
        """:meth:`update` for one row in plain floats (the single-observation fast path): returns ẑ_k."""
        # written out (the same operations, in the same order, as the row-by-row sums): a comprehension's calls
        # cost more than the arithmetic here
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = self._Ad_rows
        (b0, b1, b2), (l0, l1, l2) = self._Bd_list, self._L_list
        z0, z1, z2 = z
        zb0 = a00 * z0 + a01 * z1 + a02 * z2 + b0 * u_prev
        zb1 = a10 * z0 + a11 * z1 + a12 * z2 + b1 * u_prev
        zb2 = a20 * z0 + a21 * z1 + a22 * z2 + b2 * u_prev
        innov = force - self._K * zb0
        return [zb0 + l0 * innov, zb1 + l1 * innov, zb2 + l2 * innov]
