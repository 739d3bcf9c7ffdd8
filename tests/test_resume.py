"""Training that survives: checkpoints written atomically, ``--resume`` from the newest complete one, a real
``mrdamper train`` subprocess killed with SIGKILL (SAC, PPO) or stopped with SIGTERM, and what the errors say."""

from __future__ import annotations

import json
import random
import re
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from agents import checkpoint as ck
from mrdamper.cli import main

ROOT = Path(__file__).resolve().parent.parent
#: tiny runs: 2 rows of 0.05 s episodes, small networks, the periodic evaluation only at step 0
TINY = ["--n-envs", "2", "--env-kwargs", '{"duration": 0.05}', "--eval-freq", "1000000", "--eval-seeds", "4"]
TINY += ["--threads", "1", "--no-progress"]
CONFIGS = {
    "sac": """MRDamperForceTracking-v0:
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-3
  buffer_size: 20000
  batch_size: 64
  learning_starts: 200
  gamma: 0.9
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[32, 32])"
""",
    "ppo": """MRDamperForceTracking-v0:
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 128
  batch_size: 64
  n_epochs: 4
  learning_rate: !!float 1e-3
  gamma: 0.9
  gae_lambda: 0.9
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[32, 32], log_std_init=-1.0)"
""",
}
#: (agent steps in all, between checkpoints): PPO's rollout is 128 x 2 rows = 256 steps
STEPS, FREQ = 1024, 256


def _argv(tmp: Path, algo: str, seed: int, out: Path, timesteps: int = STEPS) -> list[str]:
    config = tmp / f"{algo}.yml"
    config.write_text(CONFIGS[algo])
    return ["train", "--algo", algo, "--config", str(config), "--timesteps", str(timesteps), "--seed", str(seed),
            "--checkpoint-freq", str(FREQ), "--keep-checkpoints", "0", *TINY, "--out", str(out)]  # fmt: skip


def _popen(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "mrdamper", *argv], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _final_rmse(log: str) -> float:
    """The final evaluation's RMSE (N) that ``mrdamper train`` prints."""
    found = re.search(r"evaluation RMSE (\S+) N", log)
    assert found, log
    return float(found.group(1))


def _run(argv: list[str]) -> float:
    proc = _popen(argv)
    log = proc.communicate(timeout=600)[0]
    assert proc.returncode == 0, log
    return _final_rmse(log)


def _complete_steps(out: Path) -> list[int]:
    root = out / ck.CHECKPOINTS
    return sorted(ck.step_of(p) for p in root.glob(f"{ck.PREFIX}*") if ck.incomplete(p) is None)


def _wait_for(condition, proc: subprocess.Popen, what: str, timeout: float = 300.0) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"the run ended before {what}:\n{proc.communicate()[0]}")
        if time.monotonic() > end:
            proc.kill()
            pytest.fail(f"no {what} after {timeout} s")
        time.sleep(0.02)


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_sigkill_mid_run_then_resume(algo: str, tmp_path: Path):
    """SIGKILL at a random point after a random checkpoint, then ``--resume``: the run ends at the requested
    count, resumed from the newest checkpoint (at most one interval lost), and its final evaluation differs from
    the uninterrupted run of its seed by no more than the uninterrupted runs of seeds 0-2 differ among
    themselves."""
    rng = random.Random()
    target = rng.choice(range(FREQ, STEPS - 2 * FREQ + 1, FREQ))  # the checkpoint to wait for
    killed = tmp_path / "killed"
    proc = _popen(_argv(tmp_path, algo, 0, killed))
    with ThreadPoolExecutor(2) as pool:  # the uninterrupted runs beside it
        runs = [pool.submit(_run, _argv(tmp_path, algo, seed, tmp_path / f"seed{seed}")) for seed in range(3)]
        _wait_for(lambda: target in _complete_steps(killed), proc, f"a checkpoint at {target} steps")
        # a random point within the next interval: the two intervals left take PPO about a second here (with one
        # BLAS thread per run), so a longer wait can find the run already ended
        time.sleep(rng.uniform(0.0, 0.25))
        proc.kill()  # SIGKILL
        proc.communicate(timeout=60)
        at_kill = _complete_steps(killed)
        assert not (killed / "agent.zip").exists(), "the run ended before the kill"
        resumed = _run([*_argv(tmp_path, algo, 0, killed), "--resume", "--trust-pickle"])
        uninterrupted = [r.result() for r in runs]
    meta = json.loads((killed / "agent.json").read_text())
    assert meta["timesteps"] == STEPS
    # the checkpoints fall on every FREQ steps and the resume started from the newest: at most FREQ steps lost
    assert all(n % FREQ == 0 for n in at_kill) and at_kill[-1] >= target
    assert meta["resumed_at_steps"] == [at_kill[-1]]
    spread = max(uninterrupted) - min(uninterrupted)
    print(f"{algo}: killed after {at_kill[-1]} steps; final RMSE resumed {resumed} N, uninterrupted {uninterrupted}")
    assert abs(resumed - uninterrupted[0]) <= spread


