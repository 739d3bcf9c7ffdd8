"""Levenberg–Marquardt least squares with adaptive damping and validation early stopping.

Minimises the mean squared error ``E(theta) = mean(r(theta)^2)`` of a residual vector ``r`` (M,) with
Jacobian ``J = dr/dtheta`` (M, P). Each iteration solves the damped Gauss–Newton system

    (J^T J + mu D) delta = -J^T r,      D = I ("identity", as MATLAB's trainlm) or diag(J^T J) ("marquardt")

and accepts ``theta + delta`` only if it lowers the loss: then ``mu`` is divided by ``mu_dec`` (towards
Gauss–Newton), otherwise ``mu`` is multiplied by ``mu_inc`` (towards a short gradient step) and the
system is solved again at the same ``theta``. Stops on: gradient norm, relative step, max iterations,
``mu > mu_max``, or ``max_fail`` consecutive iterations without a new best validation loss; with a
validation callable the parameters with the best validation loss are returned (trainlm's early stopping).
Generic: the model enters only through callables.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.linalg

ResidualJacobian = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
Residual = Callable[[np.ndarray], np.ndarray]


@dataclass
class LMResult:
    """Outcome of :func:`levenberg_marquardt`.

    ``theta`` is the returned solution (the best-validation parameters when a validation callable was
    given, else the last accepted ones); ``theta_last`` the last accepted parameters. Losses are MSEs in
    the residual's units squared. ``history`` has one entry per iteration (iteration 0 = start).
    """

    theta: np.ndarray
    theta_last: np.ndarray
    loss: float
    val_loss: float | None
    best_iteration: int
    n_iter: int
    reason: str
    history: list[dict[str, float]] = field(default_factory=list)
    time_s: float = 0.0


def _solve(a: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve a symmetric positive (semi)definite system; least squares if Cholesky fails."""
    try:
        c = scipy.linalg.cho_factor(a, lower=True, check_finite=False)
        return scipy.linalg.cho_solve(c, g, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return np.linalg.lstsq(a, g, rcond=None)[0]


def levenberg_marquardt(
    residual_jacobian: ResidualJacobian,
    theta0: np.ndarray,
    residual: Residual | None = None,
    validation: Callable[[np.ndarray], float] | None = None,
    *,
    max_iter: int = 100,
    mu0: float = 1e-3,
    mu_dec: float = 0.1,
    mu_inc: float = 10.0,
    mu_max: float = 1e10,
    mu_min: float = 1e-20,
    damping: Literal["identity", "marquardt"] = "identity",
    grad_tol: float = 1e-10,
    step_tol: float = 1e-10,
    loss_goal: float = 0.0,
    max_fail: int = 6,
    time_limit: float | None = None,
    callback: Callable[[dict[str, float]], None] | None = None,
) -> LMResult:
    """Levenberg–Marquardt minimisation of ``mean(r^2)`` (see the module docstring).

    Args:
        residual_jacobian: ``theta -> (r (M,), J (M, P))``.
        theta0: start parameters (P,).
        residual: ``theta -> r``, used for trial steps (cheaper than the Jacobian); defaults to
            ``residual_jacobian(theta)[0]``.
        validation: ``theta -> validation MSE``; enables early stopping and best-validation return.
        max_iter: maximum number of accepted-or-failed iterations (Jacobian evaluations).
        mu0, mu_dec, mu_inc, mu_max, mu_min: damping start, decrease/increase factors and bounds.
        damping: ``"identity"`` (mu I) or ``"marquardt"`` (mu diag(J^T J), scale invariant).
        grad_tol: stop when ``|J^T r| / M`` (gradient of the MSE / 2) falls below it.
        step_tol: stop when ``|delta| <= step_tol (|theta| + step_tol)`` for an accepted step.
        loss_goal: stop when the training MSE reaches it.
        max_fail: stop after this many consecutive iterations without improving the best validation loss.
        time_limit: stop after this many seconds (checked once per iteration).
        callback: called with each history entry (e.g. to update a progress bar).

    Returns:
        :class:`LMResult`.
    """
    t_start = time.perf_counter()
    theta = np.array(theta0, dtype=float)
    if theta.ndim != 1:
        raise ValueError(f"theta0 must be a 1-D parameter vector, got shape {theta.shape}")
    if damping not in ("identity", "marquardt"):
        raise ValueError(f"damping must be 'identity' or 'marquardt', got {damping!r}")
    if not (mu_dec < 1 < mu_inc):
        raise ValueError(f"need mu_dec < 1 < mu_inc, got {mu_dec}, {mu_inc}")
    residual = residual or (lambda th: residual_jacobian(th)[0])

    def loss_of(r: np.ndarray) -> float:
        return float(np.mean(r * r))

    r, jac = residual_jacobian(theta)
    loss = loss_of(r)
    if not np.isfinite(loss):
        raise ValueError("the residual at the start parameters is not finite")
    val = validation(theta) if validation is not None else None
    best_theta, best_val, best_it, n_fail = theta.copy(), val, 0, 0
    mu = float(mu0)
    history: list[dict[str, float]] = []

    def record(it: int, grad: float, step: float) -> None:
        entry = {
            "iteration": it,
            "loss": loss,
            "mu": mu,
            "grad_norm": grad,
            "step_norm": step,
            "time_s": time.perf_counter() - t_start,
        }
        if val is not None:
            entry["val_loss"] = val
        history.append(entry)
        if callback is not None:
            callback(entry)

    reason, it = "max_iter", 0
    m = r.size
    for it in range(1, max_iter + 1):
        g = jac.T @ r
        grad = float(np.linalg.norm(g)) / m
        if it == 1:
            record(0, grad, 0.0)
        if grad < grad_tol:
            reason = "grad_tol"
            it -= 1
            break
        if loss <= loss_goal:
            reason = "loss_goal"
            it -= 1
            break
        a = jac.T @ jac
        if damping == "identity":
            d = np.ones(a.shape[0])
        else:  # floor the diagonal so a parameter without influence still gets damped
            d = np.maximum(np.diag(a).copy(), 1e-12 * np.trace(a) / a.shape[0] + 1e-300)
        accepted, step = False, 0.0
        while mu <= mu_max:
            a_mu = a.copy()
            a_mu[np.diag_indices_from(a_mu)] += mu * d
            delta = _solve(a_mu, -g)
            trial = theta + delta
            r_trial = residual(trial)
            loss_trial = loss_of(r_trial)
            if np.isfinite(loss_trial) and loss_trial < loss:
                accepted, step = True, float(np.linalg.norm(delta))
                theta, loss = trial, loss_trial
                mu = max(mu * mu_dec, mu_min)
                break
            mu *= mu_inc
        if not accepted:
            record(it, grad, 0.0)
            reason = "mu_max"
            break
        if validation is not None:
            val = validation(theta)
            if val < best_val:
                best_theta, best_val, best_it, n_fail = theta.copy(), val, it, 0
            else:
                n_fail += 1
        else:
            best_theta, best_it = theta, it
        record(it, grad, step)
        if validation is not None and n_fail >= max_fail:
            reason = "validation"
            break
        if step <= step_tol * (float(np.linalg.norm(theta)) + step_tol):
            reason = "step_tol"
            break
        if time_limit is not None and time.perf_counter() - t_start > time_limit:
            reason = "time_limit"
            break
        if it < max_iter:
            r, jac = residual_jacobian(theta)
    final_loss = loss
    if validation is not None and best_it != it:
        final_loss = loss_of(residual(best_theta))
    return LMResult(
        theta=np.array(best_theta),
        theta_last=theta.copy(),
        loss=final_loss,
        val_loss=best_val,
        best_iteration=best_it,
        n_iter=it,
        reason=reason,
        history=history,
        time_s=time.perf_counter() - t_start,
    )
