"""mr_env.sb3: SB3's VecEnv API (same-step autoreset, Monitor-style episode infos) over the native vector env."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402

from mr_env import ENV_ID  # noqa: E402
from mr_env.env_config import OBS  # noqa: E402
from mr_env.sb3 import Sb3VecEnv, make_sb3_vec_env  # noqa: E402

DURATION = 0.005  # 50 steps at ts = 1e-4
N_STEPS = 50
KW = dict(duration=DURATION, reference="random_steps", disturbance="random_multisine", force_noise_std=5.0)


class ConstantPolicy:
    """The ``predict`` interface ``evaluate_policy`` needs: the same normalised action for every row."""

    def __init__(self, value: float) -> None:
        self.value = value

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return np.full((len(obs), 1), self.value, dtype=np.float32), state


def actions(rng, n):
    return rng.uniform(-1, 1, (n, 1)).astype(np.float32)


def test_spaces_dtypes_and_shapes():
    env = Sb3VecEnv(num_envs=3, duration=DURATION)
    assert env.num_envs == 3
    assert env.observation_space == gym.spaces.Box(-10, 10, (len(OBS),), np.float32)
    assert env.action_space == gym.spaces.Box(-1, 1, (1,), np.float32)
    obs = env.reset()
    assert obs.shape == (3, len(OBS)) and obs.dtype == np.float32
    assert all(env.observation_space.contains(o) for o in obs)
    assert len(env.reset_infos) == 3 and {"reference", "force", "error"} <= set(env.reset_infos[0])
    obs, reward, dones, infos = env.step(np.zeros((3, 1), np.float32))
    assert obs.shape == (3, len(OBS)) and obs.dtype == np.float32
    assert reward.shape == (3,) and reward.dtype == np.float32
    assert dones.shape == (3,) and dones.dtype == np.bool_ and not dones.any()
    assert infos == [{}, {}, {}]
    env.close()


def test_same_step_autoreset_matches_the_native_env():
    """Row by row: the terminal observation is the native env's last one, the returned obs its reset obs."""
    env = make_sb3_vec_env(num_envs=3, seed=7, **KW)
    native = gym.make_vec(ENV_ID, num_envs=3, **KW)
    rng = np.random.default_rng(0)
    assert np.array_equal(env.reset(), native.reset(seed=7)[0])
    returns = np.zeros(3)
    returned = np.zeros(3)
    for k in range(2 * N_STEPS):
        a = actions(rng, 3)
        obs, reward, dones, infos = env.step(a)
        exp_obs, exp_reward, _, truncated, _ = native.step(a)
        returns += exp_reward
        returned += reward
        np.testing.assert_array_equal(reward, exp_reward.astype(np.float32))
        assert np.array_equal(dones, truncated)
        if (k + 1) % N_STEPS:
            assert np.array_equal(obs, exp_obs) and infos == [{}, {}, {}]
            continue
        assert dones.all()
        reset_obs = native.step(a)[0]  # NEXT_STEP: the native env resets the rows one step later
        assert np.array_equal(obs, reset_obs)
        for i, info in enumerate(infos):
            assert np.array_equal(info["terminal_observation"], exp_obs[i])
            assert info["TimeLimit.truncated"] is True
            assert info["episode"]["l"] == N_STEPS and info["episode"]["t"] >= 0
            assert info["episode"]["r"] == pytest.approx(returns[i], rel=1e-12)
            assert info["episode"]["r"] == pytest.approx(returned[i], rel=1e-5)
        returns[:] = returned[:] = 0.0


def test_seed_is_used_once_like_dummy_vec_env():
    env = Sb3VecEnv(num_envs=2, **KW)
    assert env.seed(5) == [5, 6]
    first = env.reset()
    singles = [gym.make(ENV_ID, **KW) for _ in range(2)]
    assert np.array_equal(first, np.array([s.reset(seed=5 + i)[0] for i, s in enumerate(singles)]))
    # the next reset has no seed: each row's generator continues, as a single env's np_random does
    assert np.array_equal(env.reset(), np.array([s.reset()[0] for s in singles]))


def test_evaluate_policy_mean_reward():
    value, n_envs, n_episodes = 0.3, 2, 4
    env = make_sb3_vec_env(num_envs=n_envs, seed=11, **KW)
    rewards, lengths = evaluate_policy(
        ConstantPolicy(value), env, n_eval_episodes=n_episodes, return_episode_rewards=True, warn=False
    )
    # independently: row i runs episodes of a single env seeded 11 + i, the later ones reset without a seed
    expected = []
    for i in range(n_envs):
        single = gym.make(ENV_ID, **KW)
        single.reset(seed=11 + i)
        for _ in range(n_episodes // n_envs):
            total, truncated = 0.0, False
            while not truncated:
                _, r, _, truncated, _ = single.step(np.array([value], np.float32))
                total += r
            expected.append(total)
            single.reset()
    assert lengths == [N_STEPS] * n_episodes
    np.testing.assert_allclose(sorted(rewards), sorted(expected), rtol=1e-5)
    env.seed(11)
    mean, _ = evaluate_policy(ConstantPolicy(value), env, n_eval_episodes=n_episodes, warn=False)
    assert mean == pytest.approx(np.mean(expected), rel=1e-5)


def test_attribute_methods_act_on_the_batched_env():
    env = Sb3VecEnv(num_envs=3, duration=DURATION)
    assert env.get_attr("n_steps") == [N_STEPS] * 3 and env.get_attr("ts", indices=[1]) == [1e-4]
    assert env.env_method("action_to_physical", 0.0) == [0.5] * 3  # 0 ... 1 A
    assert env.env_is_wrapped(Monitor) == [False] * 3
    assert env.has_attr("plant") and not env.has_attr("no_such_attribute")
    env.set_attr("custom", 42)
    assert env.get_attr("custom", indices=[0, 2]) == [42, 42] and env.venv.custom == 42
    with pytest.raises(ValueError, match="all 3 rows"):
        env.set_attr("custom", 1, indices=[0])
    with pytest.warns(UserWarning, match="does not render"):
        assert env.render() is None
    with pytest.warns(UserWarning, match="does not render"):
        assert env.get_images() == [None] * 3


def test_bad_construction_and_step_order_raise():
    venv = gym.make_vec(ENV_ID, num_envs=2, duration=DURATION)
    with pytest.raises(ValueError, match="got both"):
        Sb3VecEnv(venv, duration=0.01)
    env = Sb3VecEnv(venv)
    with pytest.raises(RuntimeError, match="step_async"):
        env.step_wait()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 1), np.float32))


def test_sac_learns_a_few_steps():
    from stable_baselines3 import SAC

    env = Sb3VecEnv(num_envs=2, duration=0.01)
    model = SAC(
        "MlpPolicy",
        env,
        learning_starts=50,
        batch_size=32,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs=dict(net_arch=[16, 16]),
        seed=0,
        device="cpu",
    )
    model.learn(300)
    assert model.num_timesteps == 300
    assert [ep["l"] for ep in model.ep_info_buffer] == [100, 100]  # 150 steps per row, 100-step episodes


def test_importing_mr_env_and_making_the_vector_env_imports_neither_sb3_nor_torch():
    heavy = "{'torch', 'stable_baselines3', 'mr_env.sb3'}"
    code = (
        f"import sys, gymnasium as g, mr_env; g.make_vec(mr_env.ENV_ID, 2); print(sorted({heavy} & set(sys.modules)))"
    )
    assert subprocess.check_output([sys.executable, "-c", code], text=True).strip() == "[]"