@pytest.mark.slow
def test_sigterm_writes_a_final_checkpoint(tmp_path: Path):
    """SIGTERM: the run stops at its next step, writes a checkpoint there and exits with 128 + 15; a resume
    continues from that checkpoint to the requested total."""
    out = tmp_path / "run"
    proc = _popen(_argv(tmp_path, "sac", 0, out, timesteps=100_000))
    _wait_for(lambda: FREQ in _complete_steps(out), proc, f"a checkpoint at {FREQ} steps")
    proc.send_signal(signal.SIGTERM)
    log = proc.communicate(timeout=120)[0]
    assert proc.returncode == 128 + signal.SIGTERM, log
    stopped = re.search(
        r"stopped by SIGTERM at (\d+) steps; wrote (\S+) \(continue with --resume --trust-pickle\)", log
    )
    assert stopped, log
    steps, folder = int(stopped.group(1)), Path(stopped.group(2))
    assert steps > FREQ and folder == out / ck.CHECKPOINTS / f"{ck.PREFIX}{steps:010d}"
    assert ck.incomplete(folder) is None and (folder / ck.REPLAY_FILE).is_file()
    assert ck.latest_checkpoint(out) == folder and not (out / "agent.zip").exists()
    _run([*_argv(tmp_path, "sac", 0, out, timesteps=steps + 64), "--resume", "--trust-pickle"])
    meta = json.loads((out / "agent.json").read_text())
    assert meta["timesteps"] == steps + 64 and meta["resumed_at_steps"] == [steps]


# ---- fast: the checkpoint files, the errors ------------------------------------------------------
@pytest.fixture(scope="module")
def sac_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("sac")
    out = tmp / "run"
    assert main(_argv(tmp, "sac", 0, out, timesteps=512)) == 0
    return out


def test_a_run_leaves_complete_checkpoints(sac_run: Path):
    assert _complete_steps(sac_run) == [256, 512]  # --keep-checkpoints 0: every one kept
    folder = ck.latest_checkpoint(sac_run)
    names = {p.name for p in folder.iterdir()}
    assert {"agent.zip", "agent.json", "vecnormalize.pkl", "replay_buffer.pkl", "rng.pkl", "evaluations.csv"} <= names
    state = ck.read_state(folder)
    assert state["timesteps"] == 512 and state["evaluation_next"] == 1_000_000
    assert json.loads((folder / "agent.json").read_text())["timesteps"] == 512
    from stable_baselines3.common.save_util import load_from_pkl

    buffer = load_from_pkl(folder / "replay_buffer.pkl")
    assert buffer.pos == 512 // 2 and not buffer.full  # every transition of the 2 rows up to the checkpoint
    assert buffer.observations[buffer.pos - 1].any() and not buffer.observations[buffer.pos :].any()


def test_a_run_without_checkpoints_resumes_from_its_agent_zip(sac_run: Path, tmp_path: Path, capfd):
    """A run folder of an older mrdamper train (agent.zip, no checkpoints/): resumed from it, with a note."""
    import shutil

    out = tmp_path / "old"
    shutil.copytree(sac_run, out, ignore=shutil.ignore_patterns("checkpoints"))
    assert main([*_argv(tmp_path, "sac", 0, out, timesteps=640), "--resume", "--trust-pickle"]) == 0
    assert "no checkpoint of this mrdamper train): no replay buffer" in capfd.readouterr().err
    meta = json.loads((out / "agent.json").read_text())
    assert meta["timesteps"] == 640 and meta["resumed_at_steps"] == [512]


