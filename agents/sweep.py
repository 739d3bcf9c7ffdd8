"""``mrdamper sweep``: Optuna over an algorithm's hyperparameters, on the periodic evaluation's RMSE.

    mrdamper sweep --algo sac --trials 20 --timesteps 50000                 # local journal file
    MRDAMPER_STORAGE=postgresql://user:pw@host/db mrdamper sweep --algo sac --trials 20   # many workers, one study

TPE sampler, median pruner on the periodic evaluation (``mrdamper train --eval-freq``): a trial whose RMSE
after some steps is worse than the median of the trials before it at that point stops there. The default
storage is a journal file (``<out>/sweep.journal``: embedded, nothing to start); any Optuna RDB URL lets
workers on many machines share one study (run the same command on each). An RDB URL holds the database's
password: give it in the environment variable ``MRDAMPER_STORAGE`` (:data:`STORAGE_ENV`) rather than on the
command line, where the shell history and ``ps`` show it; ``--storage`` overrides the variable. Whichever way it
comes, no log line, error message or file the sweep writes holds the password
(:func:`mr_env.safety.mask_credentials`). The best trial so far is written as
``<out>/best.yml``, an rl-zoo3 file that ``mrdamper train --config`` takes.

Installs: ``pip install -e ".[rl,sweep]"`` (Optuna); for a PostgreSQL storage ``".[rl,sweep-db]"`` (Optuna and
the psycopg 3 driver that SQLAlchemy maps ``postgresql://`` to). Workers may start at the same moment on a
fresh database: creating the schema and the study is retried (:func:`open_study`), so one worker's
``CREATE TYPE``/``CREATE TABLE`` racing another's is not fatal.

Workers that die: on an RDB storage (PostgreSQL, MySQL, SQLite) every running trial beats a heartbeat
(``--heartbeat`` s; Optuna's ``heartbeat_interval``); a trial whose heartbeat has stopped for ``--grace`` s is
failed by the next worker that starts a trial, and Optuna's retry callback enqueues it again (``--retries``), so
a live worker re-runs it with the same hyperparameters. ``--study-trials N`` makes every worker go on until the
study holds N finished (complete or pruned) trials, the re-runs included; the worker that sees it reached waits
up to one grace period for the trials of dead workers to be failed, so none is left running. The journal file
has no heartbeat: a killed worker's trial stays RUNNING there (use ``sqlite:///sweep.db`` on one machine).
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import random
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from agents.folders import ALGORITHMS
from agents.train_cli import add_training_arguments, check_training_arguments, resolve_defaults
from mr_env.safety import mask_credentials

#: the environment variable that gives the Optuna storage when ``--storage`` is not on the command line
STORAGE_ENV = "MRDAMPER_STORAGE"


def suggest(trial: Any, algo: str) -> dict[str, Any]:
    """The hyperparameters of one trial (rl-zoo3 names; ``policy_kwargs`` as rl-zoo3's string)."""
    width = trial.suggest_categorical("width", [64, 128, 256])
    hp: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 2e-3, log=True),
        "gamma": trial.suggest_float("gamma", 0.9, 0.995),
    }
    if algo == "ppo":
        hp["n_steps"] = trial.suggest_categorical("n_steps", [128, 256, 512])
        hp["ent_coef"] = trial.suggest_float("ent_coef", 1e-6, 1e-2, log=True)
        hp["clip_range"] = trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3])
        log_std = trial.suggest_float("log_std_init", -3.0, 0.0)
        hp["policy_kwargs"] = f"dict(net_arch=[{width}, {width}], log_std_init={log_std:.3f})"
    else:
        hp["batch_size"] = trial.suggest_categorical("batch_size", [128, 256, 512])
        hp["tau"] = trial.suggest_float("tau", 0.002, 0.05, log=True)
        hp["policy_kwargs"] = f"dict(net_arch=[{width}, {width}])"
    return hp


#: attempts at creating the schema and the study when workers start together on a fresh database
OPEN_ATTEMPTS = 8


def storage_url(storage: str) -> str:
    """An RDB URL with its driver named: ``postgresql://`` is psycopg 3 (the sweep-db extra's driver) whatever
    SQLAlchemy's default for the dialect; any other URL unchanged."""
    scheme, sep, rest = storage.partition("://")
    return f"postgresql+psycopg://{rest}" if sep and scheme in ("postgresql", "postgres") else storage


