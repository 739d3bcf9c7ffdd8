"""The reward's gradient with respect to every action of an episode, through the identified model.

An off-policy learner improves its actor along ∂Q/∂a, which its critic has to learn; at 10 kHz, behind a 5 ms coil
lag and G(s), the critics trained here did not learn its sign (``benchmarks/critic_gradient.py``: 28–53 %
agreement with the cascade's correction). The identified Hammerstein model gives that derivative instead. Its
memory does not depend on the current (:mod:`mr_env.plants.gated`), so along an episode's piston motion the force
is

    u_k = ρ u_{k−1} + (1 − ρ) i_k,   w_k = a0_k + a1_k c_k + a2_k c_k²  (c = u / i_s),   F = G(w + δ)

and the episode's return R = −Σ_n ((F*_n − F_n) / s)² has, for every action a_k (i_k = I_max (a_k + 1) / 2), the
exact open-loop derivative (every other action held)

    ∂R/∂a_k = I_max/2 · Σ_{m ≥ k} (1 − ρ) ρ^{m−k} · ∂w_m/∂u_m · Σ_{j ≥ m} h_{j−m} · 2 (F*_{j+1} − F_{j+1}) / s²

with h the impulse response of G(s) from w_m to F_{m+1+·}: two anti-causal filters over the episode, the adjoint
of the model (:func:`reward_gradient`). F and F* are what the env measured and scored; only the Jacobian is the
model's. On the Hammerstein plant the model is the plant, and the derivative is the true one (with its variation
and δ ignored: a factor on its size, not its sign); on the rig it is the nominal model's, as in iterative learning
control. :mod:`agents.gradient_finetune` moves the actor along it.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from mr_env.plants.hammerstein import HammersteinPlant
from mr_env.plants.linear_block import discrete_tf, zoh_discretize


def _anticausal(b: list[float] | np.ndarray, a: list[float] | np.ndarray, x: np.ndarray) -> np.ndarray:
    """The adjoint of ``lfilter(b, a, ·)`` along axis 0: y_k = Σ_{j ≥ k} h_{j−k} x_j."""
    return lfilter(b, a, x[::-1], axis=0)[::-1]


class ModelJacobian:
    """The identified model's adjoint for episodes of ``n`` rows (see the module docstring).

    Args:
        ts: sample time (s).
        model: the forward model (shipped name or path), the gated one (its memory is current-independent).
        current_max: I_max (A): the action a ∈ [−1, 1] maps to i = I_max (a + 1) / 2.
    """

    def __init__(self, ts: float, model: str = "forward", current_max: float = 1.0) -> None:
        self.plant = HammersteinPlant(ts, model, current_max)
        if not self.plant.has_memory:
            raise ValueError(f"the action gradient needs the gated forward model; {self.plant.model_name} is not")
        self.ts, self.current_max = float(ts), float(current_max)
        gated = self.plant.model
        self.rho, self.inv_is = float(gated.rho), 1.0 / float(gated.scales["current"])
        params = self.plant.linear_params
        Ad, Bd = zoh_discretize(params.A, params.B, self.ts)
        self.num, self.den = discrete_tf(Ad, Bd[:, 0], params.gain)

    def memory(self, x1: np.ndarray, v1: np.ndarray) -> np.ndarray:
        """The model's coefficients (T, n, 3) (N) along the motion x_{k+1}, ẋ_{k+1} (T, n) (m, m/s), from rest."""
        return self.plant.memory(x1, v1)

    def forces(self, coef: np.ndarray, current: np.ndarray, delta: np.ndarray | float = 0.0) -> np.ndarray:
        """The model's forces F_{k+1} (T, n) (N) for currents i_k (T, n) (A) held, from rest (for checks)."""
        return self.plant.forced_from_memory(coef, current, np.broadcast_to(delta, current.shape))

    def reward_gradient(self, coef: np.ndarray, current: np.ndarray, error: np.ndarray, scale: float) -> np.ndarray:
        """∂R/∂a_k (T, n) of R = −Σ ((F* − F) / ``scale``)² for the episode whose currents i_k (T, n) (A) gave the
        errors ``error`` (T, n) = F*_{k+1} − F_{k+1} (N), along the memory ``coef`` (T, n, 3) (:meth:`memory`)."""
        current = np.asarray(current, dtype=float)
        u = lfilter([1.0 - self.rho], [1.0, -self.rho], current, axis=0)
        c = u * self.inv_is
        dw_du = (coef[..., 1] + 2.0 * coef[..., 2] * c) * self.inv_is
        lam = _anticausal(self.num, self.den, 2.0 * np.asarray(error, dtype=float) / scale**2)  # ∂R/∂w_m
        di = _anticausal([1.0 - self.rho], [1.0, -self.rho], lam * dw_du)  # ∂R/∂i_k
        return di * (0.5 * self.current_max)
