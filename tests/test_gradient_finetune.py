"""The reward's action gradient through the identified model, and the fine-tuning that follows it.

- ``ModelJacobian.reward_gradient`` is the derivative of the return: it matches finite differences of the model's
  own forces (the test fails for a wrong lag convention, a wrong G(s) alignment or a sign error).
- ``agents.gradient_finetune`` writes an agent folder that loads and acts as its actor; bad recipes, a residual
  agent and an untrusted zip are clear errors.
"""

import json

import gymnasium as gym
import numpy as np
import pytest

import mr_env
from agents.action_gradient import ModelJacobian
from agents.actor import read_actor_layers
from agents.gradient_finetune import VALIDATION_SEED, Finetuner, GradientConfig, TorchActor, main
from agents.policy import AgentPolicy
from agents.shipped import shipped_folder
from controllers.registry import make_policy
from mr_env.rollout import episode_metrics, run_policy

pytest.importorskip("torch")


def _episode(T=300, n=2, seed=0):
    J = ModelJacobian(1e-4)
    t = np.arange(1, T + 1) * 1e-4
    x = 0.01 * np.sin(2 * np.pi * 5 * t)[:, None] * np.ones((1, n))
    v = 0.01 * 2 * np.pi * 5 * np.cos(2 * np.pi * 5 * t)[:, None] * np.ones((1, n))
    rng = np.random.default_rng(seed)
    return J, J.memory(x, v), 0.5 * (rng.uniform(-0.9, 0.9, (T, n)) + 1.0), rng.normal(0.0, 300.0, (T, n))


def test_reward_gradient_matches_finite_differences():
    J, coef, current, ref = _episode()

    def ret(i):
        return -np.sum(((ref - J.forces(coef, i)) / 3000.0) ** 2)

    g = J.reward_gradient(coef, current, ref - J.forces(coef, current), 3000.0)
    eps = 1e-4
    for k, row in [(0, 0), (40, 1), (150, 0), (299, 1)]:
        up, down = current.copy(), current.copy()
        up[k, row] += 0.5 * eps  # a = 2 i / I_max - 1: da = eps is di = eps / 2
        down[k, row] -= 0.5 * eps
        fd = (ret(up) - ret(down)) / (2 * eps)  # central: exact for the quadratic in c up to rounding
        assert g[k, row] == pytest.approx(fd, rel=1e-5)
    assert np.abs(g[-1]).max() < 1e-3 * np.abs(g).max()  # the last action barely reaches a force in the episode


def test_the_jacobian_needs_the_gated_model():
    with pytest.raises(ValueError, match="gated forward model"):
        ModelJacobian(1e-4, "forward-elman")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"normalize": "l2"}, "normalize must be one of"),
        ({"rounds": 0}, "rounds must be"),
        ({"eta": -0.1}, "eta must be"),
        ({"duration": float("nan")}, "duration must be"),
    ],
)
def test_bad_recipes_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GradientConfig(**kwargs)


def test_eta_decays_linearly():
    cfg = GradientConfig(rounds=5, eta=0.05, eta_final=0.01)
    assert [round(cfg.eta_at(r), 6) for r in range(5)] == [0.05, 0.04, 0.03, 0.02, 0.01]


