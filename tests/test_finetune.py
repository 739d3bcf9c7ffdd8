"""RL fine-tuning that starts at the clone: whole transitions from the demonstrations, a replay buffer they seed,
LayerNorm critics, a critic pretrained with the actor frozen, exploration correlated at the coil's time scale."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from agents.envs import make_training_env
from agents.finetune import (
    correlated_noise_class,
    demo_replay_buffer_class,
    layer_norm_critic_policy_class,
    td3_bc_class,
)
from agents.pretrain import Demonstrations, Normalizer, PretrainSettings, collect
from agents.reward import RewardTransform
from mrdamper.cli import main

KW = {"duration": 0.005, "reference": "reachable", "excitation": "road"}  # 50 steps an episode
TINY = ["--n-envs", "2", "--env-kwargs", '{"duration": 0.01}', "--eval-freq", "256", "--eval-seeds", "1"]


def _demos(n_envs: int = 2, samples: int = 240, gamma: float | None = 0.9) -> tuple[object, Demonstrations]:
    env = make_training_env(n_envs, 3, history=2, expert="cascade", reward=RewardTransform("log", 10.0), **KW)
    return env, collect(env, None, samples, 1.0, PretrainSettings(noise_std=0.3), np.random.default_rng(0), gamma)


def test_demonstrations_are_whole_transitions_of_the_env():
    env, d = _demos()
    n = env.num_envs
    steps = len(d) // n
    obs, nxt = d.obs.reshape(steps, n, -1), d.next_obs.reshape(steps, n, -1)
    # within an episode the next observation is the next row's observation; an episode lasts 50 decisions
    for k in range(steps - 1):
        if (k + 1) % 50:
            np.testing.assert_array_equal(nxt[k], obs[k + 1])
        else:  # the row was reset: the next observation is the terminal one, not the new episode's first
            assert not np.allclose(nxt[k], obs[k + 1])
    assert np.all(d.dones == 0)  # the time limit ends every episode: bootstrap there
    assert np.all(np.abs(d.actions) <= 1) and not np.allclose(d.actions, d.labels)  # the noisy executed action
    assert np.all(d.rewards <= 0) and np.all(np.isfinite(d.rewards))
    # Monte Carlo returns: G_k = r_k + γ G_{k+1} within an episode, r_k at its last step and at the collection's
    g, r = d.returns.reshape(steps, n), d.rewards.reshape(steps, n)
    for k in range(steps):
        last = (k + 1) % 50 == 0 or k == steps - 1
        np.testing.assert_allclose(g[k], r[k] + (0.0 if last else 0.9 * g[k + 1]), rtol=1e-5, atol=1e-7)
    assert np.all(_demos(gamma=None)[1].returns == 0)
    # the rewards are the training transform's of the env's reward on the executed actions: replay them
    replay = make_training_env(n, 3, history=2, expert="cascade", reward=RewardTransform("log", 10.0), **KW)
    replay.reset()
    for k in range(5):
        _, r, _, _ = replay.step(d.actions.reshape(steps, n, 1)[k])
        np.testing.assert_allclose(r, d.rewards.reshape(steps, n)[k], rtol=1e-6)


def test_demonstrations_check_their_fields_and_aggregate():
    _, d = _demos()
    both = Demonstrations.concatenate([d, d.take(np.arange(10))])
    assert len(both) == len(d) + 10 and both.next_obs.shape == (len(d) + 10, d.obs.shape[1])
    with pytest.raises(ValueError, match="rewards/dones"):
        Demonstrations(d.obs, d.labels, d.actions, d.rewards[:-1], d.next_obs, d.dones, d.returns)


def test_correlated_noise_has_its_std_and_time_constant():
    noise_cls = correlated_noise_class()
    np.random.seed(0)  # noqa: NPY002 (the noise draws from the global generator, as SB3 seeds it)
    noise = noise_cls(sigma=0.2, tau=0.005, dt=1e-4)
    x = np.array([noise()[0] for _ in range(200_000)])
    assert x.std() == pytest.approx(0.2, rel=0.1)
    lag = 50  # τ/dt: the autocorrelation there is e^-1
    r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert r == pytest.approx(np.exp(-1), abs=0.08)
    white = np.corrcoef(x[:-1], x[1:])[0, 1]
    assert white > 0.95  # not white: consecutive samples move together
    for bad in ({"sigma": 0.0}, {"tau": -1.0}, {"dt": float("nan")}):
        with pytest.raises(ValueError, match="positive"):
            noise_cls(**{"sigma": 0.2, "tau": 0.005, "dt": 1e-4, **bad})


def test_demo_replay_buffer_draws_its_share_of_demonstrations_and_keeps_them_out_of_its_pickle():
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    env, d = _demos()
    venv = VecNormalize(make_training_env(2, 1, history=2, **KW), norm_obs=True, norm_reward=False)
    venv.training = False
    buf = demo_replay_buffer_class()(1000, venv.observation_space, venv.action_space, n_envs=2)
    # marked demonstrations: their actions are 5 (no online action can be), so a batch's share can be counted
    marked = Demonstrations(d.obs, d.labels, np.full_like(d.actions, 5.0), d.rewards, d.next_obs, d.dones, d.returns)
    buf.set_demonstrations(marked, 0.5)
    first = buf.sample(64, env=venv)  # the online buffer is empty: all from the demonstrations
    assert torch.all(first.actions == 5.0) and first.observations.dtype == torch.float32
    normalised = venv.normalize_obs(d.obs)  # each row drawn is a demonstration, normalised as the env's
    gaps = np.abs(first.observations.numpy()[:, None, :] - normalised[None]).max(axis=2).min(axis=1)
    assert gaps.max() < 1e-5
    venv.reset()
    for _ in range(20):
        a = np.zeros((2, 1), dtype=np.float32)
        before = venv.get_original_obs()
        _, r, done, infos = venv.step(a)
        buf.add(before, venv.get_original_obs(), a, r, done, infos)
    batch = buf.sample(1000, env=venv)
    share = float((batch.actions == 5.0).float().mean())
    assert share == 0.5
    assert batch.observations.shape == (1000, d.obs.shape[1]) and batch.rewards.shape == (1000, 1)
    restored = pickle.loads(pickle.dumps(buf))
    assert restored.demos is None and restored.pos == buf.pos
    narrow = Demonstrations(np.zeros((4, 3)), np.zeros((4, 1)), np.zeros((4, 1)), np.zeros(4), np.zeros((4, 3)),
                            np.zeros(4), np.zeros(4))  # fmt: skip
    with pytest.raises(ValueError, match="observation shape"):
        buf.set_demonstrations(narrow)
    with pytest.raises(ValueError, match="demo_ratio"):
        buf.set_demonstrations(d, 1.5)


def test_layer_norm_critics_and_a_plain_actor():
    from stable_baselines3 import TD3
    from torch import nn

    from agents.actor import numpy_actor

    env = make_training_env(2, 1, history=2, **KW)
    model = TD3(layer_norm_critic_policy_class(), env, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]})
    for critic in (model.critic, model.critic_target):
        for q in critic.q_networks:
            kinds = [type(m) for m in q]
            assert kinds.count(nn.LayerNorm) == 2 and kinds[-1] is nn.Linear  # after each hidden layer, not the output
        assert critic.qf0 is critic.q_networks[0]
    assert not any(isinstance(m, nn.LayerNorm) for m in model.actor.modules())
    assert numpy_actor(model) is not None  # the shipped network is still a plain MLP
    ids = {id(p) for p in model.critic.parameters()}
    assert ids == {id(p) for g in model.critic.optimizer.param_groups for p in g["params"]}
    model.learn(300)


def test_critic_pretraining_learns_the_values_and_leaves_the_actor():
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    _, d = _demos(samples=400)
    venv = VecNormalize(make_training_env(2, 1, history=2, **KW), norm_obs=True, norm_reward=False)
    venv.obs_rms.mean, venv.obs_rms.var = d.obs.mean(axis=0), d.obs.var(axis=0)
    venv.training = False
    model = td3_bc_class()(
        layer_norm_critic_policy_class(), venv, seed=0, device="cpu", learning_rate=1e-3, gamma=0.9,
        replay_buffer_class=demo_replay_buffer_class(), policy_kwargs={"net_arch": [64, 64]},
    )  # fmt: skip
    model.replay_buffer.set_demonstrations(d)
    norm = Normalizer(d.obs.mean(axis=0), d.obs.var(axis=0))
    model.set_demonstrations(d.obs, d.labels, norm, 2.5, 0, 1.0, 0)
    actor0 = [p.detach().clone() for p in model.actor.parameters()]
    losses = model.pretrain_critic(600, batch_size=128)
    assert all(torch.equal(a, b) for a, b in zip(actor0, model.actor.parameters(), strict=True))
    assert len(losses) == 6 and losses[-1] < 0.5 * losses[0]
    fitted = model.pretrain_critic(600, batch_size=128, target="returns")  # regression on the returns
    assert fitted[-1] < 0.5 * fitted[0]
    assert all(torch.equal(a, b) for a, b in zip(model.critic.parameters(), model.critic_target.parameters(),
                                                 strict=True))  # fmt: skip
    with pytest.raises(ValueError, match="'td' or 'returns'"):
        model.pretrain_critic(1, target="mc")
    model.replay_buffer.set_demonstrations(_demos(gamma=None)[1])
    with pytest.raises(ValueError, match="with their returns"):
        model.pretrain_critic(1, target="returns")


def test_finetuning_cli_seeds_the_learner_and_records_it(tmp_path):
    config = tmp_path / "td3-rlpd.yml"
    config.write_text(
        "MRDamperForceTracking-v1:\n  policy: LayerNormCriticPolicy\n  n_envs: 2\n  learning_starts: 2\n"
        "  gradient_steps: 2\n  noise_type: correlated\n  noise_std: 0.1\n  noise_tau: 0.005\n"
        '  normalize: "dict(norm_obs=True, norm_reward=False)"\n  policy_kwargs: "dict(net_arch=[32, 32])"\n'
    )
    out = tmp_path / "ft"
    argv = ["train", "--algo", "td3", "--config", str(config), "--timesteps", "64", "--action-repeat", "1",
            "--history", "2", "--pretrain", "cascade", "--pretrain-samples", "200", "--pretrain-iterations", "0",
            "--pretrain-epochs", "1", "--critic-pretrain-steps", "50", "--critic-warmup", "16", "--bc-anneal", "32",
            "--duration", "0.004", "--threads", "1", *TINY, "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    meta = json.loads((out / "agent.json").read_text())
    pre = meta["pretraining"]
    assert pre["demo_ratio"] == 0.5 and pre["critic_pretrain_steps"] == 50 and len(pre["critic_pretrain_loss"]) == 1
    assert meta["env_kwargs"]["duration"] == 0.004 and meta["hyperparameters"]["noise_type"] == "correlated"


@pytest.mark.parametrize(("argv", "match"), [
    (["--critic-pretrain-steps", "10"], "needs --pretrain"),
    (["--demo-ratio", "1.5"], "--demo-ratio"),
    (["--duration", "0"], "--duration"),
    (["--critic-pretrain-steps", "-1", "--pretrain", "cascade"], "--critic-pretrain-steps must be at least 0"),
])  # fmt: skip
def test_bad_finetuning_settings_are_clear_errors(tmp_path, argv, match):
    with pytest.raises(SystemExit, match=match):
        main(["train", "--algo", "td3", "--timesteps", "64", *TINY, *argv, "--out", str(tmp_path / "x")])


def test_an_unknown_noise_type_is_refused(tmp_path):
    from stable_baselines3 import TD3

    from agents.hyperparameters import split_hyperparams

    with pytest.raises(ValueError, match="normal, correlated"):
        split_hyperparams(TD3, {"policy": "MlpPolicy", "noise_type": "pink"})
    _, kwargs = split_hyperparams(TD3, {"policy": "MlpPolicy", "noise_type": "correlated", "noise_std": 0.1}, 2e-4)
    assert kwargs["action_noise"].rho == pytest.approx(np.exp(-2e-4 / 0.005))


def test_init_from_starts_at_the_clone_and_a_frozen_actor_stays_it(tmp_path):
    from mr_env.safety import read_npz

    clone = tmp_path / "clone"
    common = ["--algo", "td3", "--pretrain", "cascade", "--pretrain-samples", "200", "--pretrain-epochs", "1",
              "--threads", "1", *TINY, "--no-progress"]  # fmt: skip
    argv = ["train", *common, "--timesteps", "0", "--action-repeat", "1", "--history", "2", "--history-encoding",
            "diff", "--pretrain-iterations", "0", "--out", str(clone)]  # fmt: skip
    assert main(argv) == 0
    tuned = tmp_path / "tuned"
    argv = ["train", *common, "--init-from", str(clone), "--timesteps", "64", "--critic-warmup", "1000000",
            "--critic-pretrain-steps", "20", "--out", str(tuned)]  # fmt: skip
    assert main(argv) == 0  # its history and action repeat are the clone's, whatever the defaults
    meta = json.loads((tuned / "agent.json").read_text())
    assert meta["history"] == 2 and meta["history_encoding"] == "diff" and meta["action_repeat"] == 1
    assert meta["init_from"]["folder"] == str(clone) and meta["wall_time_total_s"] > meta["wall_time_s"]
    a, b = read_npz(clone / "actor.npz"), read_npz(tuned / "actor.npz")
    for key in ("w0", "b0", "w2", "b2", "w4", "obs_mean", "obs_var"):
        np.testing.assert_array_equal(a[key], b[key])  # the actor was frozen: still the clone, to the bit
    with pytest.raises(SystemExit, match="not an agent folder"):
        main(
            [
                "train",
                *common,
                "--init-from",
                str(tmp_path / "nothing"),
                "--timesteps",
                "8",
                "--out",
                str(tmp_path / "y"),
            ]
        )
    with pytest.raises(SystemExit, match="--init-from needs --pretrain"):
        main(
            [
                "train",
                "--algo",
                "td3",
                "--init-from",
                str(clone),
                "--timesteps",
                "8",
                *TINY,
                "--out",
                str(tmp_path / "z"),
            ]
        )


def test_init_from_refuses_an_actor_of_other_layers(tmp_path):
    from stable_baselines3 import TD3

    from agents.actor import write_actor
    from agents.finetune import init_actor

    env = make_training_env(2, 1, history=2, **KW)
    small = TD3("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [16]})
    small.save(tmp_path / "agent.zip")
    write_actor(tmp_path, small, Normalizer(np.zeros(16), np.ones(16)))
    other = TD3("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]})
    with pytest.raises(ValueError, match="net_arch"):
        init_actor(other, tmp_path)
    same = TD3("MlpPolicy", env, seed=1, device="cpu", policy_kwargs={"net_arch": [16]})
    norm = init_actor(same, tmp_path)
    obs = np.random.default_rng(0).standard_normal((5, 16)).astype(np.float32)
    np.testing.assert_allclose(same.predict(obs, deterministic=True)[0], small.predict(obs, deterministic=True)[0],
                               atol=1e-6)  # fmt: skip
    assert norm.mean.shape == (16,)


def test_advantage_critics_split_the_state_value_from_the_action_effect(tmp_path):
    import torch
    from stable_baselines3 import TD3

    from agents.actor import numpy_actor
    from agents.finetune import advantage_critic_policy_class

    env = make_training_env(2, 1, history=2, **KW)
    kw = {"net_arch": [32, 32], "advantage_scale": 0.05}
    model = TD3(advantage_critic_policy_class(), env, seed=0, device="cpu", policy_kwargs=kw, learning_starts=10)
    head = model.critic.q_networks[0]
    s, a = torch.randn(7, 16), torch.rand(7, 1) * 2 - 1
    with torch.no_grad():
        q = model.critic.q1_forward(s, a)
        np.testing.assert_allclose(q, head.value(s) + 0.05 * head.advantage(torch.cat([s, a], 1)), atol=1e-6)
        q2 = model.critic.q1_forward(s, -a)
        dv = head.value(s) - head.value(s)
    assert torch.all(dv == 0) and not torch.allclose(q, q2)  # the action enters through A alone
    assert model.critic_target.q_networks[0].scale == 0.05 and numpy_actor(model) is not None
    model.learn(100)
    model.save(tmp_path / "m.zip")
    again = TD3.load(tmp_path / "m.zip", device="cpu")
    assert type(again.policy).__name__ == "AdvantageCriticPolicy" and again.policy.advantage_scale == 0.05
    with pytest.raises(ValueError, match="advantage_scale"):
        TD3(advantage_critic_policy_class(), env, device="cpu", policy_kwargs={"advantage_scale": 0.0})
