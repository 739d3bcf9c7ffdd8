"""The reset of the training mix's 1024 rows, timed for two or more checkouts of this project in one session.

An absolute reset time depends on the machine (NumPy picks its SIMD loops per CPU: without AVX-512 its sines and
``tanh`` are several times slower) and on what else it runs. A change's effect is the ratio to the code it changed,
measured on the same machine in the same session, alternating so that a noisy spell hits every checkout alike:

    git worktree add /tmp/before REV
    python benchmarks/reset_compare.py /tmp/before . --json results/reset_compare.json

Each round runs every checkout's own ``benchmarks/throughput.py`` (``time_reset``: the median of ``--repeats``
resets of a fresh native vector env after a warm-up reset) in a subprocess with that checkout first on the path.
Printed and written: each checkout's median over the rounds, its rounds, and its ratio to the first checkout.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mr_env.results import write_json  # noqa: E402

#: What a subprocess runs in a checkout: its own throughput benchmark's reset timing of the training mix.
PROBE = (
    "import json, sys; sys.path.insert(0, 'benchmarks'); import throughput as tp; "
    "print(json.dumps(tp.time_reset({n}, tp.TRAINING_MIX, repeats={repeats})))"
)


def time_checkout(checkout: Path, n: int, repeats: int) -> float:
    """Seconds of one reset of ``n`` training-mix rows (median of ``repeats``) by the code of ``checkout``."""
    env = {**os.environ, "PYTHONPATH": str(checkout), "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(n=n, repeats=repeats)],
        cwd=checkout, env=env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if out.returncode != 0:
        raise RuntimeError(f"{checkout}: the reset timing failed:\n{out.stderr.strip()[-2000:]}")
    return float(json.loads(out.stdout.strip().splitlines()[-1]))


def describe(checkout: Path) -> str:
    """The checkout's commit (short hash), with "+changes" where its tracked files differ from it."""
    git = ["git", "-C", str(checkout)]
    head = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False)
    if head.returncode != 0:
        return "not a git checkout"
    dirty = subprocess.run([*git, "diff", "--quiet", "HEAD"], check=False).returncode != 0
    return head.stdout.strip() + ("+changes" if dirty else "")


def compare(checkouts: list[Path], n: int, repeats: int, rounds: int) -> dict:
    """Every checkout timed once per round, in order, for ``rounds`` rounds."""
    times: list[list[float]] = [[] for _ in checkouts]
    for r in range(rounds):
        for c, t in zip(checkouts, times, strict=True):
            t.append(time_checkout(c, n, repeats))
            print(f"round {r + 1}/{rounds}  {c}: {t[-1]:.3f} s", flush=True)
    medians = [float(np.median(t)) for t in times]
    return {
        "rows": n,
        "repeats": repeats,
        "rounds": rounds,
        "checkouts": [
            {
                "checkout": str(c),
                "commit": describe(c),
                "median_s": m,
                "rounds_s": t,
                "ratio_to_first": m / medians[0],
            }
            for c, m, t in zip(checkouts, medians, times, strict=True)
        ],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "checkouts", nargs="+", type=Path, help="folders of checkouts of this project (the first: the reference)"
    )
    p.add_argument("--num-envs", type=int, default=1024, help="rows of the vector env (default 1024)")
    p.add_argument("--repeats", type=int, default=9, help="resets timed per round and checkout (median; default 9)")
    p.add_argument("--rounds", type=int, default=3, help="rounds over all the checkouts (default 3)")
    p.add_argument("--json", help="write the figures here")
    args = p.parse_args(argv)
    for c in args.checkouts:
        if not (c / "benchmarks" / "throughput.py").is_file():
            p.error(f"{c} is not a checkout of this project (no benchmarks/throughput.py)")
    if min(args.num_envs, args.repeats, args.rounds) < 1:
        p.error("--num-envs, --repeats and --rounds must be positive")
    result = compare([c.resolve() for c in args.checkouts], args.num_envs, args.repeats, args.rounds)
    for row in result["checkouts"]:
        print(f"{row['commit']} ({row['checkout']}): {row['median_s']:.3f} s (×{row['ratio_to_first']:.2f} the first)")
    if args.json:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