def test_untrusted_zips_are_refused(tmp_path):
    with pytest.raises(ValueError, match="pickle"):
        Finetuner(shipped_folder("dagger"), GradientConfig()).run(tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_residual_agents_step_is_its_share_of_the_env_actions_gradient():
    """residual-td3 (a correction of 0.1 per unit on the cascade, held 10 samples): the step direction of each of
    its decisions is the sum over the samples it holds of 0.1 × the env action's gradient, zero where the
    composition clips the current; its rollout records one input per decision."""
    tuner = Finetuner(shipped_folder("residual-td3"), GradientConfig(duration=0.02, rows=2, normalize="global"),
                      trust=True)  # fmt: skip
    assert tuner.residual and tuner.action_scale == 0.1 and tuner.repeat == 10
    run = tuner.rollout(tuner.env_kwargs[0], 2, seed=0, record=True)
    assert run["current"].shape == (200, 2) and run["obs"].shape[:2] == run["action"].shape == (20, 2)
    g_env = tuner.jacobian.reward_gradient(
        tuner.jacobian.memory(run["x1"], run["v1"]), run["current"], run["error"], tuner.force_scale
    )
    inside = (run["current"] > 0) & (run["current"] < tuner.jacobian.current_max)
    expected = (0.1 * g_env * inside).reshape(20, 10, 2).sum(axis=1)
    np.testing.assert_allclose(tuner.gradient(run), expected, rtol=1e-12, atol=0)
    clipped = dict(run, current=np.zeros_like(run["current"]))  # every sample at 0 A: nothing to move
    assert not tuner.gradient(clipped).any()
    odd = {k: (v[:195] if getattr(v, "ndim", 0) == 2 and v.shape[0] == 200 else v) for k, v in run.items()}
    with pytest.raises(ValueError, match="whole number of 10-sample decisions"):
        tuner.gradient(odd)


def test_the_torch_actor_round_trips_the_layers():
    steps = read_actor_layers(shipped_folder("dagger"))[0]
    back = TorchActor(steps).steps()
    assert [k for k, _ in back] == [k for k, _ in steps]
    for (_, a), (_, b) in zip(steps, back, strict=True):
        if a is not None:
            np.testing.assert_array_equal(a[0], b[0])
            np.testing.assert_array_equal(a[1], b[1])


def test_row_rms_scales_every_episode_to_unit_rms():
    tuner = Finetuner(shipped_folder("dagger"), GradientConfig(duration=0.02, rows=2), trust=True)
    run = tuner.rollout(tuner.env_kwargs[2], 2, seed=0, record=True)
    assert run["obs"].shape[:2] == run["action"].shape == run["current"].shape == (200, 2)
    g = tuner.gradient(run)
    np.testing.assert_allclose(np.sqrt(np.mean(g**2, axis=0)), 1.0)


def test_the_written_folder_acts_as_its_actor(tmp_path):
    tuner = Finetuner(shipped_folder("dagger"), GradientConfig(duration=0.02), trust=True)
    tuner.write(tmp_path / "out", [{"round": 0, "samples": 0, "rmse": 1.0, "return": -1.0}], 0, 0.0, "test")
    meta = json.loads((tmp_path / "out" / "agent.json").read_text())
    assert meta["gradient_finetune"]["best_round"] == 0 and meta["init_from"].endswith("dagger")
    venv = gym.make_vec(mr_env.ENV_ID, num_envs=2, duration=0.02, reference="reachable", excitation="road")
    acts = [run_policy(venv, AgentPolicy.load(f, venv)).current for f in (shipped_folder("dagger"), tmp_path / "out")]
    np.testing.assert_array_equal(acts[0], acts[1])  # the same weights: the same actions, bit for bit


def test_another_mix_replaces_the_agents_own_and_is_recorded(tmp_path):
    from agents.envs import TRAINING_MIXES

    mix = TRAINING_MIXES["model-mismatch"]
    tuner = Finetuner(shipped_folder("dagger"), GradientConfig(env_kwargs=mix), trust=True)
    assert len(tuner.env_kwargs) == len(mix)
    perturbed = [kw for kw in tuner.env_kwargs if kw.get("plant_kwargs", {}).get("perturbation")]
    assert perturbed and all(kw["plant"] == "rig" for kw in perturbed)
    own = json.loads((shipped_folder("dagger") / "agent.json").read_text())["env_kwargs"]
    assert all(kw["duration"] == own[0]["duration"] for kw in tuner.env_kwargs)  # the agent's episode length
    assert all(kw["plant_variation"] == "random" for kw in tuner.env_kwargs)  # over the training defaults
    tuner.write(tmp_path / "out", [{"round": 0, "samples": 0, "rmse": 1.0, "return": -1.0}], 0, 0.0, "test")
    meta = json.loads((tmp_path / "out" / "agent.json").read_text())
    assert meta["env_kwargs"] == tuner.env_kwargs and meta["gradient_finetune"]["env_kwargs"] == mix
    assert GradientConfig().mix(own) == own  # without it: the agent's own mix, unchanged
    # an agent whose input has the band entries keeps them in the mix it is given (and its episode length)
    banded = [{**kw, "band_observation": "nominal"} for kw in own]
    road = GradientConfig(env_kwargs=TRAINING_MIXES["coverage-road"]).mix(banded)
    assert all(kw["band_observation"] == "nominal" and kw["duration"] == own[0]["duration"] for kw in road)
    sine = [kw for kw in road if kw["reference"] == "sine"]
    assert sine and all(kw["excitation_kwargs"] == {"weights": [1, 1, 1, 1, 4]} for kw in sine)


def test_the_command_line_checks_its_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["--init-from", "dagger"])  # no --out
    assert "--init-from and --out are required" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--report", str(shipped_folder("dagger"))])  # not a gradient fine-tuning run
    assert "not a gradient fine-tuning run" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--init-from", "dagger", "--out", "x", "--env-kwargs", "no-such-mix"])
    assert "must be a mix name (coverage" in capsys.readouterr().err


