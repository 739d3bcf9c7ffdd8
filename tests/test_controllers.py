"""Controllers: ESO (eqs. 4-7, ERRATA sign), sliding-mode law, tracking differentiator, PID, and the
SB3-style predict protocol — against the linear block directly and in the env loop."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import mr_env  # noqa: F401  (registers the env)
from controllers import (
    PAPER_GAINS,
    EsoSmcPolicy,
    ExtendedStateObserver,
    PidGains,
    PidPolicy,
    SlidingModeGains,
    SlidingModeLaw,
    TrackingDifferentiator,
    pole_placement_gains,
)
from controllers.eso import augmented_model, continuous_error_poles
from mr_env.env_config import OBS
from mr_env.metrics import tracking_metrics
from mr_env.plants.linear_block import LinearBlock, LinearBlockParams
from mr_env.signals.disturbances import paper_disturbance
from mr_env.signals.shapes import Sine

TS = 1e-4
PARAMS = LinearBlockParams()
K = PARAMS.gain


def make_env(reference: str = "sine", **kwargs) -> gym.Env:
    return gym.make("MRDamperForceTracking-v0", plant="linear", reference=reference, disturbance="paper", **kwargs)


def rollout(env: gym.Env, policy, n_steps: int | None = None) -> dict[str, np.ndarray]:
    """Run ``policy`` in ``env``; return observations (t_0..), actions, infos' t/reference/force/delta."""
    obs, info = env.reset(seed=0)
    out: dict[str, list] = {
        "obs": [obs],
        "action": [],
        "t": [info["t"]],
        "reference": [info["reference"]],
        "force": [info["force"]],
        "delta": [],
        "delta_hat": [],
    }
    state = None
    k = 0
    while n_steps is None or k < n_steps:
        action, state = policy.predict(obs, state)
        out["delta_hat"].append(float(state[0, 2]) if isinstance(policy, EsoSmcPolicy) else np.nan)
        obs, _, terminated, truncated, info = env.step(action)
        for key in ("t", "reference", "force", "delta"):
            out[key].append(info[key])
        out["obs"].append(obs)
        out["action"].append(action)
        k += 1
        if terminated or truncated:
            break
    return {key: np.asarray(v) for key, v in out.items()}


def run_eso_on_block(observer: ExtendedStateObserver, u_fn, delta_fn, n_steps: int) -> tuple[np.ndarray, ...]:
    """Drive the linear block directly with u_k, δ_k held over each sample; return t, δ, estimates, truth."""
    block = LinearBlock(TS, PARAMS)
    z = np.zeros((1, 3))
    observer.reset(z, np.array([block.force[0]]))
    hist_hat, hist_true, deltas = [], [], []
    u_prev = 0.0
    for k in range(n_steps):
        if k:
            observer.update(z, block.force, np.array([u_prev]))
        hist_hat.append(z[0].copy())
        hist_true.append(block.z[0].copy())
        u_prev, d = u_fn(k * TS), delta_fn(k * TS)
        deltas.append(d)
        block.step(u_prev, d)
    return np.arange(n_steps) * TS, np.asarray(deltas), np.asarray(hist_hat), np.asarray(hist_true)


# ---------------------------------------------------------------------------------------------- ESO
@pytest.mark.parametrize("omega_o", [2000.0, 20000.0])
def test_bandwidth_eso_places_all_poles_at_exp_minus_omega_ts(omega_o: float) -> None:
    eso = ExtendedStateObserver.bandwidth(PARAMS, TS, omega_o)
    target = np.exp(-omega_o * TS)
    # A triple eigenvalue is only computable to ~eps**(1/3); the characteristic polynomial is exact.
    np.testing.assert_allclose(eso.poles, target, atol=1e-4)
    np.testing.assert_allclose(np.poly(eso.error_matrix), np.poly([target] * 3), atol=1e-10)
    assert np.all(np.abs(eso.poles) < 1)


def test_paper_gains_are_pole_mapped_from_the_continuous_observer() -> None:
    s = continuous_error_poles(PARAMS, PAPER_GAINS)
    np.testing.assert_allclose(
        np.sort_complex(s), [-625.5138 - 1318.0392j, -625.5138 + 1318.0392j, -0.272399], rtol=1e-6
    )
    eso = ExtendedStateObserver.paper(PARAMS, TS)
    np.testing.assert_allclose(np.sort_complex(eso.continuous_poles), np.sort_complex(s), rtol=1e-6, atol=1e-6)


