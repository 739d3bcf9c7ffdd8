"""The limit (controllers.oracle): replay, gradient, optimality conditions, reachable references, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.optimize import lsq_linear

import mr_env  # noqa: F401
from controllers.oracle import LimitProblem, OraclePolicy, episode_problem
from controllers.registry import make_policy, policy_entry
from mr_env.plants.linear_block import LinearBlockParams
from mr_env.rollout import episode_metrics, run_policy

ENV = "MRDamperForceTracking-v0"
SHORT = {"duration": 0.3}


def _venv(n: int = 1, **kwargs):
    return gym.make_vec(ENV, num_envs=n, **{**SHORT, **kwargs})


def test_replay_matches_the_env():
    venv = _venv(2, excitation="road")
    policy = OraclePolicy(venv)
    ep = run_policy(venv, policy)
    for r in range(2):
        sol = policy.solutions[r]
        assert np.max(np.abs(sol.force - ep.force[:, r])) < 1e-9
        assert np.all((sol.action >= 0.0) & (sol.action <= venv.current_max))
    metrics = episode_metrics(ep, 0.1, venv.current_max)
    assert [m["rmse"] for m in metrics] == pytest.approx([policy.solutions[r].rmse for r in range(2)], rel=1e-9)


def test_single_env_gives_the_same_limit():
    env = gym.make(ENV, **SHORT)
    env.reset(seed=0)
    single = episode_problem(env).solve(maxiter=200)
    venv = _venv()
    venv.reset(seed=0)
    batched = episode_problem(venv).solve(maxiter=200)
    assert single.rmse == pytest.approx(batched.rmse, rel=1e-12)


@pytest.mark.parametrize("plant", ["hammerstein", "linear"])
def test_gradient_matches_finite_differences(plant):
    venv = _venv(plant=plant, reference="sine" if plant == "hammerstein" else "triangle")
    venv.reset(seed=3)
    p = episode_problem(venv)
    rng = np.random.default_rng(0)
    x = rng.uniform(p.low, p.high, p.n_steps)
    d = rng.normal(size=p.n_steps)
    _, g = p.objective(x)
    h = 1e-6 * (p.high - p.low)
    fd = (p.objective(x + h * d)[0] - p.objective(x - h * d)[0]) / (2 * h)
    assert g @ d == pytest.approx(fd, rel=1e-5)


def test_solution_satisfies_the_optimality_conditions():
    venv = _venv()
    venv.reset(seed=0)
    p = episode_problem(venv)
    sol = p.solve(maxiter=2000)
    _, g = p.objective(sol.action)
    scale = np.max(np.abs(p.objective(np.full(p.n_steps, 0.5 * (p.low + p.high)))[1]))
    lower, upper = sol.action <= p.low, sol.action >= p.high
    assert lower.any() and upper.any()  # the paper's sine is infeasible: both bounds are active somewhere
    free = ~(lower | upper)
    assert np.max(np.abs(g[free])) < 1e-3 * scale  # stationary where free
    assert np.all(g[lower] > -1e-3 * scale) and np.all(g[upper] < 1e-3 * scale)  # multipliers' signs
    assert sol.kkt < 1e-3


def test_a_reachable_reference_has_a_limit_of_zero():
    venv = _venv(reference="reachable")
    venv.reset(seed=1)
    sol = episode_problem(venv).solve()  # from the middle of the box, not from the hidden current
    assert sol.rmse < 0.05  # N, against a reference of several hundred N


def test_linear_block_is_convex_same_optimum_from_any_start():
    venv = _venv(plant="linear", reference="triangle")
    venv.reset(seed=0)
    p = episode_problem(venv)
    # with the env's ±5 kN box the 1 kN triangle is trackable: the optimum is 0 N, reached to the solver's accuracy
    assert p.solve().rmse < 0.05
    # a box of ±800 N binds: from either bound the solver reaches the same optimum
    narrow = LimitProblem(p.reference, p.delta, p.weight, LinearBlockParams(), venv.ts, -800.0, 800.0)
    a = narrow.solve(start=np.full(p.n_steps, -800.0), maxiter=3000)
    b = narrow.solve(start=np.full(p.n_steps, 800.0), maxiter=3000)
    assert a.rmse > 10.0
    assert a.rmse == pytest.approx(b.rmse, rel=1e-3)
    # and it is the QP's solution: lsq_linear on a short window of the same problem, with a box narrow enough
    # (±1 kN against a 2.5 kN triangle) that both bounds are active
    T, lo, hi = 400, -1000.0, 1000.0
    window = slice(1000, 1000 + T)
    small = LimitProblem(p.reference[window], p.delta[window], np.ones(T), LinearBlockParams(), venv.ts, lo, hi)
    G = np.stack([small.forward(np.eye(T)[j]) - small.forward(np.zeros(T)) for j in range(T)], axis=1)
    ref = small.reference - small.forward(np.zeros(T))
    qp = lsq_linear(G, ref, bounds=(lo, hi))
    ours = small.solve(maxiter=5000)
    best = np.sqrt(np.mean((G @ qp.x - ref) ** 2))
    assert best > 10.0  # the box binds
    assert ours.rmse == pytest.approx(best, rel=1e-3)


def test_the_limit_bounds_the_cascade():
    venv = _venv()
    oracle = episode_metrics(run_policy(venv, OraclePolicy(venv)), 0.1, 1.0)[0]["rmse"]
    cascade = episode_metrics(run_policy(venv, make_policy("cascade", venv)), 0.1, 1.0)[0]["rmse"]
    assert oracle < cascade


def test_rows_of_one_deterministic_scenario_are_solved_once():
    venv = _venv(2)
    policy = OraclePolicy(venv)
    run_policy(venv, policy)
    assert policy.solutions[0] is policy.solutions[1]


def test_on_the_rig_it_is_a_model_optimal_replay_not_a_bound():
    venv = _venv(plant="rig")
    policy = OraclePolicy(venv)
    assert not policy.is_bound
    run_policy(venv, policy)
    assert policy.solutions[0].rmse > 0
    assert policy_entry("oracle").bound


def test_bad_problems_raise():
    T = 10
    params = LinearBlockParams()
    with pytest.raises(ValueError, match="equal length"):
        LimitProblem(np.zeros(T), np.zeros(T - 1), np.ones(T), params, 1e-4, 0, 1)
    with pytest.raises(ValueError, match="at least one sample"):
        LimitProblem(np.zeros(T), np.zeros(T), np.zeros(T), params, 1e-4, 0, 1)
    with pytest.raises(ValueError, match="finite"):
        LimitProblem(np.full(T, np.nan), np.zeros(T), np.ones(T), params, 1e-4, 0, 1)
    with pytest.raises(ValueError, match="high > low"):
        LimitProblem(np.zeros(T), np.zeros(T), np.ones(T), params, 1e-4, 1, 0)
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        LimitProblem(np.zeros(T), np.zeros(T), np.ones(T), params, 1e-4, 0, 1, memory=np.zeros((T, 2)))
    with pytest.raises(ValueError, match="rho"):
        LimitProblem(np.zeros(T), np.zeros(T), np.ones(T), params, 1e-4, 0, 1, memory=np.zeros((T, 3)), rho=1.0)
    p = LimitProblem(np.zeros(T), np.zeros(T), np.ones(T), params, 1e-4, 0, 1)
    with pytest.raises(ValueError, match="start must have shape"):
        p.solve(start=np.zeros(T + 1))
