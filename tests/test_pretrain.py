"""Learning agents that can be believed: env-rate history in training and evaluation, training reward
transforms, behaviour cloning + DAgger on the cascade, fine-tuning that keeps it, CrossQ and RecurrentPPO."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest

import mr_env
from agents.envs import make_training_env, training_env_kwargs
from agents.finetune import make_callback
from agents.folders import algorithm
from agents.policy import AgentPolicy
from agents.pretrain import Normalizer, PretrainSettings, collect, fit
from agents.residual import make_expert
from agents.reward import RewardTransform
from mrdamper.cli import main

ENV_ID = mr_env.ENV_ID
KW = {"duration": 0.005, "reference": "reachable", "excitation": "road"}
TINY = ["--n-envs", "2", "--env-kwargs", '{"duration": 0.01}', "--eval-freq", "256", "--eval-seeds", "1"]


def test_reward_transforms_are_monotone_and_checked():
    r = -(np.array([0.0, 1.0, 30.0, 300.0]) ** 2) / 3000.0**2  # the env's reward at 0, 1, 30, 300 N
    assert np.array_equal(RewardTransform("env")(r), r.astype(np.float32))
    scale = RewardTransform("scale", 10.0)(r)
    np.testing.assert_allclose(scale, [0, -0.01, -9, -900], rtol=1e-5)
    log = RewardTransform("log", 10.0)(r)
    np.testing.assert_allclose(log, -np.log1p([0, 0.01, 9, 900]), rtol=1e-5)
    assert np.all(np.diff(log) < 0)
    for bad, match in ((("cube", 10.0), "one of"), (("log", 0.0), "positive"), (("log", float("nan")), "positive")):
        with pytest.raises(ValueError, match=match):
            RewardTransform(*bad)
    gained = RewardTransform("log", 10.0, gain=0.01)
    np.testing.assert_allclose(gained(r), 0.01 * log, rtol=1e-6)
    assert gained.describe()["gain"] == 0.01 and "gain" not in RewardTransform("log", 10.0).describe()
    with pytest.raises(ValueError, match="gain"):
        RewardTransform("log", 10.0, gain=-1.0)


def test_training_reward_is_transformed_and_the_evaluation_is_not():
    plain = make_training_env(2, 3, **KW)
    logged = make_training_env(2, 3, reward=RewardTransform("log", 5.0), **KW)
    plain.reset(), logged.reset()
    a = np.full((2, 1), 0.3, dtype=np.float32)
    for _ in range(10):
        _, r0, _, _ = plain.step(a)
        _, r1, _, _ = logged.step(a)
    np.testing.assert_allclose(r1, -np.log1p(-r0 * (3000.0 / 5.0) ** 2), rtol=1e-4)


@pytest.mark.parametrize("expert", ["cascade", "mpc-causal"])
def test_expert_labels_are_the_experts_closed_loop(expert):
    """Driven by its own labels (no noise), the demonstration env is the expert's closed loop."""
    env = make_training_env(1, 5, history=2, expert=expert, **KW)
    settings = PretrainSettings(noise_std=0.0, expert=expert)
    demos = collect(env, None, 40, 1.0, settings, np.random.default_rng(0))
    x, y = demos.obs, demos.labels
    single = gym.make(ENV_ID, **training_env_kwargs(**KW))
    teacher = make_expert(expert, single)
    obs, _ = single.reset(seed=5)
    state, start = None, True
    for k in range(40):
        a, state = teacher.predict(obs, state, np.array([start]))
        start = False
        assert y[k, 0] == pytest.approx(float(a[0]), abs=1e-6)
        np.testing.assert_allclose(x[k, 8:], obs, atol=1e-6)
        obs, *_ = single.step(a)


