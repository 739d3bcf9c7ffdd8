"""``mrdamper identify``: its options (:func:`add_arguments`) and its run (:func:`run`): the gated model and its
inverse fitted by least squares (:mod:`mr_env.identification.gated_fit`) or the paper's Elman networks trained
by Levenberg–Marquardt (:mod:`mr_env.identification.train`), saved with their validation report.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from mr_env.identification.loading import load_tests, select_tests
from mr_env.identification.properties import KINDS, is_constant_current
from mr_env.identification.train import TrainConfig, train_model
from mr_env.identification.validation import format_table, validation_report
from mr_env.identification.windows import WindowConfig
from mr_env.plants.model_file import load_model


def _hidden(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"hidden sizes are comma-separated integers, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"hidden sizes must be positive, got {text!r}")
    return sizes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``mrdamper identify``."""
    parser.add_argument("data", help="data set file (mrdamper generate-data) or a folder of UTFSM tests")
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        help="model file (.json); with --model both, a folder receiving forward.json and inverse.json",
    )
    parser.add_argument("--model", choices=("forward", "inverse", "both"), default="forward")
    parser.add_argument(
        "--structure", choices=("gated", "elman"), default="gated",
        help="gated: the current-gated hysteretic RNN with the coil lag in front (the shipped default, fitted by "
        "least squares in seconds to minutes; its inverse is matched to it, so --model inverse needs --forward); "
        "elman: the paper's Elman networks trained by Levenberg-Marquardt (default: %(default)s)",
    )  # fmt: skip
    parser.add_argument("--forward", default=None, help="gated --model inverse: the forward model file to match")
    parser.add_argument("--kappa", default=None, help="gated: comma-separated flip rates of the units, 1/m")
    parser.add_argument("--beta", default=None, help="gated: comma-separated relaxation speeds of the units, m/s")
    parser.add_argument(
        "--eta", default=None,
        help="gated: the coil-lag rate in 1/s (default 190, Spencer's value), or comma-separated rates to choose "
        "from by the RMSE on the varying-current validation tests",
    )  # fmt: skip
    parser.add_argument(
        "--top-current",
        type=float,
        default=None,
        help="gated: identified current range 0-A (default: the data's maximum)",
    )
    parser.add_argument(
        "--hidden",
        type=_hidden,
        default=None,
        help="hidden layer sizes, e.g. 10 or 10,10 (default: forward 10, inverse 10,10; not with --model both)",
    )
    parser.add_argument("--iterations", type=int, default=100, help="maximum LM iterations (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="initialisation seed (default 0)")
    parser.add_argument("--restarts", type=int, default=1, help="initialisations tried for --restart-iter iterations")
    parser.add_argument("--restart-iter", type=int, default=5)
    parser.add_argument("--tests", nargs="+", metavar="GLOB", help="use only tests whose name matches")
    parser.add_argument(
        "--cycles",
        type=float,
        default=1.0,
        help="last periods of each periodic test used for training (0: whole test; default 1)",
    )
    parser.add_argument("--window", type=float, default=0.12, help="training window length, s (default 0.12)")
    parser.add_argument("--washout", type=float, default=0.02, help="start of each window left out of the loss, s")
    parser.add_argument("--stride", type=int, default=10, help="loss uses every STRIDE-th sample (default 10)")
    parser.add_argument(
        "--max-windows",
        type=int,
        default=None,
        help="at most this many windows per constant-current test (default: all)",
    )
    parser.add_argument(
        "--varying-windows",
        type=int,
        default=12,
        help="windows per time-varying-current test, spread over it (default 12)",
    )
    parser.add_argument("--ts", type=float, default=None, help="resample the tests to this sample time (s) first")
    parser.add_argument("--fraction", type=float, default=0.7, help="training fraction of the tests (default 0.7)")
    parser.add_argument(
        "--inverse-varying", action="store_true", help="also train the inverse model on time-varying-current tests"
    )
    parser.add_argument(
        "--damping",
        choices=("identity", "marquardt"),
        default="identity",
        help="LM damping matrix: mu*I (trainlm) or mu*diag(J^T J)",
    )
    parser.add_argument(
        "--max-fail",
        type=int,
        default=6,
        help="early stopping: iterations without a new best validation MSE (default 6)",
    )
    parser.add_argument("--time-limit", type=float, default=None, help="stop each model's training after this many s")
    parser.add_argument("--report", default=None, help="write the validation report JSON here")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _floats(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"expected comma-separated numbers, got {text!r}") from None


def _validation_summary(report: dict) -> dict:
    """The per-split summaries of :func:`validation_report` (no per-test rows) for a model's metadata."""
    return {k: {"unit": r["unit"], "overall": r["overall"], "by_velocity": r["by_velocity"]} for k, r in report.items()}


def _run_gated(args: argparse.Namespace, train_tests, val_tests, desc: str) -> int:
    """``mrdamper identify --structure gated``: least-squares fit of the gated forward model and its inverse."""
    from mr_env.identification import gated_fit
    from mr_env.plants.gated import GatedModel

    command = "mrdamper " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["identify"] else None
    out = Path(args.output)
    kw = {}
    for key, name in (("kappa", "kappa"), ("beta", "beta"), ("eta_grid", "eta")):
        values = _floats(getattr(args, name))
        if values:
            kw[key] = values
    top = args.top_current or float(max(np.max(t.current) for t in train_tests))
    split = (
        f"data.split_train_validation(fraction={args.fraction:g}): "
        f"{len(train_tests)} train / {len(val_tests)} validation"
    )
    reports = {}
    forward = None
    if args.model in ("forward", "both"):
        print(f"gated forward model on {desc}; {split}")
        forward, rec = gated_fit.fit_gated(
            train_tests, val_tests, current_range=(0.0, top), progress=not args.quiet, **kw
        )
        rec.update({"data": desc, "split": split, "command": command})
        forward.metadata["training"] = rec
        report = validation_report(forward, train_tests, val_tests)
        forward.metadata["validation"] = _validation_summary(report)
        path = out / "forward.json" if args.model == "both" else out
        forward.save(path)
        rmse, secs = rec["val_rmse"], rec["time_s"]
        print(f"forward: eta {forward.eta:g} 1/s, validation RMSE {rmse:.2f} N, {secs:.0f} s -> {path}")
        print(format_table(report["validation"]["tests"], "N", "forward model, validation tests:"))
        reports["forward"] = {"model": str(path), "training": rec, **report}
    if args.model in ("inverse", "both"):
        if forward is None:
            if not args.forward:
                raise ValueError("--structure gated --model inverse needs --forward FILE (the forward model to match)")
            forward = load_model(args.forward, ts=train_tests[0].ts)
            if not isinstance(forward, GatedModel):
                raise ValueError(
                    f"--forward {args.forward}: a gated inverse matches a gated forward model, got {forward!r}"
                )
        const_tr = [t for t in train_tests if is_constant_current(t)]
        inverse, rec = gated_fit.fit_inverse(forward, const_tr, progress=not args.quiet)
        rec.update({"data": desc, "split": split, "command": command, "forward": forward.source or "(fitted here)"})
        inverse.metadata["training"] = rec
        report = validation_report(inverse, train_tests, val_tests)
        inverse.metadata["validation"] = _validation_summary(report)
        path = out / "inverse.json" if args.model == "both" else out
        inverse.save(path)
        print(f"inverse: hold force {inverse.hold_force:g} N, {rec['time_s']:.0f} s -> {path}")
        print(format_table(report["validation"]["tests"], "A", "inverse model, validation tests:"))
        reports["inverse"] = {"model": str(path), "training": rec, **report}
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(reports, indent=1, default=float) + "\n")
        print(f"report -> {args.report}")
    return 0


