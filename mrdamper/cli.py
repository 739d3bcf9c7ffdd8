"""The ``mrdamper`` command line: one entry point, one subcommand per job.

Each subcommand lives in the module that owns the job; that module provides
``add_arguments(parser: argparse.ArgumentParser) -> None`` and ``run(args: argparse.Namespace) -> int``.
Modules are imported lazily so ``mrdamper --help`` stays fast and never imports torch. This module is the
top layer (:mod:`mrdamper`): it may name modules of every package below it.
"""

from __future__ import annotations

import argparse
import importlib
import sys

__all__ = ["SUBCOMMANDS", "build_parser", "main"]

#: subcommand -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "evaluate": ("mrdamper.evaluate_cli", "every controller (cascade, baselines, RL agents) on the same scenarios"),
    "train": ("agents.train_cli", "train an RL agent (SAC, TD3, PPO, TQC; residual on the cascade or PID)"),
    "sweep": ("agents.sweep", "Optuna hyperparameter sweep of an RL agent (journal file or RDB storage)"),
    "table1": ("controllers.table1", "reproduce the paper's Table I on the linear block (ESO-SMC, PID)"),
    "generate-data": ("mr_env.identification.generate_cli", "write the identification data set from the virtual rig"),
    "identify": (
        "mr_env.identification.identify_cli",
        "identify forward/inverse models (gated or Elman) from a data set",
    ),
    "report": ("mr_env.identification.report", "figures and metrics of an identified model (Figs. 2-5, 8, 10)"),
    "tables": ("mrdamper.tables", "regenerate (or --check) the tables of README and docs from their results JSON"),
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; ``only`` restricts module imports to one subcommand (faster start-up)."""
    parser = argparse.ArgumentParser(
        prog="mrdamper",
        description="mrdamper-gym: MR damper force-tracking environment, controllers and identification.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or only == name:
            try:
                module = importlib.import_module(module_name)
            except ModuleNotFoundError as exc:  # a subcommand whose optional module is missing
                p.set_defaults(_unavailable=f"{name}: {exc}")
                continue
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``mrdamper`` console script."""
    argv = sys.argv[1:] if argv is None else list(argv)
    only = argv[0] if argv and argv[0] in SUBCOMMANDS else None
    parser = build_parser(only)
    args = parser.parse_args(argv)
    args._argv = argv  # the exact command line, for the records a job writes (mrdamper train's agent.json)
    if args.command is None:
        parser.print_help()
        return 0
    if getattr(args, "_unavailable", None):
        parser.error(f"subcommand unavailable ({args._unavailable})")
    return int(args._run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
