"""Cascade controllers (lag-aware and the paper's), current-driven baselines and ``mrdamper evaluate``."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import mr_env  # noqa: F401  (registers the env)
from controllers.baselines import ClippedOptimalPolicy, ConstantCurrentPolicy, CurrentPidPolicy, InverseOnlyPolicy
from controllers.cascade import CascadePolicy
from controllers.paper_cascade import PaperCascadePolicy
from mr_env.rollout import run_policy
from mrdamper.cli import main

ENV_ID = "MRDamperForceTracking-v0"


def _env(duration: float = 0.3, **kwargs):
    return gym.make(ENV_ID, duration=duration, **kwargs)


def _rollout(env, policy, seed: int = 0):
    """One episode with ``policy``; returns (t, errors, actions, states)."""
    obs, _ = env.reset(seed=seed)
    ts = env.unwrapped.ts
    state, start = None, np.ones(1, dtype=bool)
    errors, actions, states = [], [], []
    done = False
    k = 0
    while not done:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, _, term, trunc, info = env.step(action)
        errors.append(float(info["error"]))
        actions.append(np.asarray(action).copy())
        states.append(np.array(state, copy=True))
        done = term or trunc
        k += 1
    t = ts * np.arange(1, k + 1)
    return t, np.array(errors), np.array(actions), np.array(states)


def _rmse(env, policy, settle: float = 0.1) -> float:
    t, e, _, _ = _rollout(env, policy)
    return float(np.sqrt(np.mean(e[t > settle] ** 2)))


@pytest.fixture(scope="module")
def env():
    e = _env(0.3)
    yield e
    e.close()


# ---- CascadePolicy -------------------------------------------------------------------------------
def test_cascade_predict_shapes(env):
    policy = CascadePolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8,)
    action, state = policy.predict(obs, state=None, episode_start=np.ones(1, dtype=bool))
    assert action.dtype == np.float32 and action.shape == (1,)
    assert state.shape == (1, policy.state_dim)
    batch = np.stack([obs] * 3)
    action_b, state_b = policy.predict(batch, state=None, episode_start=np.ones(3, dtype=bool))
    assert action_b.shape == (3, 1) and state_b.shape == (3, policy.state_dim)
    assert np.all(np.abs(action_b) <= 1.0)


def test_cascade_batch_matches_single():
    envs = [_env(0.1) for _ in range(2)]
    policy = CascadePolicy.from_env(envs[0])
    obs = [e.reset(seed=s)[0] for s, e in enumerate(envs)]
    states = [None, None]
    state_b, start = None, np.ones(2, dtype=bool)
    for _ in range(50):
        singles = []
        for j in range(2):
            a, states[j] = policy.predict(obs[j], state=states[j], episode_start=start[:1], deterministic=True)
            singles.append(a)
        action_b, state_b = policy.predict(np.stack(obs), state=state_b, episode_start=start, deterministic=True)
        start = np.zeros(2, dtype=bool)
        np.testing.assert_allclose(action_b[:, 0], np.concatenate(singles), rtol=0, atol=1e-9)
        obs = [e.step(singles[j])[0] for j, e in enumerate(envs)]
    for e in envs:
        e.close()


def test_cascade_rejects_linear_plant():
    e = _env(0.1, plant="linear")
    with pytest.raises(ValueError, match="current"):
        CascadePolicy.from_env(e)
    e.close()


def test_cascade_rejects_model_at_other_sample_time(env):
    with pytest.raises(ValueError, match=r"ts = "):
        CascadePolicy.from_env(env, forward="forward-utfsm")


def test_cascade_rejects_nan_observation(env):
    policy = CascadePolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    obs = obs.copy()
    obs[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        policy.predict(obs, state=None, episode_start=np.ones(1, dtype=bool))


def test_cascade_tracks_better_than_baselines(env):
    rmse = {
        "cascade": _rmse(env, CascadePolicy.from_env(env)),
        "passive-off": _rmse(env, ConstantCurrentPolicy.from_env(env, 0.0)),
        "passive-on": _rmse(env, ConstantCurrentPolicy.from_env(env, env.unwrapped.current_max)),
        "inverse": _rmse(env, InverseOnlyPolicy.from_env(env)),
    }
    print("RMSE after 0.1 s (N):", {k: round(v, 1) for k, v in rmse.items()})
    for name in ("passive-off", "passive-on", "inverse"):
        assert rmse["cascade"] < rmse[name], rmse


def test_cascade_anti_windup(env):
    policy = CascadePolicy.from_env(env)
    _, _, actions, states = _rollout(env, policy)
    assert np.all(np.isfinite(states))
    assert np.all(np.abs(actions) <= 1.0)
    z3 = np.abs(states[:, 0, 2])
    assert z3.max() < 5000.0, z3.max()


def _vec_rmse(policy_cls, seeds: int = 2, duration: float = 0.5, **env_kwargs) -> tuple[float, object]:
    """RMSE (N) after 0.1 s of ``policy_cls.from_env`` on a vector env (seeds 0 .. seeds-1), and the traces."""
    venv = gym.make_vec(ENV_ID, num_envs=seeds, duration=duration, **env_kwargs)
    ep = run_policy(venv, policy_cls.from_env(venv))
    venv.close()
    m = ep.t >= 0.1
    return float(np.sqrt(np.mean((ep.reference - ep.force)[m] ** 2))), ep


def test_cascade_regression_no_limit_cycle_on_road():
    """Issue 9 item 1: on the Hammerstein plant with a reachable reference and road motion the paper's
    cascade (band of held currents, inverse network, ESO fed the clipped command) limit-cycles between the
    band edges (about 100 N RMSE); with the coil lag modelled the cascade tracks the reference."""
    rmse, ep = _vec_rmse(CascadePolicy, reference="reachable", excitation="road")
    assert rmse < 10.0, rmse
    m = ep.t >= 0.1
    at_edge = np.mean((ep.current[m] <= 1e-9) | (ep.current[m] >= 1.0 - 1e-9))
    assert at_edge < 0.2, at_edge  # not bang-bang between 0 A and I_max


def test_paper_cascade_limit_cycles_on_road():
    """The failure the regression test above guards against, on the paper's structure (kept as a variant)."""
    rmse, _ = _vec_rmse(PaperCascadePolicy, seeds=1, reference="reachable", excitation="road")
    assert rmse > 30.0, rmse


