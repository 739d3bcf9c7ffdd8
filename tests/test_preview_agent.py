"""Preview agents (opt-in, :mod:`agents.preview`): the preview subsampled at a few offsets appended once to the
history, the same input in a sparse and in a dense preview env, the ``mpc`` teacher, clear errors, the env the
evaluation and the registry make for such an agent."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from agent_entries import check_evaluate_and_registry, smoke_train

import mr_env
from agents.envs import make_training_env
from agents.policy import AgentFolder, AgentPolicy
from agents.preview import PreviewInput, agent_preview, parse_offsets, preview_env_kwargs
from agents.residual import make_expert
from mr_env.env_config import OBS
from mrdamper.cli import main

ENV_ID = mr_env.ENV_ID
OFFSETS = [5, 10, 20]
KW = {"duration": 0.01, "reference": "sine", "excitation": "road"}


def _obs(preview, seed=1, n=2, steps=3, **kw):
    """The observations of a vector env with ``preview`` under a fixed action, ``steps`` steps from a seed."""
    env = gym.make_vec(ENV_ID, num_envs=n, preview=preview, **{**KW, **kw})
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for _ in range(steps):
        obs, *_ = env.step(np.full((n, 1), 0.2, dtype=np.float32))
        seen.append(obs)
    env.close()
    return env, np.stack(seen)


def test_the_preview_is_appended_once_after_the_history_of_the_base_entries():
    env, obs = _obs(OFFSETS)
    p = PreviewInput.from_env(env, OFFSETS)
    assert p.size == 9 and p.base_dim == len(OBS)
    assert list(p.columns) == list(range(8, 17))  # F* at 5, 10, 20; then x; then ẋ
    np.testing.assert_array_equal(p.base(obs[0]), obs[0][:, :8])
    kw = {**KW, "preview": OFFSETS}
    env = make_training_env(2, 0, history=4, history_encoding="diff", preview_input=OFFSETS, **kw)
    assert env.observation_space.shape == (4 * 8 + 9,)
    for k in range(5):
        stacked = env.reset() if k == 0 else env.step(np.zeros((2, 1), np.float32))[0]
        raw = env._obs  # the env's observation of this step: 8 entries, then the preview
        np.testing.assert_array_equal(stacked[:, -9:], raw[:, 8:17])  # appended once, as the env gives it
        np.testing.assert_array_equal(stacked[:, 24:32], raw[:, :8])  # the newest of the history (diff encoding)
    with pytest.raises(ValueError, match="does not combine with --residual"):
        make_training_env(2, 0, "cascade", preview_input=OFFSETS, **{**KW, "preview": OFFSETS})


def test_the_agents_offsets_are_found_in_a_dense_preview():
    (sparse_env, sparse), (dense_env, dense) = _obs(OFFSETS), _obs(25)
    a, b = PreviewInput.from_env(sparse_env, OFFSETS), PreviewInput.from_env(dense_env, OFFSETS)
    assert list(b.columns[:3]) == [8 + 4, 8 + 9, 8 + 19]  # F*(t + j ts) is entry 8 + j - 1 of a dense preview
    assert list(b.columns[3:6]) == [8 + 25 + 4, 8 + 25 + 9, 8 + 25 + 19]  # then x ahead
    for k in range(len(sparse)):
        np.testing.assert_array_equal(a.append(a.base(sparse[k]), sparse[k]), b.append(b.base(dense[k]), dense[k]))


def test_an_env_without_the_agents_offsets_is_a_clear_error():
    env, _ = _obs([5, 10])
    with pytest.raises(ValueError, match=r"lacks \[20\].*preview=\[5, 10, 20\]"):
        PreviewInput.from_env(env, OFFSETS)
    with pytest.raises(ValueError, match="has no preview"):
        PreviewInput.from_env(gym.make_vec(ENV_ID, num_envs=1, **KW), OFFSETS)
    with pytest.raises(ValueError, match="preview_motion=True"):
        PreviewInput.from_env(_obs(OFFSETS, preview_motion=False)[0], OFFSETS)
    for bad in ("10,x", "", "0,5", "-3"):
        with pytest.raises(ValueError, match="preview offsets|--preview-offsets"):
            parse_offsets(bad)
    assert parse_offsets("20,10,10") == [10, 20]
    with pytest.raises(ValueError, match="'offsets'"):
        agent_preview({"preview": [10]})
    assert preview_env_kwargs({}) == {} and preview_env_kwargs({"preview": {"offsets": [3]}}) == {"preview": [3]}


def _toy_policy(env, history=4):
    """An :class:`AgentPolicy` around a fixed random linear actor (no training), reading the preview at OFFSETS."""
    preview = PreviewInput.from_env(env, OFFSETS)
    w = np.random.default_rng(0).normal(0, 0.05, (history * 8 + preview.size, 1)).astype(np.float32)
    policy = AgentPolicy(object(), history=history, history_encoding="diff", preview=preview)
    policy.fast = lambda obs: np.tanh(obs @ w)
    return policy


def _actions(policy, env, steps=40, seed=4):
    obs, _ = env.reset(seed=seed)
    out = []
    for k in range(steps):
        a, _ = policy.predict(obs, None, np.full(env.num_envs, k == 0))
        out.append(a)
        obs, *_ = env.step(a)
    env.close()
    return np.stack(out)


def test_an_agent_acts_the_same_in_a_sparse_and_in_a_dense_preview_env():
    sparse = gym.make_vec(ENV_ID, num_envs=3, preview=OFFSETS, **KW)
    dense = gym.make_vec(ENV_ID, num_envs=3, preview=30, **KW)
    a, b = _actions(_toy_policy(sparse), sparse), _actions(_toy_policy(dense), dense)
    assert np.abs(a).max() > 0.01  # the actor is not idle
    np.testing.assert_array_equal(a, b)  # bitwise: the same input, the same numbers


def test_the_mpc_teacher_needs_the_dense_preview():
    dense = gym.make_vec(ENV_ID, num_envs=2, preview=200, **KW)
    teacher = make_expert("mpc", dense)
    obs, _ = dense.reset(seed=0)
    a, _ = teacher.predict(obs, None, np.ones(2, bool))
    assert a.shape == (2, 1) and np.all(np.abs(a) <= 1)
    for env in (gym.make_vec(ENV_ID, num_envs=1, **KW), gym.make_vec(ENV_ID, num_envs=1, preview=OFFSETS, **KW)):
        with pytest.raises(ValueError, match=r"expert 'mpc' does not fit this env: mpc needs the env's preview"):
            make_expert("mpc", env)
    with pytest.raises(ValueError, match="unknown expert 'oracle'; accepted: none, cascade, pid, mpc"):
        make_expert("oracle", dense)


@pytest.mark.parametrize(("argv", "match"), [
    (["--pretrain", "mpc"], "--pretrain mpc needs --preview-offsets"),
    (["--preview-offsets", "10,x"], "comma-separated whole numbers"),
    (["--preview-offsets", "0,10"], "offsets must be ints >= 1"),
    (["--preview-offsets", "10", "--residual", "cascade"], "does not combine with --residual"),
])  # fmt: skip
def test_bad_preview_settings_are_clear_errors(tmp_path, argv, match, capsys):
    tiny = ["--n-envs", "2", "--env-kwargs", '{"duration": 0.01}', "--eval-seeds", "1", "--threads", "1"]
    with pytest.raises(SystemExit) as err:
        main(["train", "--algo", "td3", "--timesteps", "64", *tiny, *argv, "--out", str(tmp_path / "x")])
    assert match in str(err.value) + capsys.readouterr().err


@pytest.fixture(scope="module")
def preview_agent(tmp_path_factory):
    """A tiny agent distilled from ``mpc`` with the preview at OFFSETS (the smoke training: a few seconds)."""
    offsets = ",".join(map(str, OFFSETS))
    return smoke_train(tmp_path_factory.mktemp("preview") / "agent", "mpc", "--preview-offsets", offsets)


@pytest.mark.slow
def test_a_preview_agent_trains_records_its_offsets_and_loads_in_either_env(preview_agent):
    meta = json.loads((preview_agent / "agent.json").read_text())
    assert meta["preview"] == {"offsets": OFFSETS, "motion": True} and meta["env_observation_shape"] == [8]
    assert meta["env_kwargs"]["preview"] == OFFSETS  # its own env previews its offsets only
    assert meta["pretraining"]["expert"] == "mpc" and [r["round"] for r in meta["pretraining"]["log"]] == [0, 1]
    assert AgentFolder(preview_agent).env_kwargs == {"preview": OFFSETS}
    runs = []
    for preview in (OFFSETS, 200):
        env = gym.make_vec(ENV_ID, num_envs=2, preview=preview, **KW)
        runs.append(_actions(AgentPolicy.load(preview_agent, env), env))
    np.testing.assert_array_equal(*runs)
    with pytest.raises(ValueError, match="has no preview"):
        AgentPolicy.load(preview_agent, gym.make_vec(ENV_ID, num_envs=1, **KW))


@pytest.mark.slow
def test_evaluate_and_the_registry_make_a_preview_agents_env(preview_agent, tmp_path):
    from controllers.registry import make_policy
    from mrdamper.scenarios import Scenario

    scenario = Scenario("hammerstein", "sine", "sine-0.131", "paper", "none")
    check_evaluate_and_registry(preview_agent, tmp_path, "preview-tmp-test", scenario, "mpc", {"preview": OFFSETS})
    env = gym.make_vec(ENV_ID, num_envs=1, preview=OFFSETS, **KW)
    assert isinstance(make_policy("preview-tmp-test", env), AgentPolicy)


def test_the_preview_summary_checks_the_targets_and_what_it_is_given(load_benchmark):
    bench = load_benchmark("preview_agents")

    def row(s, plant, policy, rmse, us=5.0):
        return {"scenario": s, "plant": plant, "policy": policy, "rmse": rmse, "rmse_std": 0.0, "policy_us": us}

    rows = [row("h", "hammerstein", "oracle", 40.0), row("h", "hammerstein", "mpc", 44.0),
            row("h", "hammerstein", "cascade", 60.0), row("h", "hammerstein", "p", 45.0, 12.0),
            row("r", "rig", "oracle", 70.0), row("r", "rig", "mpc", 58.0), row("r", "rig", "cascade", 56.0),
            row("r", "rig", "p", 57.0, 12.0)]  # fmt: skip
    s = bench.summarize({"results": rows, "meta": {"agents": ["p=/x"]}})["p"]
    assert [r["met"] for r in s["rows"]] == [True, False]  # 1.125× the limit; 57 N > min(58, 56) N
    assert s["rows"][0]["x_limit"] == 45.0 / 40.0 and s["step_target_met"] and not s["all_met"]
    with pytest.raises(ValueError, match="needs oracle, mpc, cascade.*missing: \\['mpc'\\]"):
        bench.summarize({"results": [r for r in rows if r["policy"] != "mpc"], "meta": {"agents": ["p=/x"]}})


def test_the_recipe_is_one_command(capsys, tmp_path):
    from agents.preview_recipe import main as recipe

    assert recipe(["--seed", "3", "--out", str(tmp_path / "p"), "--dry-run"]) == 0
    (train,) = capsys.readouterr().out.splitlines()
    assert train.startswith("mrdamper train --algo td3") and "--pretrain mpc" in train and "--seed 3" in train
    assert f"--out {tmp_path / 'p'}" in train and "--gradient-rounds 12" in train  # the clone: OUT/clone
    assert "--gradient-rows 16 --gradient-duration 0.5" in train  # the shipped preview's rollouts, not the default's
    with pytest.raises(SystemExit):
        recipe(["--seed", "-1", "--out", str(tmp_path / "p"), "--dry-run"])
    assert "--seed must be a whole number >= 0" in capsys.readouterr().err