@pytest.mark.slow
def test_one_round_runs_end_to_end_and_reports(tmp_path, capsys):
    out = tmp_path / "mg"
    main(["--init-from", "dagger", "--out", str(out), "--rounds", "1", "--rows", "1", "--validation-rows", "1",
          "--duration", "0.12", "--trust-pickle", "--no-progress"])  # fmt: skip
    rows = (out / "evaluations.csv").read_text().splitlines()
    assert rows[0] == "timesteps,rmse,return" and len(rows) == 3
    assert "best round" in capsys.readouterr().out
    main(["--report", f"one round={out}", "--json", str(tmp_path / "curves.json")])
    data = json.loads((tmp_path / "curves.json").read_text())
    assert data["runs"][0]["rounds"] == [0, 1] and set(data["references"]) == {"cascade", "pid", "oracle"}
    assert data["runs"][0]["start_wall_time_s"] is None  # a shipped start: its time is its own recipe's
    assert "tuning (min)" in capsys.readouterr().out
    # the cascade's line is the cascade run as mrdamper evaluate runs it (its ESO state threaded through predict)
    logs = []
    for j, kwargs in enumerate(data["validation"]["env_kwargs"]):
        venv = gym.make_vec(mr_env.ENV_ID, num_envs=1, **{**kwargs, "duration": 0.12})
        episode = run_policy(venv, make_policy("cascade", venv), seed=VALIDATION_SEED + j)
        logs.append(np.log(episode_metrics(episode, 0.1, venv.current_max)[0]["rmse"]))
    assert data["references"]["cascade"] == pytest.approx(float(np.exp(np.mean(logs))), rel=0.05)


def test_the_report_adds_the_start_s_own_training_time(tmp_path):
    """A start that is a run folder (mrdamper train's OUT/clone) counts in the total, and so does a start whose folder
    is gone with its time in the fine-tuned agent's record; a shipped agent, a folder without a recorded time does
    not."""
    from agents.gradient_finetune import _start_wall_time
    from agents.shipped import shipped_folder

    clone = tmp_path / "clone"
    clone.mkdir()
    (clone / "agent.json").write_text(json.dumps({"wall_time_s": 291.5}))
    assert _start_wall_time(str(clone)) == 291.5
    (clone / "agent.json").write_text(json.dumps({"algo": "td3"}))
    assert _start_wall_time(str(clone)) is None
    assert _start_wall_time(str(tmp_path / "gone")) is None and _start_wall_time(None) is None
    assert _start_wall_time(str(tmp_path / "gone"), 479.4) == 479.4  # shipped without its clone: its own record
    assert _start_wall_time(str(shipped_folder("dagger"))) is None
    assert _start_wall_time(str(shipped_folder("dagger")), 479.4) is None
