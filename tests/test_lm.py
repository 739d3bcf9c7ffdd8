"""Levenberg–Marquardt on problems with known solutions."""

from __future__ import annotations

import numpy as np
import pytest

from mr_env.identification.lm import levenberg_marquardt


def test_linear_least_squares_one_step() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(60, 5))
    b = rng.normal(size=60)
    res = levenberg_marquardt(lambda th: (a @ th - b, a), np.zeros(5), mu0=1e-14, max_iter=1)
    np.testing.assert_allclose(res.theta, np.linalg.lstsq(a, b, rcond=None)[0], atol=1e-10)
    assert res.n_iter == 1


def _rosenbrock(th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y = th
    return np.array([10 * (y - x * x), 1 - x]), np.array([[-20 * x, 10.0], [-1.0, 0.0]])


@pytest.mark.parametrize("damping", ["identity", "marquardt"])
def test_rosenbrock(damping: str) -> None:
    res = levenberg_marquardt(_rosenbrock, np.array([-1.2, 1.0]), max_iter=200, damping=damping)
    np.testing.assert_allclose(res.theta, [1.0, 1.0], atol=1e-6)
    assert res.reason in ("grad_tol", "step_tol", "loss_goal")
    losses = [h["loss"] for h in res.history]
    assert all(b <= a for a, b in zip(losses, losses[1:], strict=False)), "accepted steps never raise the loss"


def test_exponential_fit_with_noise() -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0, 3, 200)
    y = 2.5 * np.exp(-1.3 * t) + 0.01 * rng.normal(size=t.size)

    def rj(th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, k = th
        e = np.exp(-k * t)
        return a * e - y, np.stack([e, -a * t * e], axis=1)

    res = levenberg_marquardt(rj, np.array([1.0, 0.1]))
    np.testing.assert_allclose(res.theta, [2.5, 1.3], rtol=0.02)
    # at the minimum the gradient is ~0: compare with the normal-equation solution by Gauss-Newton
    r, jac = rj(res.theta)
    assert np.linalg.norm(jac.T @ r) < 1e-8


def test_validation_early_stopping_returns_best() -> None:
    """A validation loss that rises after iteration 2 stops the run and returns the iteration-2 parameters."""
    a = np.eye(3)
    b = np.array([1.0, 2.0, 3.0])
    seen: list[np.ndarray] = []

    def val(th: np.ndarray) -> float:
        seen.append(th.copy())
        return [5.0, 4.0, 3.0, 3.5, 3.6, 3.7][min(len(seen) - 1, 5)]

    res = levenberg_marquardt(lambda th: (a @ th - b, a), np.zeros(3), validation=val, mu0=10.0, max_fail=3,
                              max_iter=50, grad_tol=0.0, step_tol=0.0)  # fmt: skip
    assert res.reason == "validation"
    assert res.best_iteration == 2
    np.testing.assert_array_equal(res.theta, seen[2])
    assert res.val_loss == 3.0
    assert res.n_iter == 5


def test_mu_max_stop_and_bad_args() -> None:
    # a residual whose trial steps never improve: the damping grows past mu_max
    def rj(th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0 + th[0] ** 2]), np.array([[1.0]])  # wrong Jacobian: every step uphill

    res = levenberg_marquardt(rj, np.array([0.0]), mu_max=1e6)
    assert res.reason == "mu_max"
    np.testing.assert_array_equal(res.theta, [0.0])
    with pytest.raises(ValueError, match="damping"):
        levenberg_marquardt(rj, np.array([0.0]), damping="nope")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="not finite"):
        levenberg_marquardt(lambda th: (np.array([np.nan]), np.ones((1, 1))), np.array([0.0]))