def test_unstable_gains_raise_naming_the_eigenvalues() -> None:
    printed_v = tuple(-g for g in PAPER_GAINS)  # the paper's v taken literally (ERRATA: unstable)
    with pytest.raises(ValueError, match=r"unstable observer.*939\.9"):
        ExtendedStateObserver.from_continuous_gains(PARAMS, TS, printed_v)
    with pytest.raises(ValueError, match=r"unstable observer.*unit circle"):
        ExtendedStateObserver(PARAMS, TS, gain=(0.0, 0.0, 0.0))  # δ integrator uncorrected: pole at 1
    with pytest.raises(ValueError, match="inside the unit circle"):
        ExtendedStateObserver.from_poles(PARAMS, TS, [0.5, 0.5, 1.2])
    with pytest.raises(ValueError, match="omega_o"):
        ExtendedStateObserver.bandwidth(PARAMS, TS, -1.0)
    with pytest.raises(ValueError, match="3 finite"):
        ExtendedStateObserver(PARAMS, TS, gain=(1.0, np.nan, 0.0))


def test_augmented_model_is_eq4() -> None:
    A, B, C = augmented_model(PARAMS)
    np.testing.assert_array_equal(A, [[0, 1, 0], [-PARAMS.a0, -PARAMS.a1, 1], [0, 0, 0]])
    np.testing.assert_array_equal(B.ravel(), [0, 1, 0])
    np.testing.assert_array_equal(C.ravel(), [K, 0, 0])


def test_eso_estimates_states_and_a_constant_disturbance() -> None:
    eso = ExtendedStateObserver.bandwidth(PARAMS, TS, 5000.0)
    t, delta, hat, true = run_eso_on_block(eso, lambda t: 800.0 * np.sin(2 * np.pi * 5 * t), lambda t: 50.0, 500)
    late = t >= 0.02
    np.testing.assert_allclose(hat[late, 2], 50.0, rtol=1e-8)
    np.testing.assert_allclose(hat[late, :2], true[late], rtol=1e-8, atol=1e-12)


def test_bandwidth_eso_tracks_the_papers_disturbance_and_printed_gains_do_not() -> None:
    d = paper_disturbance()
    u = Sine(amplitude=2500.0, frequency=8.0)
    n = 6000  # 0.6 s: covers the extremes of δ'
    t, delta, hat, _ = run_eso_on_block(
        ExtendedStateObserver.bandwidth(PARAMS, TS, 20000.0), lambda t: u(t)[0], lambda t: d(t)[0], n
    )
    late = t >= 0.01
    # Lag ~ 3 |δ'| / ω_o = 0.15 N for |δ'| = 1000 N/s, plus the hold of δ over a sample: ~0.2 N of 79.6 N.
    assert np.max(np.abs(hat[late, 2] - delta[late])) < 0.3
    _, delta, hat_p, _ = run_eso_on_block(
        ExtendedStateObserver.paper(PARAMS, TS), lambda t: u(t)[0], lambda t: d(t)[0], n
    )
    # ERRATA: the printed gains' -0.27 rad/s pole leaves δ essentially unestimated (ẑ3 ~ 2 % of δ).
    assert np.max(np.abs(hat_p[late, 2])) < 0.05 * np.max(np.abs(delta))


# ---------------------------------------------------------------------------------------- SMC law
@pytest.mark.parametrize("switching", ["sign", "sat"])
def test_sliding_mode_law_gives_the_reaching_law_with_exact_estimates(switching: str) -> None:
    gains = SlidingModeGains(c=3000.0, eps=1e4, m=2000.0, switching=switching, phi=50.0)
    law = SlidingModeLaw(PARAMS, gains)
    rng = np.random.default_rng(1)
    z1, z2, delta = rng.normal(0, 1e-3, 5), rng.normal(0, 0.1, 5), rng.normal(0, 50, 5)
    ref, ref_rate, ref_acc = rng.normal(0, 1e3, 5), rng.normal(0, 1e5, 5), rng.normal(0, 1e7, 5)
    force = K * z1
    u = law(force, ref - force, z2, delta, ref_rate, ref_acc)
    f_acc = K * (-PARAMS.a0 * z1 - PARAMS.a1 * z2 + u + delta)  # F'' of eq. (3)
    e, e_rate = ref - force, ref_rate - K * z2
    s = gains.c * e + e_rate
    sw = np.sign(s) if switching == "sign" else np.clip(s / gains.phi, -1, 1)
    # s' = c e' + F*'' - F'' = -eps sw(s) - m s
    np.testing.assert_allclose(gains.c * e_rate + ref_acc - f_acc, -gains.eps * sw - gains.m * s, rtol=1e-6, atol=1e-3)


