"""The linear block (eqs. 1-3): exact ZOH discretisation against SciPy's continuous-time solvers."""

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

from mr_env.plants import A0, A1, K_GAIN, LinearBlock, LinearBlockParams, zoh_discretize
from mr_env.plants.linear_block import LinearPlant


def _held_input(n, ts, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 500, n), np.arange(n + 1) * ts


@pytest.mark.parametrize("ts", [1e-5, 1e-4, 1e-3, 5e-3])
def test_zoh_matches_lsim_for_any_sample_time(ts):
    u, t = _held_input(400, ts)
    block = LinearBlock(ts)
    f = np.array([block.step_scalar(x) for x in u])
    _, y, _ = signal.lsim(signal.lti([K_GAIN], [1, A1, A0]), np.r_[u, u[-1]], t, interp=False)
    np.testing.assert_allclose(f, y[1:], atol=1e-9 * np.abs(y).max())


def test_zoh_matches_solve_ivp_with_disturbance():
    ts = 1e-4
    u, t = _held_input(300, ts, seed=1)
    delta = -79.58 * np.cos(4 * np.pi * t[:-1])
    block = LinearBlock(ts)
    f = np.array([block.step_scalar(a, d) for a, d in zip(u, delta, strict=True)])
    z = np.zeros(2)
    A = LinearBlockParams().A
    ref = []
    for k in range(len(u)):
        w = u[k] + delta[k]
        sol = solve_ivp(lambda _t, x, w=w: A @ x + np.array([0.0, w]), (0, ts), z, rtol=1e-11, atol=1e-15)
        z = sol.y[:, -1]
        ref.append(K_GAIN * z[0])
    np.testing.assert_allclose(f, ref, atol=1e-6 * np.abs(ref).max())


def test_batched_step_and_offline_simulate_equal_scalar_path():
    ts = 1e-4
    u, _ = _held_input(500, ts, seed=2)
    scalar = LinearBlock(ts)
    f1 = np.array([scalar.step_scalar(x) for x in u])
    batch = LinearBlock(ts, n=3)
    f3 = np.array([batch.step(np.array([x, 2 * x, 0.0])) for x in u])
    np.testing.assert_allclose(f3[:, 0], f1, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(f3[:, 1], 2 * f1, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(f3[:, 2], 0.0)
    np.testing.assert_allclose(LinearBlock(ts).simulate(u), f1, rtol=1e-9, atol=1e-9)


def test_static_gain_poles_and_reset():
    p = LinearBlockParams()
    assert p.dc_gain == pytest.approx(0.99983, abs=1e-5)
    np.testing.assert_allclose(sorted(p.poles(), key=np.imag), [-335.75 - 683.50j, -335.75 + 683.50j], atol=0.01)
    block = LinearBlock(1e-4)
    block.reset(1000.0)
    np.testing.assert_allclose(block.force, 1000.0)
    # holding u = a0/K * F keeps the steady state
    for _ in range(100):
        block.step_scalar(1000.0 * A0 / K_GAIN)
    np.testing.assert_allclose(block.force, 1000.0, rtol=1e-9)


def test_zoh_of_singular_matrix_is_exact():
    # integrator: x' = u  ->  Ad = 1, Bd = ts
    Ad, Bd = zoh_discretize(np.zeros((1, 1)), np.ones((1, 1)), 0.01)
    np.testing.assert_allclose(Ad, [[1.0]])
    np.testing.assert_allclose(Bd, [[0.01]])


@pytest.mark.parametrize("ts", [0.0, -1e-4, float("nan"), float("inf")])
def test_bad_sample_time_raises(ts):
    with pytest.raises(ValueError, match="sample time"):
        LinearBlock(ts)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="a1"):
        LinearBlockParams(a1=-1.0)
    with pytest.raises(ValueError, match="batch size"):
        LinearBlock(1e-4, n=0)
    with pytest.raises(ValueError, match="action_range"):
        LinearPlant(1e-4, action_range=(10.0, -10.0))