def require_optuna(storage: str | None) -> Any:
    """Optuna (and, for a PostgreSQL URL, its driver), or a SystemExit naming the extra that installs it."""
    try:
        import optuna
    except ModuleNotFoundError:
        raise SystemExit(
            'mrdamper sweep needs Optuna, which the sweep extra installs: pip install -e ".[rl,sweep]" '
            '(with a PostgreSQL storage: ".[rl,sweep-db]")'
        ) from None
    scheme = storage_url(storage).partition("://")[0] if storage else ""
    if scheme.startswith("postgresql+"):
        import importlib.util

        driver = scheme.partition("+")[2]
        if importlib.util.find_spec(driver) is None:
            raise SystemExit(
                f"mrdamper sweep: the storage {scheme}:// needs the {driver} driver, which the "
                'sweep-db extra installs: pip install -e ".[rl,sweep-db]"'
            )
    return optuna


def heartbeat_storage_kwargs(optuna: Any, heartbeat: int, grace: int | None, retries: int) -> dict[str, Any]:
    """``RDBStorage`` keyword arguments for a heartbeat every ``heartbeat`` s, a trial failed after ``grace`` s
    without one (None: 2 heartbeats) and enqueued again up to ``retries`` times (Optuna's retry callback)."""
    storages = optuna.storages
    if hasattr(storages, "RetryHeartbeatStaleTrialCallback"):  # Optuna >= 4.9
        retry = {"heartbeat_stale_trial_callback": storages.RetryHeartbeatStaleTrialCallback(max_retry=retries)}
    else:
        retry = {"failed_trial_callback": storages.RetryFailedTrialCallback(max_retry=retries)}
    return {"heartbeat_interval": int(heartbeat), "grace_period": None if grace is None else int(grace), **retry}


def open_study(
    optuna: Any,
    storage: Any,
    attempts: int = OPEN_ATTEMPTS,
    storage_kwargs: dict[str, Any] | None = None,
    **kwargs: Any,
) -> Any:
    """``optuna.create_study(load_if_exists=True)`` on ``storage`` (a journal storage or an RDB URL, opened with
    ``storage_kwargs``), retrying with a random back-off (0.1-0.6 s, growing) where workers starting together race
    on creating the schema (``CREATE TYPE``: IntegrityError; ``CREATE TABLE``: ProgrammingError) or the study."""
    import sqlalchemy.exc

    races = (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError, optuna.exceptions.DuplicatedStudyError)
    for attempt in range(1, attempts + 1):
        try:
            rdb = optuna.storages.RDBStorage(storage, **(storage_kwargs or {})) if isinstance(storage, str) else storage
            return optuna.create_study(storage=rdb, load_if_exists=True, **kwargs)
        except races as exc:
            if attempt == attempts:
                raise
            wait = (0.1 + 0.5 * random.random()) * attempt
            print(
                f"mrdamper sweep: another worker is creating the study ({type(exc).__name__}); "
                f"retrying in {wait:.1f} s (attempt {attempt + 1}/{attempts})",
                file=sys.stderr,
            )
            time.sleep(wait)
    raise AssertionError("unreachable")  # pragma: no cover


