"""Identification benchmark: the shipped (or given) models against the paper's validation targets.

    python benchmarks/identification.py [--data DATA] [--forward NAME] [--inverse NAME] [--json PATH]

Prints, on the validation tests of the data (``data.split_train_validation`` with its defaults, as
``mrdamper identify`` splits: 30 % of the tests, spread over velocities and currents), and for the
targets also over every current at the target velocity (as the paper's figures show them):

* forward (Hammerstein) model: max |force error| at 0.131 m/s over 0-1 A (paper, Fig. 8: <= 40 N);
* inverse model: max |current error| at 0.524 m/s (paper, Fig. 10: <= 0.05 A);
* RMSE and max |error| per peak velocity and current for both.

Without ``--data`` the data set is regenerated in memory exactly as the shipped models' README says
(``generate_dataset`` with its defaults and seed 0). A target that is missed is reported as measured.
"""

from __future__ import annotations

import argparse
import sys
import time

from mr_env.identification import data
from mr_env.identification.loading import load_tests
from mr_env.identification.report import identification_metrics, markdown_table
from mr_env.plants.model_file import load_model
from mr_env.results import write_json


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0 (targets missed are reported, not an error)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default=None, help="data set file or UTFSM folder (default: regenerate, seed 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the regenerated data set (default 0)")
    p.add_argument("--forward", default="forward", help="forward model file or shipped name ('none': skip)")
    p.add_argument("--inverse", default="inverse", help="inverse model file or shipped name ('none': skip)")
    p.add_argument(
        "--ts", type=float, default=None, help="resample --data to this sample time (s), e.g. 0.001 for UTFSM"
    )
    p.add_argument("--json", default="results/identification.json", help="where to write the JSON")
    args = p.parse_args(argv)

    t0 = time.perf_counter()
    if args.data is None:
        from mr_env.identification.generate import generate_dataset

        tests = list(generate_dataset(seed=args.seed))
        desc = f"generate_dataset(seed={args.seed}) in memory ({len(tests)} tests)"
    else:
        tests, desc = load_tests(args.data, ts=args.ts)
    forward = None if args.forward == "none" else load_model(args.forward, ts=tests[0].ts)
    inverse = None if args.inverse == "none" else load_model(args.inverse, ts=tests[0].ts)
    _, val = data.split_train_validation(tests, fraction=0.7)
    metrics = identification_metrics(forward, inverse, val, tests)
    metrics["data"] = desc
    metrics["models"] = {"forward": getattr(forward, "source", None), "inverse": getattr(inverse, "source", None)}
    metrics["time_s"] = round(time.perf_counter() - t0, 1)

    print(f"data: {desc}")
    for kind in ("forward", "inverse"):
        if kind in metrics:
            for key, label in (("target", "validation tests"), ("target_all_currents", "all tests")):
                tg = metrics[kind].get(key)
                if not tg:
                    print(f"{kind:8s} no constant-current {label} at the target velocity")
                    continue
                print(
                    f"{kind:8s} max |error| at {tg['velocity']} m/s, {label} ({tg['n_tests']} currents): "
                    f"{tg['max_error']:.4g} {tg['unit']} (target <= {tg['bound']:g} {tg['unit']}: "
                    f"{'met' if tg['met'] else 'NOT met'}); RMSE {tg['rmse']:.4g} {tg['unit']}"
                )
    print()
    print(markdown_table(metrics))
    write_json(args.json, metrics, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
