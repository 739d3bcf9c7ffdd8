"""Checkpoints that a killed ``mrdamper train`` resumes from, written so that a kill never corrupts the latest.

A checkpoint is a folder ``<out>/checkpoints/step-<N>/`` (N: the agent steps done) holding everything the run needs
to go on as if it had not stopped:

* ``agent.zip`` (the model, its optimisers and step counters), ``agent.json`` (the run's settings: the folder is
  also an agent folder that :meth:`agents.policy.AgentPolicy.load` and ``mrdamper evaluate --agent`` take),
* ``vecnormalize.pkl`` (VecNormalize's statistics) where the run normalises,
* ``replay_buffer.pkl`` for an off-policy algorithm (SB3's ``save_replay_buffer``: all ``buffer_size`` rows, the
  unfilled ones too; none while it is empty),
* ``rng.pkl``: the random generators' states (Python's ``random``, NumPy's global one, torch's, the action space's),
* ``evaluations.csv``: the periodic evaluation's rows up to N, and ``state.json``: the position of the next
  evaluation, the wall time so far and the size of every file above (written last).

It is written into a temporary folder (``.partial-step-<N>-<pid>``) renamed into place with :func:`os.replace`, so
``step-<N>`` exists only once complete; a kill mid-write leaves a ``.partial-*`` folder that the resume ignores and
the next checkpoint removes. :func:`latest_checkpoint` finds the newest complete one; its error says what the
folder holds instead. The episodes in flight are not saved: a resumed run restarts its episodes, its env seeded
from the run's seed and the step count (:func:`resume_seed`), so it neither replays the run's first episodes nor
differs from one resume of the same checkpoint to the next.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import pickle
import shutil
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.folders import META_FILE, MODEL_FILE, STATS_FILE

CHECKPOINTS = "checkpoints"
PREFIX = "step-"
PARTIAL = ".partial-"
STATE_FILE, REPLAY_FILE, RNG_FILE, EVALUATIONS_FILE = "state.json", "replay_buffer.pkl", "rng.pkl", "evaluations.csv"
FORMAT = 1
#: the columns of ``evaluations.csv``
EVALUATION_COLUMNS = ("timesteps", "rmse", "return")
#: attributes of a model kept out of its zip (TD3+BC's demonstrations)
EXCLUDE = ("demo_x", "demo_y")


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) to write; it replaces ``path`` at once on success
    (:func:`os.replace`) and is removed on failure, so ``path`` is always either the old file or the new one."""
    path = Path(path)
    tmp = path.with_name(f"{PARTIAL}{path.stem}-{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_evaluations(path: str | Path, rows: Sequence[dict[str, float]]) -> None:
    """The periodic evaluation's rows as ``evaluations.csv`` (written atomically)."""
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(EVALUATION_COLUMNS))
        w.writeheader()
        w.writerows(rows)


def read_evaluations(path: str | Path) -> list[dict[str, float]]:
    """The rows of an ``evaluations.csv`` (none if there is no file)."""
    if not Path(path).is_file():
        return []
    with Path(path).open() as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def rng_states(model: Any) -> dict[str, Any]:
    """The states of the generators a training step draws from: Python's, NumPy's global one (replay sampling,
    PPO's minibatches, action noise), torch's (the policies' sampling) and the model's action space's (the
    off-policy algorithms' random warm-up actions)."""
    import random

    import torch

    states = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}  # noqa: NPY002 (SB3 draws from it)
    space = getattr(model, "action_space", None)
    if space is not None:
        states["action_space"] = space.np_random.bit_generator.state
    return states


def restore_rng_states(states: dict[str, Any], model: Any) -> None:
    """Set the generators to ``states`` (:func:`rng_states`)."""
    import random

    import torch

    random.setstate(states["python"])
    np.random.set_state(states["numpy"])  # noqa: NPY002 (SB3 draws from the global one)
    torch.set_rng_state(states["torch"])
    if "action_space" in states and getattr(model, "action_space", None) is not None:
        model.action_space.np_random.bit_generator.state = states["action_space"]