def sweep(args: argparse.Namespace) -> Any:
    """Run ``args.trials`` trials of the study (created or continued); returns the study."""
    optuna = require_optuna(args.storage)
    from agents.hyperparameters import load_hyperparams, write_hyperparams
    from agents.train import train

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    storage = args.storage or str(out / "sweep.journal")
    if "://" not in storage:
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend

        storage = JournalStorage(JournalFileBackend(storage))
        storage_kwargs = None
    else:
        storage = storage_url(storage)
        storage_kwargs = heartbeat_storage_kwargs(optuna, args.heartbeat, args.grace, args.retries)
    with warnings.catch_warnings():  # the heartbeat and the retry callback are marked experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study = open_study(
            optuna,
            storage,
            storage_kwargs=storage_kwargs,
            study_name=args.study or f"mrdamper-{args.algo}",
            direction="minimize",
            sampler=optuna.samplers.TPESampler(seed=args.seed),
            pruner=optuna.pruners.MedianPruner(n_startup_trials=2, n_warmup_steps=0),
        )
    base = load_hyperparams(args.algo, args.config)

    def objective(trial: optuna.Trial) -> float:
        hp = suggest(trial, args.algo)
        trial.set_user_attr("hyperparameters", {**base, **hp})
        targs = copy.copy(args)
        targs.out, targs.resume, targs.config = out / f"trial-{trial.number}", False, args.config

        def report(step: int, metrics: dict[str, float]) -> None:
            trial.report(metrics["rmse"], step)
            if trial.should_prune():
                raise optuna.TrialPruned()

        _, final = train(targs, overrides=hp, on_eval=report)
        return final["rmse"] if math.isfinite(final["rmse"]) else float("inf")

    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    callbacks = [] if args.study_trials is None else [optuna.study.MaxTrialsCallback(args.study_trials, finished)]
    trials = args.trials if args.trials is not None else (10 if args.study_trials is None else None)
    if args.study_trials is None or len(study.get_trials(deepcopy=False, states=finished)) < args.study_trials:
        study.optimize(objective, n_trials=trials, callbacks=callbacks)
    if storage_kwargs is not None and args.study_trials is not None:
        settle(optuna, study, args.heartbeat, args.grace)
    # completed trials only: a pruned trial carries its last intermediate value, not a final RMSE
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if done:
        best = min(done, key=lambda t: t.value)
        path = write_hyperparams(out / "best.yml", best.user_attrs["hyperparameters"])
        print(f"best trial {best.number}: RMSE {best.value:.1f} N; wrote {path} (mrdamper train --config {path})")
    return study


def settle(optuna: Any, study: Any, heartbeat: int, grace: int | None) -> list[int]:
    """Once the study has its trials: wait (at most one grace period and a heartbeat) while trials are still
    running, failing those whose worker has died (``fail_stale_trials``); returns the numbers of the trials
    still running after that (live workers', which end them)."""
    state = optuna.trial.TrialState.RUNNING
    deadline = time.monotonic() + (2 * heartbeat if grace is None else grace) + heartbeat
    while True:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)
        running = [t.number for t in study.get_trials(deepcopy=False, states=(state,))]
        if not running or time.monotonic() > deadline:
            return running
        time.sleep(min(1.0, float(heartbeat)))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--algo", required=True, type=str.lower, choices=ALGORITHMS, help="the algorithm")
    parser.add_argument(
        "--trials", type=int, help="trials to run in this worker (default 10; with --study-trials: no limit)"
    )
    parser.add_argument("--study-trials", type=int, help="go on until the study holds this many finished trials")
    parser.add_argument("--heartbeat", type=int, default=60, help="s between heartbeats (RDB storage; default 60)")
    parser.add_argument("--grace", type=int, help="s without a heartbeat that fail a trial (default 2 heartbeats)")
    parser.add_argument("--retries", type=int, default=2, help="re-runs of a failed trial at most (default 2)")
    parser.add_argument(
        "--storage",
        default=os.environ.get(STORAGE_ENV) or None,
        help=f"Optuna storage: a journal file path or an RDB URL (default: the environment variable {STORAGE_ENV}, "
        f"else <out>/sweep.journal); put a URL with a password in {STORAGE_ENV}, not on the command line "
        "(passwords are masked in every message)",
    )
    parser.add_argument("--study", help="study name (default mrdamper-ALGO)")
    parser.add_argument("--config", type=Path, help="rl-zoo3 YAML the trials start from (default the shipped one)")
    parser.add_argument("--out", type=Path, default=Path("runs/sweep"), help="folder for the trials and best.yml")
    add_training_arguments(parser)  # the settings of every trial (see mrdamper train)


def run(args: argparse.Namespace) -> int:
    for name in ("trials", "study_trials", "heartbeat", "grace"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be at least 1")
    if args.retries < 0:
        raise SystemExit("--retries must be at least 0")
    resolve_defaults(args)
    check_training_arguments(args)
    try:
        sweep(args)
    except SystemExit as exc:
        if isinstance(exc.code, str):
            raise SystemExit(mask_credentials(exc.code)) from None
        raise
    except ValueError as exc:
        raise SystemExit(mask_credentials(f"mrdamper sweep: {exc}")) from None
    except Exception as exc:  # the storage's driver may quote its URL (SQLAlchemy, psycopg): never the password
        if not (args.storage and "://" in args.storage):
            raise
        raise SystemExit(mask_credentials(f"mrdamper sweep: {type(exc).__name__}: {exc}")) from None
    return 0
