"""Wall time of ``mrdamper evaluate`` with its defaults (the README's main job), by how it is run, in one run.

The defaults: every default policy (the model-based ones, the oracle and the shipped agents) on 8 scenarios
(hammerstein, rig × sine, reachable × sine-0.131, road; the paper's δ), 2 seeds, 1.5 s (15 000 steps). Each
configuration runs :func:`mrdamper.evaluate.evaluate` in this process (the CLI's work without imports, tables
and plots):

* ``one process, each policy on its own``: ``jobs=1, pool=False`` (how 0.2.0 ran it);
* ``one process, pooled controllers``: ``jobs=1``, the cascade and the residual agents' cascade bases as one call
  per step (:class:`mrdamper.pooling.PolicyPool`);
* ``N processes, pooled controllers``: ``jobs=N`` (the CLI's default: the CPUs), the policies split across
  processes.

Every configuration must give the same figures (all but the compute-time column), bitwise; the script checks it
and fails otherwise. Reported per configuration: wall time, CPU time (this process and its children) and the
ratio to the first configuration's wall time, measured one after the other on the same machine; and the whole
CLI (``mrdamper evaluate --out DIR``, a fresh process: imports, tables, CSV/JSON and plots) with its defaults,
once as it runs (Numba's on-disk cache of the compiled kernels filled) and once with an empty cache, as on a fresh
install (every kernel the run uses compiled in it). Target: the CLI ≤ 60 s on a 2-core machine, JIT included.

Where the time goes, from the last configuration: each process's wall time (``evaluate(timings=)``), split into
its policies' own compute (each policy's measured ``policy_us`` × steps × its rows; a pooled controller's time is
shared by the rows it serves) and the rest of the part (the envs' steps, the episodes' series, the batch's
bookkeeping, building the policies).

    python benchmarks/evaluate_speed.py --json docs/results/evaluate_speed.json
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from mr_env.env_config import EnvConfig
from mr_env.results import write_json
from mr_env.rollout import METRICS
from mrdamper.evaluate import Scenario, default_policies, evaluate
from mrdamper.evaluate_cli import add_arguments, scenarios_from
from mrdamper.scheduling import default_jobs


def _cpu() -> float:
    """CPU seconds (user + system) of this process and its waited-for children so far."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _figures(rows: list[dict[str, Any]]) -> list[tuple]:
    keys = [k for k in METRICS if k != "policy_us"]
    return [(r["scenario"], r["policy"], *(r[k] for k in keys), *(r[k + "_std"] for k in keys)) for r in rows]


def default_scenarios() -> list[Scenario]:
    """The scenarios of ``mrdamper evaluate`` with no arguments."""
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return scenarios_from(parser.parse_args([]))


SEEDS, DURATION, SETTLE = 2, 1.5, 0.1


def time_config(jobs: int, pool: bool) -> dict[str, Any]:
    """One evaluation of the defaults: wall and CPU seconds, its figures, and where each part's time went."""
    cpu, tic = _cpu(), time.perf_counter()
    timings: dict[str, Any] = {}
    with threadpool_limits(1, user_api="blas"):
        scenarios, policies = default_scenarios(), default_policies()
        rows, _ = evaluate(
            scenarios, policies, {}, SEEDS, DURATION, SETTLE, progress=True, jobs=jobs, pool=pool, timings=timings
        )
    wall = time.perf_counter() - tic
    return {"wall_s": wall, "cpu_s": _cpu() - cpu, "figures": _figures(rows), "parts": breakdown(rows, timings)}


def breakdown(rows: list[dict[str, Any]], timings: dict[str, Any]) -> list[dict[str, Any]]:
    """Per part: its wall time, its policies' compute (s) and the rest (s)."""
    steps = EnvConfig(duration=DURATION).n_steps  # every default scenario's episode length
    compute: dict[str, float] = {}
    for r in rows:  # policy_us: µs per step and row, the row's share of what its policy (or pool) spent
        compute[r["policy"]] = compute.get(r["policy"], 0.0) + r["policy_us"] * 1e-6 * steps * r["seeds"]
    out = []
    for part in timings["parts"]:
        own = {name: compute[name] for name in part["policies"]}
        out.append({**part, "policy_s": own, "rest_s": part["wall_s"] - sum(own.values())})
    return out


def time_cli(cold_jit: bool = False) -> float:
    """Wall seconds of ``mrdamper evaluate --out DIR --quiet`` in a fresh process (its defaults); ``cold_jit``: with
    an empty Numba cache (``NUMBA_CACHE_DIR`` a new folder), so every kernel the run uses is compiled in it, as
    on a fresh install."""
    with tempfile.TemporaryDirectory() as out, tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
        if cold_jit:
            env["NUMBA_CACHE_DIR"] = cache
        tic = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "mrdamper", "evaluate", "--out", out, "--quiet"],
            check=True,
            stdout=subprocess.DEVNULL,
            env=env,
        )
        return time.perf_counter() - tic


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--jobs", type=int, default=default_jobs(), help=f"processes of the last configuration "
                   f"(default: the CPUs, here {default_jobs()})")  # fmt: skip
    p.add_argument("--no-cli", action="store_true", help="skip timing the CLI in a fresh process")
    p.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error("--jobs must be at least 1")
    configs = [
        ("one process, each policy on its own", 1, False),
        ("one process, pooled controllers", 1, True),
        (f"{args.jobs} processes, pooled controllers", args.jobs, True),
    ]
    runs = []
    for label, jobs, pool in configs:
        print(f"{label} ...", file=sys.stderr, flush=True)
        runs.append({"configuration": label, "jobs": jobs, "pool": pool, **time_config(jobs, pool)})
    same = all(r["figures"] == runs[0]["figures"] for r in runs)
    base = runs[0]["wall_s"]
    print(f"\n{'configuration':<40} {'wall (s)':>9} {'CPU (s)':>9} {'× first':>8}")
    for r in runs:
        r["ratio"] = r["wall_s"] / base
        print(f"{r['configuration']:<40} {r['wall_s']:9.1f} {r['cpu_s']:9.1f} {r['ratio']:8.2f}")
    print(f"same figures in every configuration (bitwise): {same}")
    print(f"\nwhere the time goes ({runs[-1]['configuration']}):")
    for j, part in enumerate(runs[-1]["parts"]):
        policies = ", ".join(f"{n} {t:.1f}" for n, t in sorted(part["policy_s"].items(), key=lambda x: -x[1]))
        print(f"process {j}: {part['wall_s']:.1f} s = policies {sum(part['policy_s'].values()):.1f} s ({policies}) "
              f"+ envs, episodes, bookkeeping {part['rest_s']:.1f} s")  # fmt: skip
    result: dict[str, Any] = {
        "configurations": [{k: v for k, v in r.items() if k not in ("figures", "parts")} for r in runs],
        "parts": runs[-1]["parts"],
        "same_figures": same,
        "rows": len(runs[0]["figures"]),
        "cpus": default_jobs(),
    }
    if not args.no_cli:
        result["cli_wall_s"] = time_cli()
        result["cli_cold_jit_wall_s"] = time_cli(cold_jit=True)
        print(f"mrdamper evaluate (defaults, jobs {default_jobs()}, fresh process, with plots): "
              f"{result['cli_wall_s']:.1f} s, with an empty Numba cache {result['cli_cold_jit_wall_s']:.1f} s "
              "(target <= 60 s)")  # fmt: skip
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