def resume_seed(seed: int, steps: int) -> int:
    """The env's seed for a run resumed at ``steps`` agent steps (row i gets it + i): drawn from (seed, steps),
    so a resumed run does not replay the first episodes and one checkpoint resumes the same way every time."""
    return int(np.random.SeedSequence([int(seed), int(steps)]).generate_state(1)[0] % 2**31)


def step_of(folder: Path) -> int | None:
    """N of a ``step-<N>`` folder name, else None."""
    name = folder.name
    digits = name[len(PREFIX) :]
    return int(digits) if name.startswith(PREFIX) and digits.isdigit() else None


def incomplete(folder: Path) -> str | None:
    """Why the checkpoint ``folder`` cannot be resumed from, or None if it is complete."""
    try:
        state = json.loads((folder / STATE_FILE).read_text())
    except (OSError, ValueError) as exc:
        return f"no readable {STATE_FILE} ({type(exc).__name__})"
    if not isinstance(state, dict) or state.get("format") != FORMAT or not isinstance(state.get("files"), dict):
        return f"{STATE_FILE} is not a checkpoint state of format {FORMAT}"
    for name, size in state["files"].items():
        path = folder / name
        if not path.is_file():
            return f"{name} is missing"
        if path.stat().st_size != size:
            return f"{name} has {path.stat().st_size} bytes, {STATE_FILE} says {size}"
    return None


def _complete_checkpoints(out: Path) -> list[tuple[int, Path]]:
    """(steps, folder) of the complete checkpoints in ``out``, oldest first."""
    root = out / CHECKPOINTS
    found = [(step_of(p), p) for p in root.iterdir() if p.is_dir()] if root.is_dir() else []
    return sorted((n, p) for n, p in found if n is not None and incomplete(p) is None)


def describe(out: Path) -> str:
    """What ``out`` holds that a resume might look for (for error messages)."""
    if not out.is_dir():
        return f"{out} does not exist"
    parts = [f"{name} present" for name in (MODEL_FILE, META_FILE) if (out / name).is_file()]
    root = out / CHECKPOINTS
    if not root.is_dir():
        return "; ".join([*parts, f"no {CHECKPOINTS}/ folder"])
    found = []
    for p in sorted(root.iterdir()):
        if step_of(p) is not None and p.is_dir():
            why = incomplete(p)
            found.append(f"{CHECKPOINTS}/{p.name} ({'complete' if why is None else 'incomplete: ' + why})")
        elif p.name.startswith(PARTIAL):
            found.append(f"{CHECKPOINTS}/{p.name} (left by a kill mid-write; ignored)")
    legacy = sorted(root.glob("agent_*_steps.zip"))
    if legacy:
        found.append(
            f"{len(legacy)} model-only snapshot(s) in {CHECKPOINTS}/ ({legacy[-1].name}, ...) of an older mrdamper "
            "train, without VecNormalize statistics, replay buffer or settings, which cannot be resumed from"
        )
    return "; ".join([*parts, *(found or [f"{CHECKPOINTS}/ holds no checkpoint"])])


def latest_checkpoint(out: str | Path) -> Path | None:
    """The newest complete checkpoint folder of the run ``out``, or None if it has none."""
    found = _complete_checkpoints(Path(out))
    return found[-1][1] if found else None


def read_state(folder: Path) -> dict[str, Any]:
    """A complete checkpoint's ``state.json`` (a ``ValueError`` saying why for an incomplete one)."""
    why = incomplete(folder)
    if why is not None:
        raise ValueError(f"{folder} is not a complete checkpoint: {why}")
    return json.loads((folder / STATE_FILE).read_text())


