"""MRDamperForceTracking-v1 (and -v0): API conformance, determinism, physics of the linear plant, bad input."""

import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import mr_env
from mr_env.env import MRDamperForceTrackingEnv
from mr_env.env_config import OBS, ObservationScales
from mr_env.plants import LinearBlock
from mr_env.signals.shapes import Sine


def make(**kw):
    return gym.make(mr_env.ENV_ID, plant="linear", **kw)


def rollout(env, actions, seed=0):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    infos = []
    for a in actions:
        obs, r, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        out.append(obs)
        infos.append(info)
    return np.array(out), infos


def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(make(reference="random_multisine", disturbance="random_steps").unwrapped)


def test_sb3_env_checker():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(make().unwrapped, warn=True)


def test_spaces_are_float32_and_documented_shape():
    env = make()
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (1,)
    assert env.observation_space.dtype == np.float32 and env.observation_space.shape == (len(OBS),)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert set(info) >= {"t", "reference", "reference_rate", "reference_acc", "force", "error", "delta"}


def test_same_seed_same_trajectory_and_different_seed_differs():
    kw = dict(reference="random_multisine", disturbance="random_multisine", duration=0.05, force_noise_std=2.0)
    acts = np.random.default_rng(0).uniform(-1, 1, 200)
    a, _ = rollout(make(**kw), acts, seed=5)
    b, _ = rollout(make(**kw), acts, seed=5)
    c, _ = rollout(make(**kw), acts, seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("version", [0, 1])
def test_linear_plant_matches_linear_block_and_observation_scales(version):
    env = gym.make(mr_env.env_id(version), plant="linear", reference="sine", disturbance="paper", duration=0.02)
    u_env = env.unwrapped
    acts = np.random.default_rng(1).uniform(-0.3, 0.3, 200).astype(np.float32)
    obs, infos = rollout(env, acts)
    block = LinearBlock(u_env.ts)
    delta = -1000 / (4 * np.pi) * np.cos(4 * np.pi * u_env.t_grid)
    f = [block.step_scalar(float(u_env.action_to_physical(float(a))), delta[k]) for k, a in enumerate(acts)]
    np.testing.assert_allclose([i["force"] for i in infos], f, rtol=1e-12, atol=1e-9)
    s = u_env.obs_scales
    last = infos[-1]
    np.testing.assert_allclose(obs[-1][OBS.FORCE], last["force"] / s.force, rtol=1e-6)
    np.testing.assert_allclose(obs[-1][OBS.ERROR], last["error"] / s.force, rtol=1e-5, atol=1e-7)
    if version == 0:  # the reference component's rate at t_k
        rate = last["reference_rate"]
    else:  # the backward difference of the samples given (the reference as given: raw)
        rate = (last["reference_raw"] - infos[-2]["reference_raw"]) / u_env.ts
        assert rate != pytest.approx(last["reference_rate"], rel=1e-4)  # not the central one
    np.testing.assert_allclose(obs[-1][OBS.REF_RATE], rate / s.force_rate, rtol=1e-6)
    np.testing.assert_allclose(obs[-1][OBS.PREV_ACTION], acts[-1], rtol=1e-6)
    assert last["t"] == pytest.approx(200 * u_env.ts)


def test_reward_is_normalised_squared_error():
    env = make(reference="constant", reference_kwargs={"offset": 600.0}, disturbance="none", duration=0.01)
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(1, np.float32))
    assert r == pytest.approx(-(((info["reference"] - info["force"]) / 3000.0) ** 2))
    assert r == pytest.approx(-0.04)


def test_truncation_after_duration_and_step_after_end():
    env = make(duration=0.001, ts=1e-4)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, np.float32))[3] for _ in range(10)]
    assert flags == [False] * 9 + [True]
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(1, np.float32))


def test_actions_are_clipped_and_physical_map():
    env = make(disturbance="none", duration=0.01)
    u = env.unwrapped
    assert u.action_to_physical(1.0) == 5000.0 and u.action_to_physical(-1.0) == -5000.0
    assert u.physical_to_action(2500.0) == pytest.approx(0.5)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([7.0], np.float32))
    assert info["action_physical"] == 5000.0
    obs, *_ = env.step(np.array([-3.0], np.float32))
    assert obs[OBS.PREV_ACTION] == -1.0


@pytest.mark.parametrize("bad", [np.array([np.nan]), np.array([np.inf]), np.zeros(2), np.zeros((1, 1, 2)), "a"])
def test_bad_actions_raise(bad):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(bad)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(plant="nope"), "unknown plant 'nope'; accepted names: .*linear"),
        (dict(reference="nope"), "unknown reference 'nope'; accepted names"),
        (dict(disturbance="nope"), "unknown disturbance 'nope'; accepted names"),
        (dict(ts=0.0), "ts"),
        (dict(ts=-1e-4), "ts"),
        (dict(duration=0.0), "duration"),
        (dict(duration=float("nan")), "duration"),
        (dict(duration=1e-6), "at least one sample"),
        (dict(force_noise_std=-1.0), "force_noise_std"),
        (dict(obs_scales={"force": 0.0}), "ObservationScales.force"),
        (dict(render_mode="human"), "render_mode"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs, match):
    kwargs.setdefault("plant", "linear")
    with pytest.raises(ValueError, match=match):
        MRDamperForceTrackingEnv(**kwargs)


def test_user_components_and_pickling():
    env = MRDamperForceTrackingEnv(
        plant="linear", reference=Sine(amplitude=100.0, frequency=2.0), obs_scales=ObservationScales(force=500.0)
    )
    env.reset(seed=1)
    env.step(np.zeros(1, np.float32))
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(np.full(1, 0.1, np.float32))
    b = clone.step(np.full(1, 0.1, np.float32))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[4] == b[4]


def test_async_vector_env_runs_in_subprocesses():
    envs = gym.vector.AsyncVectorEnv([lambda: make(duration=0.01) for _ in range(2)])
    try:
        obs, _ = envs.reset(seed=0)
        assert obs.shape == (2, len(OBS))
        obs, r, *_ = envs.step(np.zeros((2, 1), np.float32))
        assert r.shape == (2,)
    finally:
        envs.close()


def test_importing_mr_env_does_not_import_torch():
    code = (
        "import sys, mr_env, mr_env.env, gymnasium as g; g.make('MRDamperForceTracking-v0'); "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_time_aware_observation_reads_the_episode_length_from_the_spec():
    """The spec carries max_episode_steps = duration / ts, so TimeAwareObservation accepts the env."""
    from gymnasium.wrappers import TimeAwareObservation

    env = TimeAwareObservation(make(duration=0.002, ts=1e-4), normalize_time=True)
    assert env.spec.max_episode_steps == 20 and env.unwrapped.n_steps == 20
    obs, _ = env.reset(seed=0)
    assert obs.shape == (9,) and obs[-1] == 0.0
    steps, truncated = 0, False
    while not truncated:
        obs, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        steps += 1
        assert not terminated
    assert steps == 20 and obs[-1] == pytest.approx(1.0)
    again = gym.make(env.spec.id, **env.spec.kwargs)  # a spec-made env truncates at the same step
    assert again.spec.max_episode_steps == 20
    limited = gym.make(mr_env.ENV_ID, plant="linear", duration=0.002, max_episode_steps=5)
    assert limited.spec.max_episode_steps == 5  # an explicit TimeLimit still wins