def test_sliding_mode_gains_validate() -> None:
    with pytest.raises(ValueError, match="c must be"):
        SlidingModeGains(c=-1.0, eps=0.0, m=1.0)
    with pytest.raises(ValueError, match="eps"):
        SlidingModeGains(c=1.0, eps=np.nan, m=1.0)
    with pytest.raises(ValueError, match="switching"):
        SlidingModeGains(c=1.0, eps=0.0, m=1.0, switching="tanh")


# ------------------------------------------------------------------------------------ differentiator
def test_td_estimates_the_derivatives_of_a_sine() -> None:
    sig = Sine(amplitude=2500.0, frequency=8.0)
    t = np.arange(3000) * TS
    y, dy, ddy = sig.evaluate(t)
    td = TrackingDifferentiator(5000.0, TS, order=4)
    x = np.zeros((1, 4))
    td.reset(x, y[:1])
    d1, d2 = np.empty_like(t), np.empty_like(t)
    for k in range(t.size):
        a, b = td.update(x, y[k : k + 1])
        d1[k], d2[k] = a[0], b[0]
    late = t >= 0.02
    assert np.max(np.abs(d1 - dy)[late]) < 1e-4 * np.max(np.abs(dy))
    assert np.max(np.abs(d2 - ddy)[late]) < 2e-3 * np.max(np.abs(ddy))
    np.testing.assert_allclose(np.poly(td.poles), np.poly([np.exp(-5000.0 * TS)] * 4), atol=1e-10)


def test_td_is_exact_on_a_parabola() -> None:
    td = TrackingDifferentiator(3000.0, TS, order=3)
    x = np.zeros((2, 3))
    t = np.arange(400) * TS
    y = np.stack([3.0 + 2e4 * t + 5e6 * t**2, -1.0 - 1e3 * t])
    td.reset(x, y[:, 0])
    for k in range(t.size):
        d1, d2 = td.update(x, y[:, k])
    np.testing.assert_allclose(d1, [2e4 + 1e7 * t[-1], -1e3], rtol=1e-7)
    np.testing.assert_allclose(d2, [1e7, 0.0], atol=1e-2)


def test_td_validates() -> None:
    with pytest.raises(ValueError, match="omega"):
        TrackingDifferentiator(0.0, TS)
    with pytest.raises(ValueError, match="order"):
        TrackingDifferentiator(1000.0, TS, order=2)


# ---------------------------------------------------------------------------- predict protocol
POLICIES = {
    "eso-smc": lambda env: EsoSmcPolicy.from_env(env),
    "eso-smc-td": lambda env: EsoSmcPolicy.from_env(env, derivatives="td"),
    "eso-smc-sign-paper": lambda env: EsoSmcPolicy.from_env(env, gains="paper", switching="sign"),
    "pid": lambda env: PidPolicy.from_env(env),
}


@pytest.mark.parametrize("name", list(POLICIES))
def test_predict_single_and_batched_agree(name: str) -> None:
    refs = ["sine", "composite", "step"]
    envs = [make_env(r) for r in refs]
    policy = POLICIES[name](envs[0])
    # Observation streams from single-observation rollouts, replayed as one batch.
    runs = [rollout(env, policy, 300) for env in envs]
    obs = np.stack([r["obs"][:-1] for r in runs], axis=1)  # (T, n, 8)
    state = None
    for k in range(obs.shape[0]):
        action, state = policy.predict(obs[k], state, episode_start=np.full(3, k == 0))
        assert action.shape == (3, 1) and action.dtype == np.float32
        assert state.shape == (3, policy.state_dim)
        np.testing.assert_array_equal(action[:, 0], [r["action"][k][0] for r in runs])


