"""A linear tracking differentiator (TD): F*' and F*'' from samples of F* alone (paper, Remark 3).

The TD is a discrete observer of the sampled signal modelled as a polynomial of degree ``order - 1``
(``v^(order) = 0``), state ``x = (v, v', …, v^(order-1))``::

    x_{k+1} = Φ x_k,   Φ = exp(N Ts)   (N the shift matrix: Φ[i, j] = Ts^(j-i) / (j-i)!)
    x̂_k = Φ x̂_{k-1} + L (v_k - [Φ x̂_{k-1}]_0)          (current estimator: uses v_k)

with all poles of ``(I - L C) Φ`` at ``exp(-ω Ts)``, placed by the same Ackermann routine as the ESO
(:func:`controllers.eso.current_estimator_gain`). Modelling the *signal* (not a staircase into a
continuous filter) means the estimates at ``t_k`` are exact for polynomials of degree < ``order``, and
for a sinusoid of frequency ω_s the estimate of the i-th derivative is off by about
``binom(order, i) (ω_s/ω)^(order-i)`` relative: the usual TD lag appears only at order ``order - i``.
With ``order=4`` and ω = 5000 rad/s the 8 Hz sine's F*'' is within 0.1 %.

Corners (the triangle's slope reversals) are not polynomial: there the estimates ring for ~``order/ω``.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.eso import current_estimator_gain


class TrackingDifferentiator:
    """Linear TD of ``order`` states with all poles at ``exp(-omega ts)``; batched, caller-held state.

    The state ``x`` (shape ``(n, order)``) holds the estimates of ``v, v', v'', …`` and is updated in place.

    Args:
        omega: TD bandwidth ω (rad/s), > 0. Higher: less lag, more noise (no noise in the linear study).
        ts: sample time (s).
        order: number of states (>= 3, so that v'' is estimated); default 4.
    """

    def __init__(self, omega: float, ts: float, order: int = 4) -> None:
        if not (math.isfinite(omega) and omega > 0):
            raise ValueError(f"TD bandwidth omega must be a positive number of rad/s, got {omega!r}")
        if int(order) != order or order < 3:
            raise ValueError(f"TD order must be an integer >= 3 (states v, v', v'', ...), got {order!r}")
        self.omega = float(omega)
        self.ts = float(ts)
        self.order = n = int(order)
        Phi = np.zeros((n, n))
        for i in range(n):
            for j in range(i, n):
                Phi[i, j] = self.ts ** (j - i) / math.factorial(j - i)
        C = np.zeros(n)
        C[0] = 1.0
        self.Phi = Phi
        self.gain = current_estimator_gain(Phi, C, self.ts, [math.exp(-self.omega * self.ts)] * n)
        self._PhiT = np.ascontiguousarray(Phi.T)
        self._buf: np.ndarray | None = None

    @property
    def state_dim(self) -> int:
        """Number of state entries per row (= order)."""
        return self.order

    @property
    def poles(self) -> np.ndarray:
        """Discrete poles, eigenvalues of ``(I - L C) Φ``."""
        C = np.zeros(self.order)
        C[0] = 1.0
        return np.linalg.eigvals((np.eye(self.order) - np.outer(self.gain, C)) @ self.Phi)

    def reset(self, x: np.ndarray, value: np.ndarray, rows: np.ndarray | slice = slice(None)) -> None:
        """Initialise ``x[rows]`` at rest on ``value[rows]`` (signal unit): derivatives 0."""
        x[rows, 0] = value[rows]
        x[rows, 1:] = 0.0

    def update(self, x: np.ndarray, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance ``x`` in place to the sample ``value`` (shape ``(n,)``, signal unit); return views of the
        estimates ``(v', v'')`` (signal unit per s and per s²) at this sample, shape ``(n,)`` each."""
        if self._buf is None or self._buf.shape != x.shape:
            self._buf = np.empty_like(x)
        np.matmul(x, self._PhiT, out=self._buf)  # prediction Φ x̂_{k-1}
        x[...] = self._buf
        innov = value - x[:, 0]
        np.multiply.outer(innov, self.gain, out=self._buf)
        x += self._buf
        return x[:, 1], x[:, 2]
