"""PPO with a KL term to the clone (agents.ppo_kl): the policy starts as the clone, its loss gains kl_coef · KL,
and ``mrdamper train`` runs it from a clone's folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.envs import make_training_env
from mrdamper.cli import main

KW = {"duration": 0.005, "reference": "reachable", "excitation": "road"}
TINY = ["--n-envs", "2", "--env-kwargs", '{"duration": 0.01}', "--eval-freq", "256", "--eval-seeds", "1"]


def _ppo(kl_coef: float = 1.0, ent_coef: float = 1e-4, seed: int = 0):
    from stable_baselines3 import PPO

    from agents.ppo_kl import kl_policy_class

    env = make_training_env(2, 1, history=2, **KW)
    kw = {"net_arch": {"pi": [16, 16], "vf": [16]}, "log_std_init": -2.0, "kl_coef": kl_coef}
    return PPO(kl_policy_class(), env, seed=seed, device="cpu", policy_kwargs=kw, ent_coef=ent_coef, n_steps=8,
               batch_size=16)  # fmt: skip


def test_the_kl_term_is_the_gaussians_kl_and_rides_in_the_entropy():
    import torch
    from torch.distributions import Normal, kl_divergence

    model = _ppo(kl_coef=0.5, ent_coef=0.01)
    policy = model.policy
    obs = torch.as_tensor(np.random.default_rng(0).standard_normal((32, 16)).astype(np.float32))
    actions = torch.zeros((32, 1))
    _, _, plain = policy.evaluate_actions(obs, actions)  # no reference yet: SB3's entropy
    policy.set_reference(model.ent_coef)
    _, _, same = policy.evaluate_actions(obs, actions)
    torch.testing.assert_close(same, plain)  # at the reference the KL is 0
    assert policy.kl_mean == pytest.approx(0.0, abs=1e-7)
    with torch.no_grad():  # move the mean and the spread away from the clone
        policy.action_net[0].bias += 0.3
        policy.log_std += 0.2
    _, _, moved = policy.evaluate_actions(obs, actions)
    features = policy.extract_features(obs)
    with torch.no_grad():
        mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
        mean0 = policy._reference(features)
        std, std0 = torch.exp(policy.log_std), torch.exp(policy._reference_log_std)
        kl = kl_divergence(Normal(mean, std), Normal(mean0, std0)).sum(-1)
        entropy = Normal(mean, std).entropy().sum(-1)
    assert float(kl.min()) > 0.01
    torch.testing.assert_close(moved.detach(), entropy - (0.5 / 0.01) * kl)  # ent_coef·(−H') = −ent·H + kl_coef·KL
    assert policy.kl_mean == pytest.approx(float(kl.mean()), rel=1e-5)


def test_the_mean_is_a_td3_actor_and_init_from_copies_the_clone(tmp_path):
    from stable_baselines3 import TD3

    from agents.actor import numpy_actor, write_actor
    from agents.finetune import init_actor
    from agents.pretrain import Normalizer

    env = make_training_env(2, 1, history=2, **KW)
    clone = TD3("MlpPolicy", env, seed=3, device="cpu", policy_kwargs={"net_arch": [16, 16]})
    clone.save(tmp_path / "agent.zip")
    write_actor(tmp_path, clone, Normalizer(np.zeros(16), np.ones(16)))
    model = _ppo()
    init_actor(model, tmp_path)
    obs = np.random.default_rng(1).standard_normal((7, 16)).astype(np.float32)
    np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], clone.predict(obs, deterministic=True)[0],
                               atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(numpy_actor(model)(obs), numpy_actor(clone)(obs), atol=1e-6)  # actor.npz's path
    wide = TD3("MlpPolicy", env, seed=3, device="cpu", policy_kwargs={"net_arch": [32, 32]})
    wide.save(tmp_path / "agent.zip")
    write_actor(tmp_path, wide, Normalizer(np.zeros(16), np.ones(16)))
    with pytest.raises(ValueError, match="net_arch"):
        init_actor(_ppo(), tmp_path)


def test_bad_kl_settings_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="kl_coef must be a finite number >= 0"):
        _ppo(kl_coef=-1.0)
    with pytest.raises(ValueError, match="ent_coef must be > 0"):
        model = _ppo(ent_coef=0.0)
        model.policy.set_reference(model.ent_coef)
    _ppo(kl_coef=0.0, ent_coef=0.0).policy.set_reference(0.0)  # no KL term: PPO's own loss, any ent_coef
    with pytest.raises(SystemExit, match="--kl-coef must be a finite number >= 0"):
        main(["train", "--algo", "ppo", "--kl-coef", "-2", *TINY, "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit, match="--kl-coef weighs KLActorCriticPolicy's KL term"):
        main(["train", "--algo", "ppo", "--kl-coef", "2", "--timesteps", "8", *TINY, "--out", str(tmp_path / "y")])


def test_mrdamper_train_fine_tunes_a_clone_with_ppo_and_the_kl_term(tmp_path):
    from mr_env.safety import read_npz

    clone = tmp_path / "clone"
    common = ["--pretrain", "cascade", "--pretrain-samples", "200", "--pretrain-epochs", "1", "--threads", "1",
              *TINY, "--no-progress"]  # fmt: skip
    clone_argv = ["train", "--algo", "td3", "--config", "agents/hyperparams/td3-bc.yml", *common, "--timesteps", "0",
                  "--action-repeat", "1", "--history", "2", "--history-encoding", "diff", "--pretrain-iterations",
                  "0", "--out", str(clone)]  # fmt: skip
    assert main(clone_argv) == 0
    ppo = ["train", "--algo", "ppo", "--config", "agents/hyperparams/ppo-kl.yml", *common, "--init-from", str(clone),
           "--n-envs", "2", "--bc-weight", "0", "--kl-coef", "0.5", "--hyperparams", "n_epochs:2",
           "learning_rate:1e-4"]  # fmt: skip
    frozen = tmp_path / "frozen"
    assert main([*ppo, "--timesteps", "1024", "--critic-warmup", "1000000", "--out", str(frozen)]) == 0
    meta = json.loads((frozen / "agent.json").read_text())
    assert meta["algo"] == "ppo" and meta["init_from"]["folder"] == str(clone)
    assert "'kl_coef': 0.5" in meta["hyperparameters"]["policy_kwargs"]  # --kl-coef over the YAML's 1.0
    assert (meta["hyperparameters"]["n_epochs"], meta["hyperparameters"]["learning_rate"]) == (2, 1e-4)
    a, b = read_npz(clone / "actor.npz"), read_npz(frozen / "actor.npz")
    for key in ("w0", "b0", "w2", "b2", "w4", "obs_mean", "obs_var"):
        np.testing.assert_array_equal(a[key], b[key])  # the actor frozen (value warm-up): still the clone
    moved = tmp_path / "moved"
    assert main([*ppo, "--timesteps", "1024", "--out", str(moved)]) == 0
    c = read_npz(moved / "actor.npz")
    assert not np.array_equal(a["w4"], c["w4"])  # PPO's updates moved it
    import gymnasium as gym

    import mr_env
    from agents.policy import AgentPolicy

    env = gym.make(mr_env.ENV_ID, duration=0.01)
    policy = AgentPolicy.load(moved, env)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, deterministic=True)
    assert action.shape == (1,) and np.all(np.abs(action) <= 1.0)


def test_hyperparameter_overrides_are_key_value_pairs(tmp_path):
    from agents.hyperparameters import parse_override

    assert parse_override("learning_rate:3e-4") == ("learning_rate", 3e-4)  # a number, though YAML 1.1 says string
    assert parse_override("n_epochs: 10") == ("n_epochs", 10)
    assert parse_override("policy:MlpPolicy") == ("policy", "MlpPolicy")
    for bad in ("learning_rate", ":3", "n_epochs:"):
        with pytest.raises(ValueError, match="KEY:VALUE"):
            parse_override(bad)
    with pytest.raises(SystemExit):  # argparse: the form named on stderr
        main(["train", "--algo", "ppo", "--hyperparams", "n_epochs", *TINY, "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit, match="does not accept the hyperparameter.*no_such_key"):
        main(["train", "--algo", "ppo", "--hyperparams", "no_such_key:1", "--timesteps", "8", *TINY, "--out",
              str(tmp_path / "y")])  # fmt: skip