def test_cascade_observer_sees_the_true_disturbance():
    """On the exact plant the ESO is fed the model's realised w (not the command), so its disturbance
    estimate is δ itself, even while the current saturates."""
    env = _env(0.3, reference="sine", disturbance="paper")
    policy = CascadePolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    state, start, gaps, saturated, delta_last = None, True, [], 0, 0.0
    for k in range(env.unwrapped.n_steps):
        action, state = policy.predict(obs, state=state, episode_start=np.array([start]))
        start = False
        if k > 500:  # the observer has converged (ω_o = 1600 rad/s)
            gaps.append(abs(state[0, 2] - delta_last))  # ẑ3 at t_k: δ over the sample before t_k
        obs, _, _, _, info = env.step(action)
        saturated += abs(float(action[0])) >= 1.0
        delta_last = info["delta"]
    env.close()
    assert saturated > 100  # the reference rides the band's edges
    assert max(gaps) < 5.0, max(gaps)  # δ of the paper spans ±500 N


def test_cascade_holds_the_current_across_velocity_reversal():
    """Where the band collapses (|ẋ| → 0) the current is held (hold_force D), not thrown between the edges."""

    def reversal_jumps(**gains) -> float:
        venv = gym.make_vec(ENV_ID, num_envs=1, duration=0.6, plant="rig", reference="reachable", excitation="road")
        ep = run_policy(venv, CascadePolicy.from_env(venv, **gains))
        venv.close()
        jumps = np.abs(np.diff(ep.current[:, 0]))
        slow = np.abs(ep.velocity[1:, 0]) < 0.01
        return float(jumps[slow].sum())  # the current's total variation (A) while |ẋ| < 1 cm/s

    held, free = reversal_jumps(), reversal_jumps(hold_force=1e-6)
    assert held < 5.0, held
    assert free > 2.0 * held, (held, free)  # without the hold the current jumps between the edges


def test_cascade_gains_scale_with_ts_and_current_max():
    e1 = _env(0.1, ts=1e-3, plant_kwargs={"model": "forward-utfsm"}, excitation_kwargs={"v_max": 0.052})
    p1 = CascadePolicy.from_env(e1, forward="forward-utfsm")
    assert p1.law.gains.c == pytest.approx(220.0) and p1.law.gains.m == pytest.approx(300.0)
    assert p1.inner_bandwidth == pytest.approx(120.0)
    e2 = _env(0.1, current_max=2.0)
    assert CascadePolicy.from_env(e2).hold_force == pytest.approx(400.0)
    for e in (e1, e2):
        e.close()


def test_cascade_rejects_the_elman_forward_model(env):
    with pytest.raises(ValueError, match="gated forward model.*PaperCascadePolicy"):
        CascadePolicy.from_env(env, forward="forward-elman")
    with pytest.raises(ValueError, match="inner_bandwidth"):
        CascadePolicy.from_env(env, inner_bandwidth=float("nan"))
    with pytest.raises(ValueError, match="hold_force"):
        CascadePolicy.from_env(env, hold_force=0.0)


def test_paper_cascade_runs(env):
    _, e, actions, states = _rollout(env, PaperCascadePolicy.from_env(env))
    assert np.all(np.isfinite(e)) and np.all(np.isfinite(states))
    assert np.all(np.abs(actions) <= 1.0)


# ---- baselines -----------------------------------------------------------------------------------
def test_constant_current_policy(env):
    obs, _ = env.reset(seed=0)
    i_max = env.unwrapped.current_max
    for current, expected in ((0.0, -1.0), (i_max, 1.0), (0.5 * i_max, 0.0)):
        action, _ = ConstantCurrentPolicy.from_env(env, current).predict(obs)
        np.testing.assert_allclose(action, [expected], atol=1e-6)
    for bad in (-0.1, i_max + 0.1):
        with pytest.raises(ValueError, match="I_max"):
            ConstantCurrentPolicy.from_env(env, bad)


