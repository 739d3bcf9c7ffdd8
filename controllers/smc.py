"""The sliding-mode force-tracking law, eqs. (8)-(19) of the paper as corrected in ERRATA.md.

With ``e = F* - F``, ``e' = F*' - K ẑ2`` (ẑ2 the observer's estimate of z2 = F'/K, N·s) and the sliding
variable ``s = c e + e'`` (N/s), the law is::

    u = [ c (F*' - K ẑ2) + F*'' + ε sw(s) + m s ] / K + a0 z1 + a1 ẑ2 - ẑ3,      z1 = F / K (measured)

``u`` and ẑ3 (the disturbance estimate) in N, ``c`` and ``m`` in 1/s, ``ε`` in N/s², ``K = gain`` (1/s²).
With exact estimates it gives ``s' = -ε sw(s) - m s`` and, on ``s = 0``, ``e' = -c e``: the error
dynamics have poles ``-c`` and ``-m``. ``sw`` is ``sign`` (the paper) or the boundary-layer saturation
``sat(s / φ)`` (``switching="sat"``, φ in N/s), the usual remedy for chattering under sampling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mr_env.plants.linear_block import LinearBlockParams

SWITCHING = ("sign", "sat")


@dataclass(frozen=True)
class SlidingModeGains:
    """Gains of the sliding-mode law.

    Attributes:
        c: sliding-surface slope (1/s): on ``s = 0`` the error decays as ``exp(-c t)``.
        eps: switching gain ε (N/s²).
        m: proportional reaching-law gain (1/s).
        switching: ``"sign"`` or ``"sat"`` (boundary layer of half-width ``phi``).
        phi: boundary-layer half-width (N/s), used with ``"sat"``.
    """

    c: float
    eps: float
    m: float
    switching: str = "sat"
    phi: float = 1.0

    def __post_init__(self) -> None:
        for name in ("c", "m", "phi"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"sliding-mode gain {name} must be a positive finite number, got {v!r}")
        if not (math.isfinite(self.eps) and self.eps >= 0):
            raise ValueError(f"sliding-mode gain eps must be a finite number >= 0 (N/s²), got {self.eps!r}")
        if self.switching not in SWITCHING:
            raise ValueError(f"switching must be one of {SWITCHING}, got {self.switching!r}")


class SlidingModeLaw:
    """Evaluates the ERRATA control law, vectorised over a batch (arrays of shape ``(n,)``).

    Args:
        params: the linear block (K, a0, a1).
        gains: :class:`SlidingModeGains`.
    """

    def __init__(self, params: LinearBlockParams, gains: SlidingModeGains) -> None:
        self.params = params
        self.gains = gains
        self._K = float(params.gain)
        self._a0_over_K = float(params.a0) / self._K  # a0 z1 = (a0 / K) F

    def surface(self, error: np.ndarray, error_rate: np.ndarray) -> np.ndarray:
        """Sliding variable ``s = c e + e'`` (N/s)."""
        return self.gains.c * error + error_rate

    def switch(self, s: np.ndarray) -> np.ndarray:
        """``sign(s)`` or ``sat(s / φ)`` (dimensionless, in [-1, 1])."""
        if self.gains.switching == "sign":
            return np.sign(s)
        return np.minimum(np.maximum(s / self.gains.phi, -1.0), 1.0)

    def __call__(
        self,
        force: np.ndarray,
        error: np.ndarray,
        z2_hat: np.ndarray,
        z3_hat: np.ndarray,
        ref_rate: np.ndarray,
        ref_acc: np.ndarray,
    ) -> np.ndarray:
        """Command ``u`` (N) from the measured force F (N), the tracking error e = F* - F (N), the estimates
        ẑ2 (N·s) and ẑ3 (N), and the reference derivatives F*' (N/s) and F*'' (N/s²)."""
        g = self.gains
        K = self._K
        e_rate = ref_rate - K * z2_hat
        s = g.c * error + e_rate
        return (
            (g.c * e_rate + ref_acc + g.eps * self.switch(s) + g.m * s) / K
            + self._a0_over_K * force
            + self.params.a1 * z2_hat
            - z3_hat
        )

    def command_one(
        self, force: float, error: float, z2_hat: float, z3_hat: float, ref_rate: float, ref_acc: float
    ) -> float:
        """:meth:`__call__` for one row in plain floats: the reference the cascade's compiled single-observation step
        (:func:`controllers.kernels.cascade_one`) is tested against."""
        g = self.gains
        K = self._K
        e_rate = ref_rate - K * z2_hat
        s = g.c * error + e_rate
        if g.switching == "sign":
            sw = (s > 0.0) - (s < 0.0)
        else:
            sw = min(max(s / g.phi, -1.0), 1.0)
        return (
            (g.c * e_rate + ref_acc + g.eps * sw + g.m * s) / K
            + self._a0_over_K * force
            + self.params.a1 * z2_hat
            - z3_hat
        )