def test_a_failed_write_leaves_the_latest_checkpoint(sac_run: Path, monkeypatch: pytest.MonkeyPatch):
    """A write that fails half-way (as a kill mid-write would stop it) leaves no step folder; the newest complete
    checkpoint stays the latest, and a folder left by a killed writer is ignored and named in the error."""
    from stable_baselines3 import SAC

    model = SAC.load(ck.latest_checkpoint(sac_run) / "agent.zip", device="cpu")
    model.num_timesteps = 768
    before = ck.latest_checkpoint(sac_run)

    def broken(path):
        Path(path).write_bytes(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(model, "save_replay_buffer", broken)
    model.replay_buffer = type("B", (), {"size": lambda self: 1})()
    with pytest.raises(OSError, match="disk full"):
        ck.write_checkpoint(sac_run, model, None, {}, [], {})
    assert ck.latest_checkpoint(sac_run) == before and not list((sac_run / "checkpoints").glob(".partial-*"))
    left = sac_run / "checkpoints" / ".partial-step-0000001024-999"
    left.mkdir()
    assert ck.latest_checkpoint(sac_run) == before
    assert "left by a kill mid-write; ignored" in ck.describe(sac_run)
    left.rmdir()


def test_only_the_newest_checkpoints_are_kept(sac_run: Path, tmp_path: Path):
    import shutil

    from stable_baselines3 import SAC

    out = tmp_path / "copy"
    shutil.copytree(sac_run / "checkpoints", out / "checkpoints")
    model = SAC.load(ck.latest_checkpoint(out) / "agent.zip", device="cpu")
    for steps in (768, 1024):
        model.num_timesteps = steps
        ck.write_checkpoint(out, model, None, {"algo": "sac"}, [], {}, keep=2)
    assert _complete_steps(out) == [768, 1024]
    assert ck.write_checkpoint(out, model, None, {}, [], {}) == ck.latest_checkpoint(out)  # the same step: kept


def test_incomplete_checkpoints_are_skipped_and_described(tmp_path: Path, sac_run: Path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(sac_run / "checkpoints", out / "checkpoints")
    newest = out / "checkpoints" / "step-0000000512"
    (newest / "replay_buffer.pkl").write_bytes(b"truncated")
    assert ck.latest_checkpoint(out).name == "step-0000000256"
    assert "step-0000000512 (incomplete: replay_buffer.pkl has 9 bytes, state.json says" in ck.describe(out)
    (newest / "state.json").unlink()
    assert "step-0000000512 (incomplete: no readable state.json" in ck.describe(out)


def test_resume_errors_say_what_they_found(tmp_path: Path):
    argv = _argv(tmp_path, "sac", 0, tmp_path / "none", timesteps=512)
    with pytest.raises(SystemExit, match=r"nothing to resume in .*none does not exist"):
        main([*argv, "--resume", "--trust-pickle"])
    legacy = tmp_path / "legacy"  # what an older mrdamper train left when killed
    (legacy / "checkpoints").mkdir(parents=True)
    for n in (5000, 10000):
        (legacy / "checkpoints" / f"agent_{n}_steps.zip").write_bytes(b"zip")
    with pytest.raises(SystemExit, match=r"2 model-only snapshot\(s\) in checkpoints/ \(agent_5000_steps.zip"):
        main([*_argv(tmp_path, "sac", 0, legacy, timesteps=512), "--resume", "--trust-pickle"])
    (legacy / "checkpoints" / ".partial-step-0000000256-1").mkdir()
    with pytest.raises(SystemExit, match=r"partial-step-0000000256-1 \(left by a kill mid-write; ignored\)"):
        main([*_argv(tmp_path, "sac", 0, legacy, timesteps=512), "--resume", "--trust-pickle"])


def test_bad_checkpoint_settings_are_refused(tmp_path: Path):
    with pytest.raises(SystemExit, match="--checkpoint-freq must be at least 1"):
        main([*_argv(tmp_path, "sac", 0, tmp_path / "x"), "--checkpoint-freq", "0"])
    with pytest.raises(SystemExit, match="--keep-checkpoints must be at least 0"):
        main([*_argv(tmp_path, "sac", 0, tmp_path / "x"), "--keep-checkpoints", "-1"])


def test_rng_states_round_trip():
    import numpy as np
    import torch
    from gymnasium.spaces import Box

    model = type("M", (), {"action_space": Box(-1, 1, (1,))})()
    model.action_space.seed(3)
    states = ck.rng_states(model)
    first = (random.random(), np.random.rand(), torch.rand(1).item(), model.action_space.sample()[0])  # noqa: NPY002
    ck.restore_rng_states(states, model)
    again = (random.random(), np.random.rand(), torch.rand(1).item(), model.action_space.sample()[0])  # noqa: NPY002
    assert again == first
    assert ck.resume_seed(0, 512) == ck.resume_seed(0, 512) != ck.resume_seed(0, 768)


def test_graceful_stop_takes_the_first_signal_and_not_the_second():
    # a process with Python's own SIGINT handler (a shell's background job starts with SIGINT ignored)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with ck.GracefulStop() as stop:
            signal.raise_signal(signal.SIGINT)
            assert stop.signum == signal.SIGINT
            with pytest.raises(KeyboardInterrupt):
                signal.raise_signal(signal.SIGINT)  # the second one acts at once
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)
