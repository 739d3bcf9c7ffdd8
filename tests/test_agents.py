"""RL agents: ``mrdamper train``, the residual composition, action repeat, loading for evaluation, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import mr_env
from agents.envs import make_training_env, training_env_kwargs
from agents.hyperparameters import load_hyperparams, split_hyperparams
from agents.policy import AgentPolicy
from agents.residual import make_base
from controllers.cascade import CascadePolicy
from mrdamper.cli import main

ENV_ID = mr_env.ENV_ID
#: the version the agents under agents/trained/v0 were trained on
V0 = mr_env.env_id(0)
KW = {"duration": 0.005, "reference": "reachable", "excitation": "road"}
TINY = ["--n-envs", "2", "--env-kwargs", '{"duration": 0.05}', "--eval-freq", "256", "--eval-seeds", "1"]


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    assert main(["train", "--algo", "ppo", "--timesteps", "512", *TINY, "--out", str(out), "--no-progress"]) == 0
    return out


def test_train_writes_a_complete_agent_folder(ppo_run):
    for name in ("agent.zip", "vecnormalize.pkl", "agent.json", "evaluations.csv"):
        assert (ppo_run / name).stat().st_size > 0, name
    meta = json.loads((ppo_run / "agent.json").read_text())
    assert meta["algo"] == "ppo" and meta["seed"] == 0 and meta["timesteps"] >= 512
    assert meta["ts"] == pytest.approx(1e-4) and meta["action_repeat"] == 5
    assert {"python", "numpy", "gymnasium", "stable_baselines3", "torch"} <= set(meta["versions"])
    assert meta["wall_time_s"] > 0 and 0 < meta["cpu_time_s"] and "train" in meta["command"]
    rows = (ppo_run / "evaluations.csv").read_text().splitlines()
    assert rows[0] == "timesteps,rmse,return" and len(rows) >= 2


def test_training_logs_stay_inside_pytest_tmp(ppo_run, tmp_path_factory):
    """SB3 writes its logger folder where SB3_LOGDIR points (tests/conftest.py), not ``/tmp/SB3-<date>``."""
    import os
    import tempfile
    from pathlib import Path

    logs = Path(os.environ["SB3_LOGDIR"])
    assert logs.is_dir()  # created by SB3's logger during the training run
    base = tmp_path_factory.getbasetemp()
    assert logs.is_relative_to(base) and Path(tempfile.gettempdir()).is_relative_to(base)


def test_resume_continues_the_run(ppo_run):
    before = json.loads((ppo_run / "agent.json").read_text())["timesteps"]
    argv = ["train", "--algo", "ppo", "--timesteps", "1024", *TINY, "--out", str(ppo_run), "--no-progress", "--resume"]
    with pytest.raises(SystemExit, match=r"--resume: .* loads through pickle.*--trust-pickle"):
        main(argv)
    argv.append("--trust-pickle")
    assert main(argv) == 0  # --timesteps is the run's total
    meta = json.loads((ppo_run / "agent.json").read_text())
    assert before < 1024 <= meta["timesteps"] and meta["resumed_at_steps"] == [before]
    with pytest.raises(SystemExit, match=f"has trained {meta['timesteps']} agent steps already and --timesteps 1024"):
        main(argv)
    assert "--resume" not in meta["command"] and "--resume" in meta["resumed_with"][-1]
    with pytest.raises(SystemExit, match="holds a ppo agent"):
        main(
            ["train", "--algo", "sac", "--timesteps", "64", *TINY, "--out", str(ppo_run), "--resume", "--trust-pickle"]
        )


def test_loaded_agent_runs_and_holds_its_action(ppo_run):
    env = gym.make(ENV_ID, duration=0.01)
    policy = AgentPolicy.load(ppo_run, env)
    obs, _ = env.reset(seed=0)
    actions, start = [], True
    for _ in range(20):
        a, _ = policy.predict(obs, None, np.array([start]))
        start = False
        actions.append(float(a[0]))
        obs, *_ = env.step(a)
    blocks = np.array(actions).reshape(4, 5)  # action repeat 5: one action per block
    assert np.all(blocks == blocks[:, :1])
    assert np.all(np.abs(actions) <= 1.0)
    env.close()


def test_agent_for_another_ts_is_refused(ppo_run):
    env = gym.make(ENV_ID, ts=2e-4, duration=0.01, plant="rig")
    with pytest.raises(ValueError, match="ts = 0.0001 s"):
        AgentPolicy.load(ppo_run, env)
    env.close()
    with pytest.raises(ValueError, match="not an agent folder"):
        AgentPolicy.load(ppo_run / "checkpoints", gym.make(ENV_ID, duration=0.01))


def test_untrained_residual_agent_is_its_base(tmp_path):
    """The residual agent's output layer starts at zero: before learning it acts exactly as the cascade."""
    out = tmp_path / "rsac"
    argv = ["train", "--algo", "sac", "--residual", "cascade", "--timesteps", "64", *TINY, "--out", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    env = gym.make(ENV_ID, reference="reachable", duration=0.02)
    agent, cascade = AgentPolicy.load(out, env), CascadePolicy.from_env(env)
    obs, _ = env.reset(seed=3)
    state, start = None, True
    for _ in range(env.unwrapped.n_steps):
        a, _ = agent.predict(obs, None, np.array([start]))
        b, state = cascade.predict(obs, state, np.array([start]))
        start = False
        assert float(a[0]) == pytest.approx(float(b[0]), abs=1e-6)
        obs, *_ = env.step(b)
    env.close()


def test_observation_history_is_vecframestack():
    """Oldest first, zeros before the episode's first observation, cleared per row at an episode start,
    pushed only for the rows given; the terminal stack leaves the buffer alone."""
    from agents.residual import make_history

    h = make_history(2, 3, 3, rate="decision")
    obs = lambda v: np.full((2, 3), v, dtype=np.float32)  # noqa: E731
    np.testing.assert_array_equal(h.push(obs(1.0), starts=np.ones(2, bool))[0], [0, 0, 0, 0, 0, 0, 1, 1, 1])
    h.push(obs(2.0))
    h.push(obs(3.0), rows=np.array([True, False]))
    np.testing.assert_array_equal(h.out[0], [1, 1, 1, 2, 2, 2, 3, 3, 3])
    np.testing.assert_array_equal(h.out[1], [0, 0, 0, 1, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(h.terminal(0, np.full(3, 4.0)), [2, 2, 2, 3, 3, 3, 4, 4, 4])
    np.testing.assert_array_equal(h.out[0], [1, 1, 1, 2, 2, 2, 3, 3, 3])
    h.push(obs(5.0), starts=np.array([False, True]))
    np.testing.assert_array_equal(h.out[1], [0, 0, 0, 0, 0, 0, 5, 5, 5])
    np.testing.assert_array_equal(h.out[0], [2, 2, 2, 3, 3, 3, 5, 5, 5])
    with pytest.raises(ValueError, match="positive integer"):
        make_history(2, 3, 0)


class _Recorder:
    """A stand-in SB3 model: records what it is shown, answers a fixed action."""

    def __init__(self):
        self.seen = []

    def predict(self, obs, deterministic=True):
        self.seen.append(np.array(obs))
        return np.full((obs.shape[0], 1), 0.25, dtype=np.float32), None


@pytest.mark.parametrize(("residual", "repeat", "history", "stride", "encoding"), [
    ("none", 5, 3, 1, "raw"), ("cascade", 5, 3, 1, "raw"), ("none", 1, 16, 1, "diff"), ("none", 5, 4, 3, "raw"),
    ("cascade", 2, 3, 4, "diff"),
])  # fmt: skip
def test_env_rate_history_is_the_same_in_training_and_evaluation(residual, repeat, history, stride, encoding):
    """AgentVecEnv (training) and AgentPolicy (evaluation) stack the env's observations at its own rate, across
    the action repeat and an episode boundary, identically."""
    env = make_training_env(1, 7, residual, repeat, history=history, history_stride=stride,
                            history_encoding=encoding, **KW)  # fmt: skip
    trained = [env.reset()]
    for _ in range(70 // repeat):  # one episode of 50 env steps, then into the next
        obs, _, dones, infos = env.step(np.full((1, 1), 0.25, dtype=np.float32))
        if dones[0]:
            terminal = infos[0]["terminal_observation"]
        trained.append(obs)
    model = _Recorder()
    single = gym.make(ENV_ID, **training_env_kwargs(**KW))
    policy = AgentPolicy(model, base=make_base(residual, single), action_repeat=repeat, history=history,
                         history_stride=stride, history_encoding=encoding)  # fmt: skip
    obs, _ = single.reset(seed=7)
    start, raw = True, []
    for _ in range(70):
        a, _ = policy.predict(obs, None, np.array([start]))
        obs, _, _, truncated, _ = single.step(a)
        raw.append(obs)
        start = truncated
        if truncated:
            obs, _ = single.reset()
    assert len(model.seen) == 70 // repeat
    for k, seen in enumerate(model.seen):
        np.testing.assert_allclose(seen[0], trained[k][0], rtol=0, atol=1e-6, err_msg=f"agent step {k}")
    # the terminal observation's stack ends with the episode's last observation
    dim = 8 + (residual != "none")
    np.testing.assert_allclose(terminal[-dim:][:8], raw[49], atol=1e-6)


def test_train_with_history_records_it_and_the_loaded_agent_uses_it(tmp_path):
    out = tmp_path / "ppo-h"
    argv = ["train", "--algo", "ppo", "--timesteps", "256", "--history", "3", "--threads", "1", *TINY]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    meta = json.loads((out / "agent.json").read_text())
    assert meta["history"] == 3 and meta["torch_threads"] == 1
    env = gym.make(ENV_ID, duration=0.01)
    policy = AgentPolicy.load(out, env, trust=True)  # its SB3 model (the zip this test wrote)
    assert policy.history == 3 and policy.model.observation_space.shape == (24,)
    obs, _ = env.reset(seed=0)
    for k in range(12):
        a, _ = policy.predict(obs, None, np.array([k == 0]))
        obs, *_ = env.step(a)
    with pytest.raises(SystemExit, match="--history must be at least 1"):
        main(["train", "--algo", "ppo", "--history", "0", *TINY, "--out", str(tmp_path / "bad")])


def test_residual_base_that_does_not_fit_the_plant():
    with pytest.raises(ValueError, match="residual base 'cascade' does not fit"):
        make_training_env(2, 0, residual="cascade", plant="linear", reference="sine", plant_variation="none")


def test_every_residual_base_builds_by_name_and_unknown_ones_are_refused():
    from agents.residual import RESIDUAL_BASES
    from controllers.cascade import CascadePolicy

    env = gym.make(ENV_ID, duration=0.01)
    assert make_base("none", env) is None
    built = {name: make_base(name, env) for name in RESIDUAL_BASES if name != "none"}
    assert isinstance(built["cascade-adaptive"], CascadePolicy) and built["cascade-adaptive"].adapt
    assert not built["cascade"].adapt
    with pytest.raises(ValueError, match="accepted: none, cascade, cascade-adaptive, pid"):
        make_base("mpc", env)


def test_action_repeat_must_divide_the_episode():
    with pytest.raises(ValueError, match="must divide"):
        make_training_env(2, 0, action_repeat=7, duration=0.05)


def test_hyperparameters_rl_zoo_format_and_unknown_keys(tmp_path):
    from stable_baselines3 import SAC

    for algo in ("sac", "td3", "ppo", "tqc"):
        hp = load_hyperparams(algo)
        assert hp["policy"] == "MlpPolicy" and "n_timesteps" in hp
    ours, kwargs = split_hyperparams(SAC, load_hyperparams("sac"))
    assert kwargs["policy_kwargs"] == {"net_arch": [128, 128]} and "n_timesteps" not in kwargs
    bad = tmp_path / "bad.yml"
    bad.write_text("MRDamperForceTracking-v0:\n  policy: MlpPolicy\n  learning_rat: 0.001\n")
    with pytest.raises(ValueError, match="learning_rat"):
        split_hyperparams(SAC, load_hyperparams("sac", bad))
    with pytest.raises(SystemExit, match="learning_rat"):
        main(["train", "--algo", "sac", "--config", str(bad), "--out", str(tmp_path / "x"), *TINY])
    wrong = tmp_path / "wrong.yml"
    wrong.write_text("Pendulum-v1:\n  policy: MlpPolicy\n")
    with pytest.raises(ValueError, match=ENV_ID):
        load_hyperparams("sac", wrong)


def test_unknown_algorithm_is_a_clear_error(capsys, tmp_path):
    with pytest.raises(SystemExit):
        main(["train", "--algo", "dqn2", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert "dqn2" in err and "sac" in err


def test_evaluate_takes_an_agent_folder(ppo_run, tmp_path):
    argv = ["evaluate", "--plants", "hammerstein", "--references", "reachable", "--excitations", "road"]
    argv += ["--seeds", "1", "--duration", "0.02", "--settle", "0.0", "--policies", "pid", "--no-plots", "--quiet"]
    assert main([*argv, "--agent", f"ppo={ppo_run}", "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "results.json").read_text())["results"]
    assert [r["policy"] for r in rows] == ["pid", "ppo"]


def test_importing_the_agents_package_does_not_import_torch():
    code = "import sys, agents.policy, agents.residual, agents.train; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_sweep_two_trials_on_journal_storage(tmp_path):
    """``mrdamper sweep`` on a journal file; its best trial is a YAML that ``mrdamper train --config`` takes."""
    out = tmp_path / "sweep"
    argv = ["sweep", "--algo", "ppo", "--trials", "2", "--timesteps", "256", *TINY, "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    assert (out / "sweep.journal").stat().st_size > 0
    hp = load_hyperparams("ppo", out / "best.yml")
    assert 1e-4 <= hp["learning_rate"] <= 2e-3 and "net_arch" in hp["policy_kwargs"]
    assert (
        main(
            ["sweep", "--algo", "ppo", "--trials", "1", "--timesteps", "256", *TINY, "--out", str(out), "--no-progress"]
        )
        == 0
    )
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    study = optuna.load_study(
        study_name="mrdamper-ppo", storage=JournalStorage(JournalFileBackend(str(out / "sweep.journal")))
    )
    assert len(study.trials) == 3  # the second worker continued the same study
    run = tmp_path / "from-best"
    assert (
        main(
            [
                "train",
                "--algo",
                "ppo",
                "--config",
                str(out / "best.yml"),
                "--timesteps",
                "256",
                *TINY,
                "--out",
                str(run),
                "--no-progress",
            ]
        )
        == 0
    )


def test_learning_curves_figure(ppo_run, tmp_path):
    from agents.curves import main as curves

    out = tmp_path / "curves.png"
    assert curves([str(ppo_run), "--out", str(out)]) == 0
    from agents.curves import reference_rmse

    refs = reference_rmse([ppo_run], ["cascade", "pid"])
    assert 0 < refs["cascade"] < refs["pid"]  # the lines are the controllers' RMSE on the same episodes
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from agents.curves import plot_curves

    labelled = plot_curves([f"first={ppo_run}", f"second={ppo_run}"], tmp_path / "two.png")  # two lines, not seeds
    assert labelled.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(SystemExit, match="learning curves"):
        curves([str(tmp_path), "--out", str(out)])


@pytest.mark.parametrize("version", mr_env.ENV_VERSIONS)
def test_shipped_agents_load_by_name_and_describe_their_training(version):
    from agents.folders import trained_env_id
    from agents.shipped import shipped_agents, shipped_folder
    from controllers.registry import make_policy, policy_entry
    from mrdamper.evaluate import default_policies

    names = shipped_agents(version)
    # the pure agent (its clone, and the clone fine-tuned on the reward: on its own mix, on one with perturbed rigs,
    # as mrdamper train's default recipe does, and with the nominal band in its input) and the residual one, 3
    # training seeds each
    groups = {"dagger", "residual-td3"} | (
        {"dagger-mg", "dagger-mm", "preview", "train-default", "band-road"} if version >= 1 else set()
    )
    recipes = {f"{g}{s}" for g in groups for s in ("", "-s1", "-s2")}
    if version == 0:
        assert recipes <= set(names)
    else:  # the newest version's agents are the same recipes retrained, and they make the default set
        assert names and set(names) <= recipes
        metas = {n: json.loads((shipped_folder(n) / "agent.json").read_text()) for n in names}
        opted_out = {n for n, m in metas.items() if m.get("default_set") is False}
        # the main job's time: of the fine-tuned families the first seed of dagger-mg only
        families = ("dagger-mm", "preview", "train-default", "band-road")
        mm_and_preview = {f"{g}{s}" for g in families for s in ("", "-s1", "-s2")}
        assert opted_out <= {"dagger-mg-s1", "dagger-mg-s2"} | mm_and_preview
        assert set(names) - opted_out == {p for p in default_policies() if p in recipes}
    env = gym.make(mr_env.env_id(version), duration=0.005)
    for name in names:
        meta = json.loads((shipped_folder(name, version) / "agent.json").read_text())
        assert trained_env_id(meta) == mr_env.env_id(version)
        if "gradient_finetune" in meta:  # a trained agent fine-tuned on the reward: by its own command, or the
            # whole recipe by mrdamper train (the clone, then the fine-tuning: one command)
            assert meta["command"].startswith(("python -m agents.gradient_finetune --init-from", "mrdamper train"))
            assert len(meta["gradient_finetune"]["log"]) == meta["gradient_finetune"]["rounds"] + 1
        else:
            trained = meta["timesteps"] > 0 or meta["pretraining"]["log"]  # RL steps, or DAgger rounds only
            assert meta["command"].startswith("mrdamper train") and trained
        assert meta["wall_time_s"] > 0
        assert meta["history_rate"] == "env" and meta["action_repeat"] in (1, 10)
        assert meta["wall_time_s"] <= 1800  # each shipped agent trains in 30 min on this 2-core CPU
        assert {"stable_baselines3", "torch"} <= set(meta["versions"])
        assert (shipped_folder(name, version) / "agent.zip").stat().st_size < 5_000_000  # small zips
        needs = policy_entry(name).env_kwargs  # a preview agent's env previews its offsets (from agent.json)
        assert bool(needs) == ("preview" in meta or "band_observation" in meta)
        assert "preview" not in meta or needs["preview"] == meta["preview"]["offsets"]
        here = gym.make(mr_env.env_id(version), duration=0.005, **(needs or {})) if needs else env
        policy = make_policy(name, here)
        obs, _ = here.reset(seed=0)
        a, _ = policy.predict(obs, None, np.array([True]))
        assert a.shape == (1,) and np.all(np.abs(a) <= 1.0)
    env.close()


def test_seed_statistics_over_an_evaluation(tmp_path, capsys):
    """python -m agents.seeds: mean ± sample std over a group's members per scenario, the ratio to the
    reference; a missing member or a file that is not an evaluation is a clear error."""
    from agents.seeds import main as seeds_main

    rows = []
    for scenario, ref, values in (("a/b", 2.0, (1.0, 2.0, 3.0)), ("c/d", 4.0, (4.0, 4.0, 10.0))):
        rows.append({"scenario": scenario, "policy": "cascade", "rmse": ref})
        rows += [{"scenario": scenario, "policy": f"sac-s{i}", "rmse": v} for i, v in enumerate(values)]
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"meta": {}, "results": rows}))
    out = tmp_path / "seeds.json"
    assert seeds_main([str(path), "--group", "sac=sac-s0,sac-s1,sac-s2", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| a/b | 2.0 | 2.0 ± 1.0 (3) | 1.00 |" in printed and "| c/d | 4.0 | 6.0 ± 3.5 (3) | 1.50 |" in printed
    table = json.loads(out.read_text())["table"]
    assert table[1]["sac"]["std"] == pytest.approx(12**0.5)
    assert seeds_main([str(path), "--group", "sac=sac-s1,sac-s2", "--also", "sac-s0"]) == 0
    assert "| a/b | 2.0 | 1.0 | 2.5 ± 0.7 (2) | 1.25 |" in capsys.readouterr().out  # a policy beside the reference
    with pytest.raises(SystemExit, match="no 'pid' row"):
        seeds_main([str(path), "--group", "sac=sac-s1", "--also", "pid"])
    # seeds evaluated in two runs of the same scenarios: the rows are joined; a policy in both is an error
    first = {"meta": {}, "results": [r for r in rows if r["policy"] != "sac-s2"]}
    second = {"meta": {}, "results": [r for r in rows if r["policy"] == "sac-s2"]}
    (tmp_path / "a.json").write_text(json.dumps(first))
    (tmp_path / "b.json").write_text(json.dumps(second))
    assert seeds_main([str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--group", "sac=sac-s0,sac-s1,sac-s2"]) == 0
    assert "| a/b | 2.0 | 2.0 ± 1.0 (3) | 1.00 |" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="also in"):
        seeds_main([str(tmp_path / "a.json"), str(tmp_path / "a.json"), "--group", "sac=sac-s0"])
    with pytest.raises(SystemExit, match="lacks sac-s9"):
        seeds_main([str(path), "--group", "sac=sac-s0,sac-s9"])
    path.write_text("[]")
    with pytest.raises(SystemExit, match="not a mrdamper evaluate results.json"):
        seeds_main([str(path), "--group", "sac=sac-s0"])


def test_bootstrap_intervals_over_training_and_evaluation_seeds(tmp_path, capsys):
    """--bootstrap: the mean over every episode of a group with a two-level percentile interval, paired with the
    reference on the same evaluation seeds; degenerate where nothing varies; clear errors."""
    from agents.seeds import bootstrap_interval
    from agents.seeds import main as seeds_main

    rng = np.random.default_rng(1)
    values = 10.0 + rng.normal(0, 1, (3, 10))
    ref = 20.0 + rng.normal(0, 1, 10)
    out = bootstrap_interval(values, ref, 4000)
    lo, hi = out["interval"]
    assert out["mean"] == pytest.approx(values.mean()) and lo < out["mean"] < hi and hi - lo < 3
    assert out["ratio_interval"][0] < out["ratio"] < out["ratio_interval"][1] < 1
    flat = bootstrap_interval(np.full((3, 4), 5.0), np.full(4, 10.0), 200)
    assert flat["interval"] == [5.0, 5.0] and flat["ratio_interval"] == [0.5, 0.5]
    wide = bootstrap_interval(np.array([[1.0] * 4, [9.0] * 4, [5.0] * 4]), np.full(4, 5.0), 4000)
    assert wide["interval"][1] - wide["interval"][0] > 2  # the spread over training seeds counts
    with pytest.raises(ValueError, match="training seeds, evaluation seeds"):
        bootstrap_interval(np.ones(3), np.ones(3))
    rows = [{"scenario": "a/b", "policy": "cascade", "rmse": 20.0, "rmse_per_seed": ref.tolist()}]
    rows += [{"scenario": "a/b", "policy": f"sac-s{i}", "rmse": 0.0, "rmse_per_seed": v.tolist()}
             for i, v in enumerate(values)]  # fmt: skip
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"meta": {}, "results": rows}))
    assert seeds_main([str(path), "--group", "sac=sac-s0,sac-s1,sac-s2", "--bootstrap", "1000"]) == 0
    assert f"| a/b | {ref.mean():.1f} | {values.mean():.1f} [" in capsys.readouterr().out
    del rows[1]["rmse_per_seed"]
    path.write_text(json.dumps({"meta": {}, "results": rows}))
    with pytest.raises(SystemExit, match="no 'rmse_per_seed'"):
        seeds_main([str(path), "--group", "sac=sac-s0,sac-s1,sac-s2", "--bootstrap", "1000"])


def test_geometric_means_weigh_every_episode_alike(tmp_path, capsys):
    """--geometric: the group's figure and its ratio are geometric means over the episodes; one hard episode moves
    an arithmetic mean far more; bad input is a clear error."""
    from agents.seeds import average, bootstrap_interval, paired_heading, paired_improvement
    from agents.seeds import main as seeds_main

    values = np.array([[1.0, 1.0, 1.0, 100.0], [1.0, 1.0, 1.0, 100.0]])
    ref = np.array([2.0, 2.0, 2.0, 2.0])
    arith = bootstrap_interval(values, ref, 500)
    geo = bootstrap_interval(values, ref, 500, geometric=True)
    assert arith["ratio"] == pytest.approx(103 / 4 / 2) and geo["ratio"] == pytest.approx(100**0.25 / 2)
    assert geo["mean_kind"] == "geometric" and geo["interval"][0] <= geo["mean"] <= geo["interval"][1]
    with pytest.raises(ValueError, match="positive values"):
        average(np.array([1.0, 0.0]), geometric=True)
    rows = [{"scenario": "a/b", "policy": p, "rmse": 1.0, "rmse_per_seed": v}
            for p, v in (("ft", [1.0, 4.0]), ("clone", [2.0, 2.0]))]  # fmt: skip
    paired = paired_improvement(rows, [("ft", "clone")], resamples=200, geometric=True)
    assert paired["geomean_ratio"] == pytest.approx(1.0) and paired["mean_kind"] == "geometric"
    assert paired_heading("ft") == "ft ÷ its start" and paired_heading("ft ÷ other") == "ft ÷ other"
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"meta": {}, "results": rows}))
    assert seeds_main([str(path), "--group", "ft=ft", "--reference", "clone", "--bootstrap", "200", "--geometric"]) == 0
    assert "| a/b | 2.0 | 2.0 [" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="--geometric needs"):
        seeds_main([str(path), "--group", "ft=ft", "--reference", "clone", "--geometric"])


def test_a_training_mix_splits_the_rows_and_seeds_them_as_single_envs():
    """--env-kwargs as a list: the rows are split among the configurations, in order; row i is seeded
    seed + i, so each row's first observation is a single env's of its configuration."""
    from agents.envs import ConcatVecEnv

    mix = [
        {"duration": 0.005},
        {"plant": "rig", "reference": "random_multisine", "excitation": "mixed", "duration": 0.005},
    ]
    env = make_training_env(5, 11, action_repeat=5, mix=mix)
    concat = env.venv
    assert isinstance(concat, ConcatVecEnv) and [v.num_envs for v in concat.venvs] == [3, 2] and env.num_envs == 5
    obs = env.reset()
    for i in range(5):
        single = gym.make(ENV_ID, **training_env_kwargs(**mix[0 if i < 3 else 1]))
        np.testing.assert_array_equal(obs[i], single.reset(seed=11 + i)[0])
    assert concat.get_attr("ts", [0, 4]) == [1e-4, 1e-4]
    for _ in range(2):  # through an episode end (50 env steps = 10 agent steps)
        for _ in range(10):
            obs, reward, dones, infos = env.step(np.zeros((5, 1), dtype=np.float32))
        assert dones.all() and all("terminal_observation" in info for info in infos)
    with pytest.raises(ValueError, match="needs n_envs >= 2"):
        make_training_env(1, 0, mix=mix)
    with pytest.raises(ValueError, match="residual base 'cascade' does not fit"):
        make_training_env(
            2, 0, residual="cascade", mix=[{}, {"plant": "linear", "reference": "sine", "plant_variation": "none"}]
        )


def test_train_on_a_mix_records_every_configuration(tmp_path):
    out = tmp_path / "ppo-mix"
    mix = '[{"excitation": "mixed"}, {"plant": "rig", "reference": "random_multisine"}]'
    argv = ["train", "--algo", "ppo", "--timesteps", "256", "--n-envs", "2", "--eval-freq", "256", "--eval-seeds", "1"]
    assert main([*argv, "--env-kwargs", mix, "--out", str(out), "--no-progress"]) == 0
    meta = json.loads((out / "agent.json").read_text())
    assert [c["plant"] for c in meta["env_kwargs"]] == ["hammerstein", "rig"]
    assert meta["env_kwargs"][0]["excitation"] == "mixed" and meta["evaluation_env_kwargs"]["plant"] == "hammerstein"
    for bad in ("[]", "[1]", '"sine"'):
        with pytest.raises(SystemExit):
            main([*argv, "--env-kwargs", bad, "--out", str(tmp_path / "bad")])


def _actions(policy, seed=3, steps=200):
    venv = gym.make_vec(ENV_ID, num_envs=3, duration=0.05)
    obs, _ = venv.reset(seed=seed)
    start, out = np.ones(3, bool), []
    for _ in range(steps):
        a, _ = policy.predict(obs, None, start)
        start[:] = False
        obs, *_ = venv.step(a)
        out.append(a)
    venv.close()
    return np.concatenate(out)


@pytest.mark.parametrize("name", __import__("agents.shipped").shipped.shipped_agents(0))
def test_actor_file_gives_the_zips_actions(name, tmp_path):
    """Every shipped agent: the deterministic actions without pickle (agent.json, actor.npz) are bitwise those of
    the pickle path (agent.zip, vecnormalize.pkl, loaded with trust=True)."""
    import shutil

    from agents.folders import ACTOR_FILE, PickleTrustWarning
    from agents.shipped import TRAINED

    assert (TRAINED / "v0" / name / ACTOR_FILE).is_file()  # shipped beside the zip
    bare = tmp_path / name
    shutil.copytree(TRAINED / "v0" / name, bare)
    (bare / ACTOR_FILE).unlink()
    env = gym.make_vec(V0, num_envs=3, duration=0.05)
    with pytest.warns(PickleTrustWarning, match="runs the code"):
        slow = AgentPolicy.load(bare, env, trust=True)
    fast = AgentPolicy.load(TRAINED / "v0" / name, env)
    assert np.array_equal(_actions(fast), _actions(slow))  # bitwise: the same float32 products
    # the zip's model is there on demand with trust=True (e.g. the stochastic actions), loaded at its first use
    trusted = AgentPolicy.load(TRAINED / "v0" / name, env, trust=True)
    with pytest.warns(PickleTrustWarning):
        assert type(trusted.model.policy).__name__ == type(slow.model.policy).__name__


def test_actor_file_loads_without_torch():
    code = (
        "import sys, gymnasium as gym, mr_env; from agents.policy import AgentPolicy; "
        "from agents.shipped import TRAINED; "
        "p = AgentPolicy.load(TRAINED / 'v0' / 'dagger', gym.make('MRDamperForceTracking-v0', duration=0.005)); "
        "o, _ = p.predict(__import__('numpy').zeros(8, 'float32'), None, True); print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_actor_file_of_another_zip_is_ignored_and_a_corrupt_one_refused(tmp_path):
    import shutil

    from agents.folders import ACTOR_FILE
    from agents.ship import main as ship_main
    from agents.shipped import TRAINED

    env = gym.make_vec(V0, num_envs=3, duration=0.05)
    other = tmp_path / "other"
    shutil.copytree(TRAINED / "v0" / "dagger", other)
    for name in ("agent.zip", "vecnormalize.pkl"):  # dagger-s1's agent beside dagger's actor file
        shutil.copyfile(TRAINED / "v0" / "dagger-s1" / name, other / name)
    with pytest.raises(ValueError, match="written for another agent.zip than the folder's: refused"):
        AgentPolicy.load(other, env)
    with pytest.warns(UserWarning, match="written for another agent.zip"):
        policy = AgentPolicy.load(other, env, trust=True)  # the zip instead
    expected = _actions(AgentPolicy.load(TRAINED / "v0" / "dagger-s1", env))
    assert np.array_equal(_actions(policy), expected)
    assert ship_main(["--actor-files", str(other), "--trust-pickle"]) == 0  # rewritten from its own zip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.array_equal(_actions(AgentPolicy.load(other, env)), expected)
    (other / ACTOR_FILE).write_bytes(b"not an npz")
    with pytest.raises(ValueError, match=r"actor.npz is not an actor file .*delete it"):
        AgentPolicy.load(other, env)
    with pytest.raises(SystemExit):
        ship_main(["--actor-files", str(tmp_path / "missing"), "--trust-pickle"])


def test_agents_run_only_on_the_env_version_they_were_trained_on():
    from agents.shipped import shipped_folder

    v0_agent = shipped_folder("dagger", 0)
    AgentPolicy.load(v0_agent, gym.make(mr_env.env_id(0), duration=0.005))  # loads for v0
    v1 = gym.make_vec(mr_env.ENV_ID, num_envs=2, duration=0.005)
    with pytest.raises(ValueError, match=r"trained on MRDamperForceTracking-v0 and cannot run on .*-v1"):
        AgentPolicy.load(v0_agent, v1)
    with pytest.raises(ValueError, match="no shipped agent 'nope' trained on MRDamperForceTracking-v0"):
        shipped_folder("nope", 0)
    # a name runs as its copy trained on the env's version
    v0 = gym.make_vec(mr_env.env_id(0), num_envs=2, duration=0.005)
    from controllers.registry import make_policy

    assert make_policy("dagger", v0).metadata.get("env_id", mr_env.env_id(0)) == mr_env.env_id(0)


def test_paired_improvement_of_agents_over_their_starts(tmp_path, capsys):
    """--paired: per scenario the agents' mean over their starts', the geometric mean over scenarios, with
    intervals that cover the truth and exclude 1 only where the improvement is real; clear errors."""
    from agents.seeds import main as seeds_main
    from agents.seeds import paired_improvement

    rng = np.random.default_rng(2)
    rows = []
    for scenario, gain in (("a/x", 0.7), ("a/y", 0.9), ("b/x", 0.8)):
        base = 10.0 + rng.normal(0, 0.5, (3, 10))
        for i in range(3):
            start = base[i] * (1 + 0.1 * i)  # training seeds differ
            rows.append({"scenario": scenario, "policy": f"clone-s{i}", "rmse_per_seed": start.tolist()})
            tuned = start * gain * (1 + rng.normal(0, 0.02, 10))
            rows.append({"scenario": scenario, "policy": f"ft-s{i}", "rmse_per_seed": tuned.tolist()})
    pairs = [(f"ft-s{i}", f"clone-s{i}") for i in range(3)]
    out = paired_improvement(rows, pairs, resamples=2000)
    truth = (0.7 * 0.9 * 0.8) ** (1 / 3)
    lo, hi = out["geomean_interval"]
    assert lo < truth < hi < 1 and out["geomean_ratio"] == pytest.approx(truth, rel=0.02)
    assert out["scenarios"]["a/x"]["ratio"] == pytest.approx(0.7, rel=0.03)
    same = paired_improvement(rows, [(f"clone-s{i}", f"clone-s{i}") for i in range(3)], resamples=500)
    assert same["geomean_ratio"] == 1.0 and same["geomean_interval"] == [1.0, 1.0]
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"meta": {}, "results": rows}))
    assert seeds_main([str(path), "--paired", "ft=ft-s0:clone-s0,ft-s1:clone-s1,ft-s2:clone-s2",
                       "--bootstrap", "1000", "--json", str(tmp_path / "p.json")]) == 0  # fmt: skip
    assert "| geometric mean | " in capsys.readouterr().out
    assert json.loads((tmp_path / "p.json").read_text())["paired"]["ft"]["training_seeds"] == 3
    with pytest.raises(SystemExit, match="no rows of ft-s9"):
        seeds_main([str(path), "--paired", "ft=ft-s9:clone-s0"])
    with pytest.raises(SystemExit):
        seeds_main([str(path), "--paired", "ft=ft-s0"])
    assert "AGENT:START" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="--group NAME"):
        seeds_main([str(path)])
