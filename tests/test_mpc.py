"""The env's preview option and the MPC that reads it (controllers.mpc)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from scipy.optimize import lsq_linear

import mr_env  # noqa: F401
from controllers.eso_smc import EsoSmcPolicy
from controllers.mpc import CAUSAL_HORIZON, CausalMpcPolicy, MpcPolicy, box_least_squares
from controllers.oracle import OraclePolicy
from controllers.registry import make_policy, policy_entry
from mr_env.env_config import OBS
from mr_env.rollout import episode_metrics, run_policy

ENV = "MRDamperForceTracking-v0"


# ---- preview ---------------------------------------------------------------------------------------
def test_default_observation_is_unchanged():
    env = gym.make(ENV)
    assert env.observation_space.shape == (len(OBS),)


def test_preview_entries_are_the_future_reference_and_motion():
    env = gym.make(ENV, preview=(1, 5, 40), duration=0.01)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8 + 9,) and env.observation_space.contains(obs)
    ep, s = env.unwrapped.episode, env.unwrapped.obs_scales
    T = env.unwrapped.n_steps
    for k in range(T):
        idx = np.minimum(k + np.array([1, 5, 40]), T)  # clamped at the last sample
        expect = np.concatenate(
            [ep.reference[0, idx] / s.force, ep.x[0, idx] / s.displacement, ep.v[0, idx] / s.velocity]
        )
        np.testing.assert_array_equal(obs[8:], expect.astype(np.float32))
        obs, *_ = env.step(np.array([0.2], np.float32))


def test_preview_rows_equal_the_single_env():
    kwargs = {"preview": 30, "excitation": "road", "reference": "reachable", "duration": 0.02}
    venv = gym.make_vec(ENV, num_envs=3, **kwargs)
    env = gym.make(ENV, **kwargs)
    ov, _ = venv.reset(seed=4)
    o, _ = env.reset(seed=5)
    np.testing.assert_array_equal(ov[1], o)
    for _ in range(venv.unwrapped.n_steps + 1):
        a = np.array([0.3], np.float32)
        ov, *_ = venv.step(np.repeat(a[None], 3, 0))
        if env.unwrapped._k < env.unwrapped.n_steps:
            o, *_ = env.step(a)
            np.testing.assert_array_equal(ov[1], o)


def test_preview_without_motion_and_bad_values():
    env = gym.make(ENV, preview=4, preview_motion=False)
    assert env.observation_space.shape == (12,)
    for bad in (-1, [0, 2], [1.5], "ab", []):
        with pytest.raises(ValueError, match="preview"):
            gym.make(ENV, preview=bad)


# ---- the box-constrained least squares ---------------------------------------------------------------
def test_box_least_squares_matches_scipy():
    rng = np.random.default_rng(0)
    for _ in range(30):
        A = rng.normal(size=(40, 12))
        b = rng.normal(size=40) * 3
        q = box_least_squares(A.T @ A, A.T @ b, 0.0, 1.0, rng.uniform(0, 1, 12))
        ref = lsq_linear(A, b, bounds=(0.0, 1.0)).x
        assert np.sum((A @ q - b) ** 2) == pytest.approx(np.sum((A @ ref - b) ** 2), rel=1e-8)
        assert np.all((q >= 0) & (q <= 1))


# ---- mpc -------------------------------------------------------------------------------------------
def test_mpc_needs_the_preview():
    with pytest.raises(ValueError, match="preview=P"):
        MpcPolicy.from_env(gym.make(ENV))
    with pytest.raises(ValueError, match="preview=P"):
        MpcPolicy.from_env(gym.make(ENV, preview=(1, 2, 4)))
    with pytest.raises(ValueError, match="preview_motion"):
        MpcPolicy.from_env(gym.make(ENV, preview=20, preview_motion=False))
    with pytest.raises(ValueError, match="block"):
        MpcPolicy.from_env(gym.make(ENV, preview=20), block=30)
    assert policy_entry("mpc").env_kwargs == {"preview": 200}


def test_mpc_is_near_the_limit_on_the_hammerstein_plant():
    venv = gym.make_vec(ENV, num_envs=1, preview=200, duration=0.5)
    mpc = episode_metrics(run_policy(venv, make_policy("mpc", venv)), 0.1, 1.0)[0]["rmse"]
    oracle = episode_metrics(run_policy(venv, OraclePolicy(venv)), 0.1, 1.0)[0]["rmse"]
    cascade = episode_metrics(run_policy(venv, make_policy("cascade", venv)), 0.1, 1.0)[0]["rmse"]
    assert oracle <= mpc <= 1.15 * oracle < cascade


def test_mpc_projects_the_raw_preview_onto_its_own_models_band():
    # v1 previews the raw reference (84 % of the paper's sine is out of reach); mpc clips it to the band its own
    # model predicts, which brings it nearer the limit than tracking the raw preview
    venv = gym.make_vec(mr_env.ENV_ID, num_envs=1, preview=200, duration=0.5)
    rmse = {}
    for project in (False, True):
        episode = run_policy(venv, MpcPolicy.from_env(venv, project=project))
        rmse[project] = episode_metrics(episode, 0.1, 1.0)[0]["rmse"]
    oracle = episode_metrics(run_policy(venv, OraclePolicy(venv)), 0.1, 1.0)[0]["rmse"]
    assert oracle <= rmse[True] <= 1.15 * oracle
    assert rmse[True] < 0.98 * rmse[False]
    # the band from rest under w = a0 + a1 c, c = i / i_s: -500 N at 0 A (G(s)'s gain is 579800/579900)
    mpc = MpcPolicy.from_env(venv)
    N = mpc.horizon
    coef, zero = np.tile([[-500.0, -800.0, 0.0]], (N, 1)), np.zeros(N)
    high, low = (mpc._project(np.full(N, f), zero, coef, zero) for f in (1e4, -1e4))
    assert np.all(low <= high) and np.all(high <= 0.0)
    at_max = -500.0 - 800.0 * mpc.high * mpc.inv_is
    np.testing.assert_allclose([high[-1], low[-1]], [-500.0, at_max], rtol=0.03)  # near settled by the horizon's end
    mid = 0.5 * (low + high)
    np.testing.assert_array_equal(mpc._project(mid, zero, coef, zero), mid)  # inside the band: unchanged


def test_mpc_on_the_linear_block_tracks_with_preview():
    venv = gym.make_vec(ENV, num_envs=1, plant="linear", reference="triangle", preview=20, duration=1.0)
    # Table I's mpc-preview: one command per sample over 2 ms, the linear-block ESO bandwidth
    policy = MpcPolicy.from_env(venv, omega_o=20000.0, block=1, horizon=0.002, smoothing=0.0, regularization=1e-6)
    mpc = episode_metrics(run_policy(venv, policy), 0.5, None)[0]
    eso_smc = episode_metrics(run_policy(venv, EsoSmcPolicy.from_env(venv)), 0.5, None)[0]
    assert mpc["max_error"] < 0.5 * eso_smc["max_error"] and mpc["rmse"] < eso_smc["rmse"]
    assert mpc["max_error"] < 0.402  # the paper's Table I triangle maximum, which the ESO-SMC misses


def test_mpc_rows_are_independent_and_restart():
    kwargs = {"preview": 50, "excitation": "road", "duration": 0.05}
    venv = gym.make_vec(ENV, num_envs=2, **kwargs)
    both = run_policy(venv, MpcPolicy.from_env(venv, horizon=0.005))
    one = gym.make_vec(ENV, num_envs=1, **kwargs)
    policy = MpcPolicy.from_env(one, horizon=0.005)
    first = run_policy(one, policy, seed=1)
    np.testing.assert_allclose(first.force[:, 0], both.force[:, 1], rtol=0, atol=1e-9)
    again = run_policy(one, policy, seed=1)  # a new episode: episode_start rebuilds the state
    np.testing.assert_array_equal(again.force, first.force)
    with pytest.raises(ValueError, match="NaN"):
        obs, _ = one.reset(seed=0)
        policy.predict(np.full_like(obs, np.nan))


# ---- mpc-causal: the same MPC, its preview predicted from the present samples ---------------------------------
V1 = mr_env.ENV_ID


def test_causal_mpc_reads_no_preview_and_beats_the_cascade_on_the_paper_sine():
    venv = gym.make_vec(V1, num_envs=1, duration=0.5)
    causal = episode_metrics(run_policy(venv, make_policy("mpc-causal", venv)), 0.1, 1.0)[0]["rmse"]
    cascade = episode_metrics(run_policy(venv, make_policy("cascade", venv)), 0.1, 1.0)[0]["rmse"]
    with_preview = gym.make_vec(V1, num_envs=1, duration=0.5, preview=200)
    mpc = episode_metrics(run_policy(with_preview, make_policy("mpc", with_preview)), 0.1, 1.0)[0]["rmse"]
    longer = episode_metrics(run_policy(venv, CausalMpcPolicy.from_env(venv, horizon=0.02)), 0.1, 1.0)[0]["rmse"]
    # both MPCs beat the cascade; the extrapolation over 20 ms costs more than the longer plan gains
    assert max(mpc, causal) < cascade and causal < longer
    # an env's preview is not read: the same actions with and without one
    again = run_policy(with_preview, make_policy("mpc-causal", with_preview))
    np.testing.assert_array_equal(again.force, run_policy(venv, make_policy("mpc-causal", venv)).force)


def test_causal_mpc_is_causal_and_checks_its_plant():
    def cut(t_cut):
        return lambda t: np.where(np.asarray(t) <= t_cut, 2500.0 * np.sin(16 * np.pi * np.asarray(t)), 800.0)

    c = 120
    runs = []
    for t_cut in (1.0, (c + 0.5) * 1e-4):
        venv = gym.make_vec(V1, num_envs=1, reference=cut(t_cut), duration=0.03)
        runs.append(run_policy(venv, make_policy("mpc-causal", venv)).current[:, 0])
    np.testing.assert_array_equal(runs[0][: c + 1], runs[1][: c + 1])  # the action at t_k reads nothing later
    assert not np.array_equal(runs[0], runs[1])
    with pytest.raises(ValueError, match="current-driven"):
        make_policy("mpc-causal", gym.make(V1, plant="linear"))


def test_mpc_causal_plans_10_ms_ahead_by_default():
    """The registered mpc-causal's horizon is CAUSAL_HORIZON (10 ms: benchmarks/mpc_horizon.py), mpc's 20 ms."""
    venv = gym.make_vec(mr_env.ENV_ID, num_envs=1, duration=0.05)
    causal = CausalMpcPolicy.from_env(venv)
    assert CAUSAL_HORIZON == 0.01 and causal.horizon == 100  # samples at the default 0.1 ms
    assert CausalMpcPolicy.from_env(venv, horizon=0.02).horizon == 200
    venv.close()


def test_mpc_horizon_benchmark_smoke(load_benchmark, tmp_path):
    bench = load_benchmark("mpc_horizon")
    out = tmp_path / "h.json"
    assert bench.main(["--limit", "1", "--seeds", "1", "--duration", "0.15", "--jobs", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    (row,) = data["rows"]
    assert row["scenario"] == "hammerstein/sine/sine-0.052/paper/none"
    assert set(row["rmse"]) == {"cascade", *map(bench.label, bench.HORIZONS), "mpc 10 ms", "mpc 20 ms"}
    assert data["shipped"] == "mpc-causal 10 ms" and data["geomean_hammerstein_sine"][data["shipped"]] == 1.0