def run(args: argparse.Namespace) -> int:
    """``mrdamper identify``: train, save, print the validation report."""
    from mr_env.identification import data

    if args.model == "both" and args.hidden:
        raise ValueError("--hidden sets one model's layers; identify forward and inverse separately to change them")
    tests, desc = load_tests(args.data, args.ts)
    tests = select_tests(tests, args.tests)
    train_tests, val_tests = data.split_train_validation(tests, fraction=args.fraction)
    if args.structure == "gated":
        return _run_gated(args, train_tests, val_tests, desc)
    kinds = KINDS if args.model == "both" else (args.model,)
    out = Path(args.output)
    # the command line, when run as `mrdamper identify ...` (not when called from Python)
    command = "mrdamper " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["identify"] else None
    reports = {}
    for kind in kinds:
        tr, va = train_tests, val_tests
        if kind == "inverse" and not args.inverse_varying:
            tr, va = [t for t in tr if is_constant_current(t)], [t for t in va if is_constant_current(t)]
        config = TrainConfig(
            kind=kind, hidden=args.hidden if args.hidden and len(kinds) == 1 else None, max_iter=args.iterations,
            seed=args.seed, restarts=args.restarts, restart_iter=args.restart_iter, time_limit=args.time_limit,
            damping=args.damping, max_fail=args.max_fail,
            windows=WindowConfig(args.cycles or None, args.window, args.washout, args.stride, args.max_windows,
                                 args.varying_windows),
        )  # fmt: skip
        split = (
            f"data.split_train_validation(fraction={args.fraction:g}) with its defaults: whole tests, "
            f"{len(tr)} train / {len(va)} validation"
        )
        result = train_model(tr, va, config, not args.quiet, desc, print, split)
        result.model.metadata["training"]["command"] = command
        report = validation_report(result.model, tr, va)
        result.model.metadata["validation"] = _validation_summary(report)
        path = out / f"{kind}.json" if len(kinds) > 1 else out
        result.model.save(path)
        info = result.info
        print(
            f"{kind}: {info['iterations']} LM iterations ({info['stop_reason']}), best at {info['best_iteration']}, "
            f"train MSE {info['train_mse']:.4g}, validation MSE {info['val_mse'] or float('nan'):.4g} "
            f"{info['mse_unit']}, {info['time_s']} s -> {path}"
        )
        print(format_table(report["validation"]["tests"], result.model.output.unit, f"{kind} model, validation tests:"))
        reports[kind] = {"model": str(path), "training": info, **report}
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(reports, indent=1, default=float) + "\n")
        print(f"report -> {args.report}")
    return 0