def test_current_pid_policy_clips(env):
    policy = CurrentPidPolicy.from_env(env)
    assert policy.bias == pytest.approx(0.5 * env.unwrapped.current_max)
    _, e, actions, _ = _rollout(env, policy)
    assert np.all(np.isfinite(e))
    assert np.all(np.abs(actions) <= 1.0 + 1e-6)
    with pytest.raises(ValueError, match="positive"):
        CurrentPidPolicy.from_env(env, force_gain=-1.0)


def test_clipped_optimal_policy(env):
    """Dyke et al.'s law: I_max where |F| must grow towards F*, 0 A otherwise."""
    policy = ClippedOptimalPolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    from mr_env.env_config import OBS

    batch = np.repeat(obs[None], 4, axis=0)
    for j, (force, error) in enumerate(((0.1, 0.05), (0.1, -0.05), (-0.1, -0.05), (-0.1, 0.05))):
        batch[j, OBS.FORCE], batch[j, OBS.ERROR] = force, error
    action, _ = policy.predict(batch)
    np.testing.assert_array_equal(action[:, 0], [1.0, -1.0, 1.0, -1.0])
    e = _env(0.1, plant="linear")
    with pytest.raises(ValueError, match="current"):
        ClippedOptimalPolicy.from_env(e)
    e.close()


def test_inverse_only_policy_in_range(env):
    _, e, actions, _ = _rollout(env, InverseOnlyPolicy.from_env(env))
    assert np.all(np.isfinite(e))
    assert np.all(np.abs(actions) <= 1.0 + 1e-6)


# ---- mrdamper evaluate ---------------------------------------------------------------------------
def test_evaluate_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--policies", "--agent", "--plants", "--seeds", "--duration", "--settle", "--out", "--no-plots"):
        assert opt in out


def test_evaluate_tiny_run(tmp_path, capsys):
    argv = ["evaluate", "--plants", "hammerstein", "--references", "sine", "--excitations", "sine-0.131"]
    argv += ["--seeds", "1", "--duration", "0.05", "--settle", "0.01", "--policies", "cascade,passive-off"]
    assert main([*argv, "--out", str(tmp_path), "--quiet"]) == 0
    for name in ("results.md", "results.csv", "results.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert len(list(tmp_path.glob("*.png"))) == 2
    rows = json.loads((tmp_path / "results.json").read_text())["results"]
    assert [r["policy"] for r in rows] == ["cascade", "passive-off"]
    keys = ("return", "max_error", "rmse", "relative_rmse", "saturation", "infeasible", "policy_us")
    for r in rows:
        for key in keys:
            assert key in r and key + "_std" in r
            assert np.isfinite(r[key])
    assert "cascade" in capsys.readouterr().out


def test_evaluate_bad_policy(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--policies", "foo"])
    assert exc.value.code != 0
    err = capsys.readouterr().err
    assert "foo" in err and "cascade" in err


@pytest.mark.parametrize(
    ("spec", "needle"),
    [("x", "NAME=ALGO:PATH"), ("sac=SAC:/nonexistent.zip", "/nonexistent.zip")],
)
def test_evaluate_bad_agent(spec, needle, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--agent", spec, "--out", str(tmp_path), "--quiet"])
    assert exc.value.code not in (0, None)
    assert needle in str(exc.value.code)


def test_policies_importable_from_controllers_without_torch():
    import subprocess
    import sys

    code = (
        "import sys; from controllers import CascadePolicy, PaperCascadePolicy, ClippedOptimalPolicy, "
        "InverseOnlyPolicy, CurrentPidPolicy, ConstantCurrentPolicy; print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_adaptive_cascade_holds_its_error_under_plant_variation():
    """``cascade-adaptive`` estimates the viscous and yield scales online: under a temperature change its error
    stays near its nominal one, where the fixed cascade's grows."""
    import gymnasium as gym

    from controllers.registry import make_policy
    from mr_env.rollout import episode_metrics, run_policy

    def rmse(name: str, variation: str) -> float:
        venv = gym.make_vec(
            "MRDamperForceTracking-v0", num_envs=1, reference="reachable", excitation="road",
            plant_variation=variation, duration=1.0,
        )  # fmt: skip
        return episode_metrics(run_policy(venv, make_policy(name, venv)), 0.1, 1.0)[0]["rmse"]

    fixed, adaptive = rmse("cascade", "temperature"), rmse("cascade-adaptive", "temperature")
    assert adaptive < 0.7 * fixed
    assert adaptive < 1.5 * rmse("cascade-adaptive", "none")


def test_adaptive_cascade_rejects_a_bad_forgetting_factor():
    import gymnasium as gym

    env = gym.make("MRDamperForceTracking-v0", duration=0.01)
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="forgetting"):
            CascadePolicy.from_env(env, adapt=True, forgetting=bad)
