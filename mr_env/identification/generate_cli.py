"""``mrdamper generate-data``: its options (:func:`add_arguments`) and its run (:func:`run`): the identification data
set of :mod:`mr_env.identification.generate`, written to a file, optionally with Figs. 2-5.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mr_env.identification.dataset_format import write_dataset
from mr_env.identification.generate import (
    CONTROLLER_KINDS,
    DEFAULT_CONTROLLER_DURATION,
    DEFAULT_CYCLES,
    DEFAULT_HIGH_CURRENTS,
    DEFAULT_NOISE_STD,
    DEFAULT_VARYING_DURATION,
    PAPER_CURRENTS,
    VARYING_KINDS,
    generate_dataset,
)
from mr_env.signals.excitation import PAPER_MAX_VELOCITIES


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``mrdamper generate-data``."""
    parser.description = (
        "Record the identification data set from the virtual rig (RIG.md): the paper's 44 constant-current "
        "sine tests (X = 20.85 mm; 0.052/0.131/0.262/0.524 m/s; 0-1 A in 0.1 A steps) plus time-varying-current "
        "tests (steps, random piecewise-constant, band-limited) at the same velocities, with load-cell noise."
    )
    parser.add_argument(
        "-o", "--output", type=Path, default=Path("rig_dataset.npz"),
        help="output file; .npz (compact, exact) or .csv (text; see mr_env.identification.dataset_format) "
        "(default: %(default)s)",
    )  # fmt: skip
    parser.add_argument("--ts", type=float, default=1e-4, help="sample time in s (default: %(default)g)")
    parser.add_argument(
        "--cycles",
        type=float,
        default=DEFAULT_CYCLES,
        help="recorded cycles per constant-current test (default: %(default)g)",
    )
    parser.add_argument(
        "--settle-cycles", type=float, default=1.0,
        help="cycles run and discarded before recording, the start-up transient (default: %(default)g)",
    )  # fmt: skip
    parser.add_argument(
        "--noise",
        type=float,
        default=DEFAULT_NOISE_STD,
        help="load-cell noise standard deviation in N (default: %(default)g)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the noise and random current profiles (default: %(default)s)"
    )
    parser.add_argument(
        "--velocities", type=_floats, default=list(PAPER_MAX_VELOCITIES),
        help="comma-separated maximum piston velocities in m/s (default: the paper's 0.052,0.131,0.262,0.524)",
    )  # fmt: skip
    parser.add_argument(
        "--currents", type=_floats, default=list(PAPER_CURRENTS),
        help="comma-separated constant currents in A (default: 0,0.1,...,1)",
    )  # fmt: skip
    parser.add_argument(
        "--varying", default=",".join(VARYING_KINDS),
        help="comma-separated time-varying-current kinds from steps,random,bandlimited, or 'none' (default: all)",
    )  # fmt: skip
    parser.add_argument(
        "--varying-duration", type=float, default=DEFAULT_VARYING_DURATION,
        help="recorded seconds per time-varying-current test (default: %(default)g)",
    )  # fmt: skip
    parser.add_argument(
        "--high-currents", type=_floats, default=list(DEFAULT_HIGH_CURRENTS),
        help="comma-separated constant currents above 1 A for extra sine tests (default: 1.2,...,2; '' for none)",
    )  # fmt: skip
    parser.add_argument(
        "--controller", default=",".join(CONTROLLER_KINDS),
        help="comma-separated controller-like current kinds from " + ",".join(CONTROLLER_KINDS) + ", or 'none'",
    )  # fmt: skip
    parser.add_argument(
        "--controller-duration", type=float, default=DEFAULT_CONTROLLER_DURATION,
        help="recorded seconds per controller-like test (default: %(default)g)",
    )  # fmt: skip
    parser.add_argument(
        "--top-current", type=float, default=2.0, help="highest current of the controller-like tests, A (default: 2)"
    )
    parser.add_argument(
        "--precision", type=int, default=10, help="significant digits in a CSV file (default: %(default)s)"
    )
    parser.add_argument(
        "--figures", type=Path, default=None, help="also plot Figs. 2-5 (force vs x and v) into this folder"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.epilog = (
        "With the defaults: 56 paper and varying-current tests, 20 high-current sine tests and the controller-like "
        "tests (about 3.5 million samples) in well under a minute. Each test's noise and "
        "random current profile are seeded by (--seed, test name). Example: mrdamper generate-data -o data/rig.npz "
        "--figures figures/"
    )


def _names(text: str) -> list[str]:
    return [] if text.strip().lower() == "none" else [k.strip() for k in text.split(",") if k.strip()]


def run(args: argparse.Namespace) -> int:
    """``mrdamper generate-data``: generate, write, summarise."""
    kinds = _names(args.varying)
    ctl = _names(args.controller)
    if args.output.suffix.lower() not in (".npz", ".csv"):
        raise SystemExit(f"generate-data: --output must end in .npz or .csv, got {args.output}")
    t0 = time.perf_counter()
    try:
        tests = generate_dataset(
            ts=args.ts, cycles=args.cycles, varying_duration=args.varying_duration, noise_std=args.noise,
            seed=args.seed, settle_cycles=args.settle_cycles, velocities=args.velocities, currents=args.currents,
            kinds=kinds, progress=not args.quiet, high_currents=args.high_currents, controller_kinds=ctl,
            controller_duration=args.controller_duration, top_current=args.top_current,
        )  # fmt: skip
    except ValueError as exc:  # bad option values: a one-line error, not a traceback
        raise SystemExit(f"generate-data: {exc}") from None
    elapsed = time.perf_counter() - t0
    write_dataset(tests, args.output, precision=args.precision)
    families = {}
    for t in tests:
        families[t.meta["family"]] = families.get(t.meta["family"], 0) + 1
    samples = sum(len(t) for t in tests)
    print(
        f"wrote {args.output}: {len(tests)} tests ({', '.join(f'{n} {f}' for f, n in families.items())}), "
        f"{samples} samples at ts = {args.ts:g} s, noise {args.noise:g} N, seed {args.seed}; "
        f"simulated in {elapsed:.1f} s"
    )
    if args.figures is not None:
        from mr_env.identification.figures import plot_characteristics

        for path in plot_characteristics(tests, args.figures):
            print(f"wrote {path}")
    return 0