@pytest.mark.parametrize("name", list(POLICIES))
def test_episode_start_resets_rows(name: str) -> None:
    env = make_env("composite")
    policy = POLICIES[name](env)
    run = rollout(env, policy, 200)
    state = None
    for o in run["obs"][:150]:
        _, state = policy.predict(o, state)
    reset_obs = run["obs"][0]
    fresh_action, fresh_state = policy.predict(reset_obs, None)
    a, s = policy.predict(reset_obs, state.copy(), episode_start=True)
    np.testing.assert_array_equal(a, fresh_action)
    np.testing.assert_array_equal(s, fresh_state)
    # Mixed batch: row 0 restarts, row 1 carries on from the same old state.
    batch_obs = np.stack([reset_obs, run["obs"][150]])
    cont_action, _ = policy.predict(run["obs"][150], state.copy())
    a2, _ = policy.predict(batch_obs, np.vstack([state, state]), episode_start=np.array([True, False]))
    np.testing.assert_array_equal(a2[:, 0], [fresh_action[0], cont_action[0]])


def test_returned_state_is_updated_in_place_and_single_obs_shapes() -> None:
    env = make_env()
    policy = EsoSmcPolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    action, state = policy.predict(obs)
    assert action.shape == (1,) and action.dtype == np.float32 and state.shape == (1, 3)
    _, state2 = policy.predict(obs, state)
    assert state2 is state
    _, state3 = policy.predict(obs, state[0].tolist())  # a list: copied, not aliased
    assert state3 is not state and state3.shape == (1, 3)


def test_predict_rejects_bad_inputs() -> None:
    env = make_env()
    policy = EsoSmcPolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    for bad in (obs[:7], np.zeros((2, 7)), np.zeros((2, 8, 1)), np.zeros((0, 8))):
        with pytest.raises(ValueError, match=r"shape \(8,\) or \(n, 8\)"):
            policy.predict(bad)
    nan_obs = np.stack([obs, obs])
    nan_obs[1, OBS.FORCE] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf \(rows \[1\]\)"):
        policy.predict(nan_obs)
    with pytest.raises(ValueError, match="numeric"):
        policy.predict(["a"] * 8)
    with pytest.raises(ValueError, match=r"state must have shape \(1, 3\)"):
        policy.predict(obs, np.zeros((1, 4)))
    with pytest.raises(ValueError, match="episode_start must have shape"):
        policy.predict(np.stack([obs, obs]), np.zeros((2, 3)), episode_start=[True, False, True])
    with pytest.raises(ValueError, match="NaN or inf in rows"):
        policy.predict(obs, np.full((1, 3), np.nan))
    policy.predict(obs, np.full((1, 3), np.nan), episode_start=True)  # a restarting row may hold anything


def test_from_env_validates() -> None:
    env = make_env()
    with pytest.raises(ValueError, match="gains must be one of"):
        EsoSmcPolicy.from_env(env, gains="fast")
    with pytest.raises(ValueError, match="derivatives must be one of"):
        EsoSmcPolicy.from_env(env, derivatives="numeric")
    u = env.unwrapped
    current_env = SimpleNamespace(
        ts=u.ts,
        obs_scales=u.obs_scales,
        action_low=0.0,
        action_high=2.0,
        action_unit="A",
        linear_params=None,
        physical_to_action=lambda p: p - 1.0,
    )
    with pytest.raises(ValueError, match="plant='linear'"):
        EsoSmcPolicy.from_env(current_env)
    with pytest.raises(ValueError, match="give kp, ki, kd"):
        PidPolicy.from_env(current_env)
    assert PidPolicy.from_env(current_env, kp=1.0, ki=1.0, kd=0.0, tf=1e-3, tt=1e-2).interface.action_unit == "A"
    with pytest.raises(TypeError, match="controller interface"):
        EsoSmcPolicy.from_env(object())


# --------------------------------------------------------------------------------- closed loop
def window_metrics(run: dict[str, np.ndarray], window=(0.5, 1.5)) -> dict[str, float]:
    return tracking_metrics(run["t"], run["reference"], run["force"], window)


def test_bandwidth_eso_smc_reaches_sub_newton_on_the_sine() -> None:
    run = rollout(make_env("sine"), EsoSmcPolicy.from_env(make_env("sine")))
    m = window_metrics(run)
    # Table I: 16.2116 / 11.3907 N. ERRATA: sub-newton is reachable.
    assert m["max_error"] < 0.5 and m["rmse"] < 0.2
    actions = run["action"]
    assert actions.dtype == np.float32 and np.all(np.abs(actions) <= 1)


def test_papers_printed_gains_leave_newtons_of_error() -> None:
    env = make_env("sine", duration=0.8)
    m = window_metrics(rollout(env, EsoSmcPolicy.from_env(env, gains="paper")), (0.5, 0.8))
    assert m["rmse"] > 1.0