def test_demonstrations_that_do_not_fit_the_agent_are_refused():
    class Wide:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.full((len(obs), 2), 0.5), None

    env = make_training_env(1, 5, **KW)
    from agents.residual import ActionComposer

    env.expert = ActionComposer(1, Wide())
    with pytest.raises(ValueError):  # a 2-wide action cannot fill the (n, 1) labels
        collect(env, None, 10, 1.0, PretrainSettings(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="no expert"):
        make_training_env(1, 5, **KW).expert_action  # noqa: B018
    with pytest.raises(ValueError, match="unknown expert"):
        PretrainSettings(expert="sac")
    with pytest.raises(ValueError, match="noise_std"):
        PretrainSettings(noise_std=5.0)


def test_behaviour_cloning_fits_the_labels():
    from stable_baselines3 import TD3

    env = make_training_env(4, 1, history=4, history_encoding="diff", expert="cascade", **KW)
    demos = collect(env, None, 2000, 1.0, PretrainSettings(), np.random.default_rng(0))
    x, y = demos.obs, demos.labels
    model = TD3("MlpPolicy", env, seed=0, device="cpu", learning_starts=10**9)
    norm = Normalizer(x.mean(axis=0), x.var(axis=0))
    import torch

    with torch.no_grad():
        before = float(((model.policy._predict(torch.as_tensor(norm(x)), True) - torch.as_tensor(y)) ** 2).mean())
    after = fit(model, x, y, norm, PretrainSettings(epochs=20, batch_size=256), np.random.default_rng(0))
    assert after < 0.5 * before


def test_critic_warmup_freezes_the_actor_and_the_bc_term_anneals():
    import torch
    from stable_baselines3 import TD3

    env = make_training_env(2, 1, **KW)
    x = np.random.default_rng(0).standard_normal((64, 8)).astype(np.float32)
    y = np.zeros((64, 1), dtype=np.float32)
    model = TD3("MlpPolicy", env, seed=0, device="cpu", learning_starts=20, train_freq=1, gradient_steps=1)
    norm = Normalizer(np.zeros(8), np.ones(8))
    actor0 = [p.detach().clone() for p in model.actor.parameters()]
    critic0 = [p.detach().clone() for p in model.critic.parameters()]
    model.learn(200, callback=make_callback(model, x, y, norm, critic_warmup=10**6, bc_weight=1.0, bc_anneal=100))
    assert all(torch.equal(a, b) for a, b in zip(actor0, model.actor.parameters(), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, model.critic.parameters(), strict=True))
    assert all(p.requires_grad for p in model.actor.parameters())  # unfrozen at the end
    model.learn(200, callback=make_callback(model, x, y, norm, critic_warmup=0, bc_weight=1.0, bc_anneal=100))
    assert not all(torch.equal(a, b) for a, b in zip(actor0, model.actor.parameters(), strict=True))


def test_pretrain_cli_writes_an_agent_that_runs_alone(tmp_path):
    out = tmp_path / "bc"
    argv = ["train", "--algo", "td3", "--timesteps", "64", "--action-repeat", "1", "--history", "4",
            "--history-stride", "2", "--history-encoding", "diff", "--pretrain", "cascade", "--pretrain-samples",
            "400", "--pretrain-iterations", "1", "--pretrain-epochs", "1", "--reward", "log", "--threads", "1",
            *TINY, "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    meta = json.loads((out / "agent.json").read_text())
    assert meta["history"] == 4 and meta["history_stride"] == 2 and meta["history_encoding"] == "diff"
    assert meta["history_rate"] == "env" and meta["reward"] == {"kind": "log", "error_scale_N": 10.0}
    log = meta["pretraining"]["log"]
    assert [r["round"] for r in log] == [0, 1] and all(np.isfinite(r["rmse"]) for r in log)
    from agents.curves import main as curves
    from agents.curves import read_run

    _, _, _, samples, round_rmse = read_run(out)  # the DAgger rounds are on the learning curve
    assert list(samples) == [400, 800] and np.all(np.isfinite(round_rmse))
    assert curves([str(out), "--out", str(tmp_path / "c.png"), "--references", ""]) == 0
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    env = gym.make(ENV_ID, duration=0.01)
    policy = AgentPolicy.load(out, env)
    assert policy.base is None and policy.obs_rms.mean.shape == (32,)  # the network reads 4 × 8 entries
    obs, _ = env.reset(seed=0)
    for k in range(30):
        a, _ = policy.predict(obs, None, np.array([k == 0]))
        assert env.action_space.contains(a)
        obs, *_ = env.step(a)


@pytest.mark.parametrize(("argv", "match"), [
    (["--pretrain", "cascade", "--residual", "cascade"], "pure agents"),
    (["--history", "1", "--history-stride", "4"], "history length of at least 2"),
    (["--history-stride", "0"], "--history-stride must be at least 1"),
    (["--pretrain-samples", "0", "--pretrain", "cascade"], "--pretrain-samples must be at least 1"),
    (["--bc-weight", "nan"], "--bc-weight"),
])  # fmt: skip
def test_bad_training_settings_are_clear_errors(tmp_path, argv, match):
    with pytest.raises(SystemExit, match=match):
        main(["train", "--algo", "td3", "--timesteps", "64", *TINY, *argv, "--out", str(tmp_path / "x")])


@pytest.mark.parametrize("algo", ["crossq", "recurrentppo"])
def test_crossq_and_recurrent_ppo_train_and_run(tmp_path, algo):
    assert algorithm(algo).__name__ in ("CrossQ", "RecurrentPPO")
    out = tmp_path / algo
    argv = ["train", "--algo", algo, "--timesteps", "256", "--threads", "1", *TINY, "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    env = gym.make_vec(ENV_ID, num_envs=2, duration=0.01)
    with pytest.raises(ValueError, match="has no actor.npz"):  # the NumPy actor does not cover them: pickle only
        AgentPolicy.load(out, env)
    from agents.folders import PickleTrustWarning

    with pytest.warns(PickleTrustWarning):
        policy = AgentPolicy.load(out, env, trust=True)  # our own run
    obs, _ = env.reset(seed=0)
    for k in range(12):
        a, _ = policy.predict(obs, None, np.full(2, k == 0))
        assert a.shape == (2, 1) and np.all(np.abs(a) <= 1)
        obs, *_ = env.step(a)
    if algo == "recurrentppo":
        assert policy.recurrent and policy._lstm is not None


def test_bc_schedule():
    from agents.finetune import bc_schedule

    assert bc_schedule(-5, 2.0, 100) == 2.0 and bc_schedule(0, 2.0, 100) == 2.0
    assert bc_schedule(50, 2.0, 100) == pytest.approx(1.0) and bc_schedule(500, 2.0, 100) == 0.0
    assert bc_schedule(10**9, 2.0, 0) == 2.0  # no anneal: constant


def test_td3_bc_keeps_the_actor_during_warmup_then_clones_the_demonstrations():
    import torch

    from agents.finetune import td3_bc_class

    env = make_training_env(2, 1, **KW)
    rng = np.random.default_rng(0)
    x = rng.standard_normal((256, 8)).astype(np.float32)
    y = np.tanh(x[:, :1]).astype(np.float32)  # a target the actor can learn
    norm = Normalizer(np.zeros(8), np.ones(8))
    model = td3_bc_class()("MlpPolicy", env, seed=0, device="cpu", learning_starts=20, learning_rate=1e-3)
    model.set_demonstrations(x, y, norm, alpha=0.0, critic_warmup=10**6, bc_weight=1.0, bc_anneal=0)
    actor0 = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(100)
    assert all(torch.equal(a, b) for a, b in zip(actor0, model.actor.parameters(), strict=True))

    def bc_error() -> float:
        with torch.no_grad():
            return float(((model.actor(torch.as_tensor(x)) - torch.as_tensor(y)) ** 2).mean())

    before = bc_error()
    model.critic_warmup = 0
    model.learn(600, reset_num_timesteps=False)
    assert bc_error() < 0.5 * before  # α = 0: the actor loss is the BC term alone
    from stable_baselines3 import TD3

    assert isinstance(model, TD3)


@pytest.mark.parametrize("algo", ["td3", "sac", "ppo", "crossq"])
def test_numpy_inference_is_the_sb3_policy(algo):
    from agents.actor import numpy_actor

    env = make_training_env(2, 1, history=4, history_encoding="diff", **KW)
    model = algorithm(algo)("MlpPolicy", env, seed=0, device="cpu")
    fast = numpy_actor(model)
    if algo == "crossq":  # batch renormalisation: through SB3's predict
        assert fast is None
        return
    obs = np.random.default_rng(1).standard_normal((64, 32)).astype(np.float32) * 2
    expect, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(fast(obs), expect, rtol=0, atol=2e-5)


def test_a_history_longer_than_the_episode_is_refused():
    with pytest.raises(ValueError, match="longer than the episode's 50 steps"):
        make_training_env(1, 0, history=16, history_stride=4, **KW)  # 61 samples
    make_training_env(1, 0, history=8, history_stride=7, **KW)  # 50 samples: fits


def test_named_training_mixes():
    import argparse

    from agents.envs import TRAINING_MIXES, parse_env_kwargs

    assert parse_env_kwargs("coverage") == TRAINING_MIXES["coverage"]
    plants = {c.get("plant", "hammerstein") for c in TRAINING_MIXES["coverage"]}
    assert plants == {"hammerstein", "rig"}  # one pure agent for both plants of the default evaluation
    with pytest.raises(argparse.ArgumentTypeError, match="JSON object"):
        parse_env_kwargs("coverage-typo")
    env = make_training_env(5, 0, mix=TRAINING_MIXES["rig-mismatch"], duration=0.005)
    assert env.num_envs == 5


def test_shipping_keeps_the_actions_and_drops_what_only_training_needs(tmp_path):
    from agents.ship import main as ship_main

    run = tmp_path / "run"
    argv = ["train", "--algo", "td3", "--timesteps", "300", "--action-repeat", "1", "--history", "2",
            "--pretrain", "cascade", "--pretrain-samples", "200", "--pretrain-iterations", "0", "--threads", "1",
            *TINY, "--out", str(run), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    assert ship_main([str(run), "mine", "--dest", str(tmp_path / "trained"), "--trust-pickle"]) == 0
    shipped = tmp_path / "trained" / "mine"
    assert (shipped / "agent.zip").stat().st_size <= (run / "agent.zip").stat().st_size
    from stable_baselines3 import TD3

    slim = TD3.load(shipped / "agent.zip", device="cpu")
    assert not slim.actor.optimizer.state and not slim.critic.optimizer.state  # no Adam moments shipped
    assert getattr(slim, "demo_x", None) is None  # nor the demonstrations
    assert json.loads((shipped / "agent.json").read_text())["shipped_from"] == str(run)
    assert (run / "actor.npz").is_file() and (shipped / "actor.npz").is_file()  # each for its own zip
    env = gym.make_vec(ENV_ID, num_envs=2, duration=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither actor file is taken for another zip's
        a, b = AgentPolicy.load(run, env), AgentPolicy.load(shipped, env)
    obs, _ = env.reset(seed=3)
    for k in range(20):
        x, _ = a.predict(obs, None, np.full(2, k == 0))
        y, _ = b.predict(obs, None, np.full(2, k == 0))
        np.testing.assert_array_equal(x, y)
        obs, *_ = env.step(x)
    with pytest.raises(SystemExit, match="not an agent folder"):
        ship_main([str(tmp_path), "x", "--dest", str(tmp_path / "trained")])
    with pytest.raises(SystemExit, match="plain folder name"):
        ship_main([str(run), "../x", "--dest", str(tmp_path / "trained")])
    with pytest.raises(SystemExit):
        ship_main([])  # RUN and NAME, or --actor-files


def test_train_without_algo_trains_the_default_recipe(tmp_path):
    """A bare ``mrdamper train`` is the shipped pure agent's recipe (agents.train_cli.RECIPE); what the command line
    gives replaces the recipe's value; with --algo the plain defaults stay."""
    from agents.train_cli import RECIPE

    out = tmp_path / "recipe"
    argv = ["train", "--out", str(out), "--n-envs", "4", "--duration", "0.12", "--pretrain-samples", "200",
            "--pretrain-iterations", "0", "--pretrain-epochs", "1", "--eval-freq", "256", "--eval-seeds", "1",
            "--threads", "1", "--no-progress", "--gradient-rounds", "1", "--gradient-rows", "2",
            "--gradient-duration", "0.15"]  # fmt: skip
    assert main(argv) == 0
    # the clone in OUT/clone, then the recipe's gradient fine-tuning from it into OUT
    clone = json.loads((out / "clone" / "agent.json").read_text())
    assert clone["timesteps"] == 0 and "gradient_finetune" not in clone
    meta = json.loads((out / "agent.json").read_text())
    tuned = meta["gradient_finetune"]
    assert meta["init_from"] == str(out / "clone") and meta["command"] == "mrdamper " + " ".join(argv)
    assert tuned["rounds"] == 1 and len(tuned["log"]) == 2 and tuned["seed"] == 0
    assert (tuned["eta"], tuned["eta_final"]) == (0.05, 0.02)  # the recipe's step schedule
    assert (tuned["rows"], tuned["duration"]) == (2, 0.15)  # the rollouts the command line gave
    assert all(np.isfinite(e["rmse"]) for e in tuned["log"])
    assert meta["wall_time_s"] >= clone["wall_time_s"]  # the clone's training counted in
    changed = not np.array_equal(np.load(out / "actor.npz")["w0"], np.load(out / "clone" / "actor.npz")["w0"])
    assert changed == (tuned["best_round"] > 0)  # OUT holds the best round's actor (round 0: the clone's)
    assert meta["algo"] == RECIPE["algo"] == "td3" and meta["timesteps"] == 0
    assert (meta["history"], meta["history_encoding"], meta["action_repeat"]) == (16, "diff", 1)
    assert meta["pretraining"]["expert"] == "cascade" and meta["pretraining"]["iterations"] == 0
    assert [(c["plant"], c["reference"]) for c in meta["env_kwargs"]] == [
        ("hammerstein", "reachable"),
        ("rig", "reachable"),
        ("hammerstein", "sine"),
        ("rig", "sine"),
    ]  # the coverage mix
    assert meta["hyperparameters"]["policy_kwargs"] == "dict(net_arch=[256, 256])"  # td3-bc.yml's
    plain = tmp_path / "plain"
    assert main(["train", "--algo", "td3", "--timesteps", "64", *TINY, "--out", str(plain), "--no-progress"]) == 0
    meta = json.loads((plain / "agent.json").read_text())
    assert (meta["history"], meta["history_encoding"], meta["action_repeat"]) == (1, "raw", 5)
    assert "pretraining" not in meta


def test_gradient_rounds_default_and_errors(tmp_path):
    """The recipe fine-tunes 12 rounds; a run of one's own, or a resumed one, none unless asked; the option's
    misuses are clear errors."""
    import argparse

    from agents.train_cli import add_arguments, check_training_arguments, resolve_defaults

    parser = argparse.ArgumentParser()
    add_arguments(parser)

    def settings(*argv: str) -> argparse.Namespace:
        args = resolve_defaults(parser.parse_args(["--out", str(tmp_path / "x"), *argv]))
        check_training_arguments(args)
        return args

    assert settings().gradient_rounds == 12
    assert settings("--algo", "td3").gradient_rounds == 0
    assert settings("--resume").gradient_rounds == 0
    assert settings("--algo", "td3", "--gradient-rounds", "3").gradient_rounds == 3
    # the recipe on its own mix fine-tunes on coverage-road; with a mix of one's own, or --algo, on that mix
    from agents.envs import TRAINING_MIXES

    assert settings().gradient_env_kwargs == TRAINING_MIXES["coverage-road"]
    assert settings("--env-kwargs", "coverage").gradient_env_kwargs is None
    assert settings("--algo", "td3", "--gradient-rounds", "3").gradient_env_kwargs is None
    assert settings("--gradient-rounds", "0").gradient_env_kwargs is None
    assert settings("--gradient-env-kwargs", "coverage").gradient_env_kwargs == TRAINING_MIXES["coverage"]
    banded = settings("--band-observation", "nominal")  # band-road in one command: the band, then coverage-road
    assert banded.band_observation == "nominal" and banded.gradient_env_kwargs == TRAINING_MIXES["coverage-road"]
    for argv, message in [
        (("--gradient-rounds", "-1"), "--gradient-rounds must be at least 0"),
        (("--algo", "sac", "--gradient-rounds", "2"), "fine-tunes a TD3 actor"),
        (("--resume", "--gradient-rounds", "2"), "does not go with --resume"),
        (("--gradient-rows", "0"), "--gradient-rows must be a whole number >= 1, got 0"),
        (("--gradient-duration", "nan"), "--gradient-duration must be a positive number"),
        (("--gradient-duration", "-1"), "--gradient-duration must be a positive number"),
        (("--algo", "td3", "--gradient-rows", "8"), "give it rounds"),
        (("--algo", "td3", "--gradient-env-kwargs", "coverage-road"), "give it rounds"),
    ]:
        with pytest.raises(SystemExit, match=message):
            settings(*argv)
    assert not (tmp_path / "x").exists()  # stopped before any training, nothing written


def test_the_recipe_fine_tunes_on_episodes_as_long_as_the_evaluation():
    """Without --gradient-rows/--gradient-duration the fine-tuning rolls out GRADIENT_RECIPE's 32 episodes per
    configuration of mrdamper evaluate's length."""
    from agents.train_cli import GRADIENT_RECIPE
    from mrdamper.evaluate_cli import FORCE_TRACKING_DURATION

    assert GRADIENT_RECIPE["duration"] == FORCE_TRACKING_DURATION and GRADIENT_RECIPE["rows"] == 32