def write_checkpoint(
    out: str | Path,
    model: Any,
    env: Any,
    meta: dict[str, Any],
    evaluations: Sequence[dict[str, float]],
    state: dict[str, Any],
    keep: int = 2,
) -> Path:
    """Write the checkpoint ``<out>/checkpoints/step-<model.num_timesteps>`` (see the module) and keep the newest
    ``keep`` complete ones (0: all). ``env`` is the training env (its VecNormalize statistics are saved if it is
    one); ``meta`` the run's ``agent.json``; ``state`` extra entries of ``state.json`` (JSON). Returns the folder;
    a complete checkpoint of the same step is left as it is."""
    from stable_baselines3.common.vec_env import VecNormalize

    root = Path(out) / CHECKPOINTS
    root.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    final = root / f"{PREFIX}{steps:010d}"
    if final.is_dir() and incomplete(final) is None:
        return final
    for stale in root.glob(f"{PARTIAL}*"):  # one writer per run folder: what a killed writer left
        shutil.rmtree(stale, ignore_errors=True)
    tmp = root / f"{PARTIAL}{final.name}-{os.getpid()}"
    tmp.mkdir()
    try:
        with (tmp / MODEL_FILE).open("wb") as f:
            model.save(f, exclude=[a for a in EXCLUDE if hasattr(model, a)])
        if isinstance(env, VecNormalize):
            env.save(str(tmp / STATS_FILE))
        buffer = getattr(model, "replay_buffer", None)
        if buffer is not None and buffer.size() > 0:  # an empty one is what a loaded model starts with anyway
            model.save_replay_buffer(tmp / REPLAY_FILE)
        with (tmp / RNG_FILE).open("wb") as f:
            pickle.dump(rng_states(model), f)
        (tmp / META_FILE).write_text(json.dumps({**meta, "timesteps": steps}, indent=1) + "\n")
        write_evaluations(tmp / EVALUATIONS_FILE, evaluations)
        files = {p.name: p.stat().st_size for p in sorted(tmp.iterdir())}
        (tmp / STATE_FILE).write_text(
            json.dumps({"format": FORMAT, "timesteps": steps, **state, "files": files}, indent=1) + "\n"
        )
        if final.exists():  # an incomplete folder of this step (not written by this module): replace it
            shutil.rmtree(final)
        os.replace(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if keep > 0:
        for _, old in _complete_checkpoints(Path(out))[:-keep]:
            shutil.rmtree(old, ignore_errors=True)
    return final


class GracefulStop:
    """While active (``with``): SIGTERM and SIGINT (Ctrl-C) set :attr:`signum` instead of ending the process,
    so that training stops at its next step and writes a checkpoint; a second signal acts at once (the
    previous handler's behaviour: SIGINT raises ``KeyboardInterrupt``, SIGTERM ends the process). Outside the
    main thread (where handlers cannot be installed) it does nothing."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self) -> None:
        #: the signal received, or None
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> GracefulStop:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is not None:  # the second one: stop now
            self._restore()
            signal.raise_signal(signum)
            return
        self.signum = signum
        print(
            f"mrdamper train: {signal.Signals(signum).name} received: writing a checkpoint at the next step, then "
            "stopping (send it again to stop at once)",
            file=sys.stderr,
            flush=True,
        )

    def _restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous = {}

    def __exit__(self, *exc: Any) -> None:
        self._restore()


class TrainingInterrupted(SystemExit):
    """Training stopped by a signal after writing its checkpoint; the exit status is 128 + the signal's number."""

    def __init__(self, signum: int, steps: int, checkpoint: Path) -> None:
        super().__init__(128 + int(signum))
        self.signum, self.steps, self.checkpoint = int(signum), int(steps), checkpoint

    def __str__(self) -> str:
        return (
            f"mrdamper train: stopped by {signal.Signals(self.signum).name} at {self.steps} steps; wrote "
            f"{self.checkpoint} (continue with --resume --trust-pickle)"
        )