def test_observer_sees_the_applied_action_under_saturation() -> None:
    # A 1 kN step with the command bounded to ±1.2 kN: saturated for the first samples. Fed the applied
    # (clipped) action, the ESO's δ estimate stays right and the loop settles without windup.
    env = make_env("step", duration=0.3, plant_kwargs={"action_range": (-1200.0, 1200.0)})
    run = rollout(env, EsoSmcPolicy.from_env(env))
    assert np.mean(np.abs(run["action"]) >= 1.0) > 0.001  # it did saturate
    late = run["t"][1:] >= 0.02
    assert np.max(np.abs(run["delta_hat"] - run["delta"])[late]) < 0.5
    assert window_metrics(run, (0.05, 0.3))["max_error"] < 0.05


def test_asymmetric_action_range_round_trips() -> None:
    env = make_env("composite", duration=0.7, plant_kwargs={"action_range": (-1000.0, 4000.0)})
    m = window_metrics(rollout(env, EsoSmcPolicy.from_env(env)), (0.5, 0.7))
    assert m["rmse"] < 0.2


def test_pid_tracks_the_sine() -> None:
    env = make_env("sine", duration=0.8)
    m = window_metrics(rollout(env, PidPolicy.from_env(env)), (0.5, 0.8))
    assert m["rmse"] < 5.0 and m["max_error"] < 8.0


def test_pid_anti_windup_limits_overshoot() -> None:
    kwargs = dict(duration=0.1, plant_kwargs={"action_range": (-1100.0, 1100.0)})
    env = make_env("step", **kwargs)
    gains = pole_placement_gains(PARAMS, 3000.0)
    with_aw = rollout(env, PidPolicy.from_env(env))
    no_aw = rollout(env, PidPolicy.from_env(env, tt=1e9, kp=gains.kp, ki=gains.ki, kd=gains.kd, tf=gains.tf))
    overshoot = {k: np.max(r["force"]) - 1000.0 for k, r in (("aw", with_aw), ("none", no_aw))}
    assert overshoot["aw"] < 0.5 * overshoot["none"]


def test_pid_gains_validate() -> None:
    with pytest.raises(ValueError, match="kp"):
        PidGains(kp=-1.0, ki=0.0, kd=0.0, tf=1e-3, tt=1e-3)
    with pytest.raises(ValueError, match="tf"):
        PidGains(kp=1.0, ki=0.0, kd=0.0, tf=0.0, tt=1e-3)
    with pytest.raises(ValueError, match="too slow"):
        pole_placement_gains(PARAMS, 100.0)


def test_sb3_evaluate_policy_runs_the_controller() -> None:
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(lambda: make_env("sine", duration=0.05), n_envs=2)
    policy = EsoSmcPolicy.from_env(venv.envs[0])
    mean_reward, _ = evaluation.evaluate_policy(policy, venv, n_eval_episodes=2, warn=False)
    assert -1e-3 < mean_reward <= 0.0


def test_scalar_observer_and_law_match_the_batched_ones():
    """The single-observation fast path of the cascade: ESO update and sliding-mode law in floats."""
    from controllers import ExtendedStateObserver, SlidingModeGains, SlidingModeLaw
    from mr_env.plants.linear_block import LinearBlockParams

    params = LinearBlockParams()
    eso = ExtendedStateObserver.bandwidth(params, 1e-4, 1500.0)
    rng = np.random.default_rng(0)
    z = rng.normal(size=(1, 3)) * [1e-3, 1e-2, 100.0]
    for _ in range(50):
        force, u_prev = rng.normal(scale=1000.0), rng.normal(scale=1000.0)
        one = eso.update_one(z[0].tolist(), force, u_prev)
        eso.update(z, np.array([force]), np.array([u_prev]))
        np.testing.assert_allclose(one, z[0], rtol=1e-12, atol=1e-12)
    for switching in ("sat", "sign"):
        law = SlidingModeLaw(params, SlidingModeGains(c=2000.0, eps=1e4, m=3000.0, switching=switching, phi=50.0))
        args = rng.normal(size=(200, 6)) * [1000.0, 10.0, 1e-2, 100.0, 1e4, 1e6]
        batched = law(*args.T)
        ones = [law.command_one(*row) for row in args.tolist()]
        np.testing.assert_allclose(ones, batched, rtol=1e-12, atol=1e-9)
