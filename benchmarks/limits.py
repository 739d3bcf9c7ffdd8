"""The physical limit of every scenario, and how close the controllers get to it.

For each scenario the limit is the best current sequence with the whole episode known (``oracle``,
:mod:`controllers.oracle`): a bound on the Hammerstein plant, where the model is the plant; on the rig it is the
identified model's optimal currents replayed open-loop — not a bound (a feedback controller can beat it), reported
as what it is. Beside it: ``mpc`` with 20 ms of preview (:mod:`controllers.mpc`), the ``cascade`` without preview
and ``clipped-optimal``, each as its RMSE after 0.1 s and its ratio to the limit of the same episodes, plus the
compute per 10 kHz sample of each (µs, measured in the same run: compare ratios, not absolute times).

Targets (issue 17): ``mpc`` ≤ 1.15× the limit on every hammerstein sine-reference scenario (four velocities and
the road), ≤ the cascade and ≤ clipped-optimal on every rig scenario; the cascade ≤ 1.4× the limit on the same
hammerstein scenarios; (issue 26) ``mpc-causal``, the same MPC without preview, ≤ 1.3× the limit there; the
limit of one 1.5 s scenario in ≤ 30 s; the MPC's compute goal ≤ 100 µs per sample.

    python benchmarks/limits.py --json docs/results/limits.json        # 2 seeds, about 5 min on 2 cores
    python benchmarks/limits.py --duration 0.5 --seeds 1                # a quick look
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from controllers.registry import make_policy
from mr_env.results import write_json
from mr_env.rollout import episode_metrics, run_policy
from mrdamper.evaluate import Scenario

SCENARIOS = [
    *(Scenario("hammerstein", "sine", e, "paper", "none") for e in ("sine-0.052", "sine-0.131", "sine-0.262")),
    *(Scenario("hammerstein", "sine", e, "paper", "none") for e in ("sine-0.524", "road")),
    *(Scenario("rig", r, e, "paper", "none") for r in ("sine", "reachable") for e in ("sine-0.131", "road")),
]
POLICIES = ("oracle", "mpc", "mpc-causal", "cascade", "clipped-optimal")
#: the preview every scenario's env carries (20 ms at 0.1 ms): only ``mpc`` reads it (``mpc-causal`` predicts its own)
PREVIEW = 200
TARGET_MPC = 1.15
TARGET_CASCADE = 1.4
#: issue 26: mpc without preview, its horizon predicted from the present samples
TARGET_MPC_CAUSAL = 1.3
TARGET_ORACLE_S = 30.0
GOAL_MPC_US = 100.0


def measure(scenario: Scenario, seeds: int, duration: float) -> dict[str, Any]:
    """Every policy on ``seeds`` episodes of ``scenario``: RMSE per seed, µs per sample, the limit's solve times."""
    import gymnasium as gym

    import mr_env

    venv = gym.make_vec(mr_env.ENV_ID, num_envs=seeds, preview=PREVIEW, **scenario.env_kwargs(duration))
    out: dict[str, Any] = {"scenario": scenario.name, "rmse": {}, "policy_us": {}}
    for name in POLICIES:
        policy = make_policy(name, venv)
        tic = time.perf_counter()
        ep = run_policy(venv, policy)
        wall = time.perf_counter() - tic
        rows = episode_metrics(ep, 0.1, venv.current_max)
        out["rmse"][name] = [r["rmse"] for r in rows]
        out["policy_us"][name] = rows[0]["policy_us"]
        if name == "oracle":
            sols = list(policy.solutions.values())
            out["limit_is_bound"] = bool(policy.is_bound)
            out["oracle"] = {
                "solve_s": [s.seconds for s in sols],
                "iterations": [s.iterations for s in sols],
                "kkt": [s.kkt for s in sols],
                "wall_s": wall,
            }
        if name == "mpc":
            out["mpc"] = {"solve_us": policy.mean_solve_us, "solves": policy.solves, "block": policy.block}
    venv.close()
    return out


def run(scenarios: list[Scenario], seeds: int, duration: float, jobs: int,
        measure_one: Callable[[Scenario, int, float], dict[str, Any]] = measure, desc: str = "limits",
        ) -> list[dict[str, Any]]:  # fmt: skip
    """``measure_one`` on every scenario, over ``jobs`` processes, with a progress bar."""
    from tqdm.auto import tqdm

    n = len(scenarios)
    with tqdm(total=n, desc=desc, unit="scenario", file=sys.stderr) as bar:
        results = []
        if jobs <= 1:
            for s in scenarios:  # (bar.update() returns True when it redraws: not an expression to chain)
                results.append(measure_one(s, seeds, duration))
                bar.update()
            return results
        with ProcessPoolExecutor(jobs) as pool:
            for r in pool.map(measure_one, scenarios, [seeds] * n, [duration] * n):
                results.append(r)
                bar.update()
        return results


def report(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Ratios to the limit, the targets met or not, printed; returned for the JSON."""
    rows, missed = [], []
    for r in results:
        rm = {p: float(np.mean(v)) for p, v in r["rmse"].items()}
        # the ratio of means over the same episodes (the limit of each episode is the bound of that episode)
        ratio = {p: rm[p] / rm["oracle"] if rm["oracle"] > 0 else float("inf") for p in POLICIES}
        checks = []
        sc = r["scenario"]
        if sc.startswith("hammerstein/sine/"):
            checks += [
                (f"mpc ≤ {TARGET_MPC}× limit", ratio["mpc"] <= TARGET_MPC),
                (f"cascade ≤ {TARGET_CASCADE}× limit", ratio["cascade"] <= TARGET_CASCADE),
                (f"mpc-causal ≤ {TARGET_MPC_CAUSAL}× limit", ratio["mpc-causal"] <= TARGET_MPC_CAUSAL),
            ]
        if sc.startswith("rig/"):
            checks += [
                ("mpc ≤ cascade", rm["mpc"] <= rm["cascade"]),
                ("mpc ≤ clipped-optimal", rm["mpc"] <= rm["clipped-optimal"]),
            ]
        checks.append((f"limit ≤ {TARGET_ORACLE_S:g} s", max(r["oracle"]["solve_s"] or [0.0]) <= TARGET_ORACLE_S))
        missed += [f"{sc}: {name}" for name, ok in checks if not ok]
        rows.append({**r, "mean_rmse": rm, "ratio_to_limit": ratio, "targets": dict(checks)})
    head = f"{'scenario':40s} {'limit':>14s} " + " ".join(f"{p:>22s}" for p in POLICIES[1:])
    print("RMSE after 0.1 s (N), mean over seeds; × = ratio to the limit of the same episodes")
    print(head + "\n" + "-" * len(head))
    for row in rows:
        kind = "bound" if row["limit_is_bound"] else "replay"
        cells = " ".join(f"{row['mean_rmse'][p]:9.1f} ({row['ratio_to_limit'][p]:6.2f}×)   " for p in POLICIES[1:])
        print(f"{row['scenario']:40s} {row['mean_rmse']['oracle']:7.1f} {kind:>6s} {cells}")
    us = {p: float(np.mean([r["policy_us"][p] for r in results])) for p in POLICIES}
    solve = [s for r in results for s in r["oracle"]["solve_s"]]
    print(
        "\ncompute per sample and env (µs, mean over scenarios): "
        + ", ".join(f"{p} {v:.1f}" for p, v in us.items())
        + f"; mpc / cascade = {us['mpc'] / us['cascade']:.1f}; goal mpc ≤ {GOAL_MPC_US:g} µs: "
        + ("met" if us["mpc"] <= GOAL_MPC_US else "NOT met")
    )
    print(f"limit: {max(solve):.1f} s for the slowest episode (target ≤ {TARGET_ORACLE_S:g} s)")
    print(f"targets missed: {len(missed)}")
    for m in missed:
        print(f"  {m}")
    return {"rows": rows, "policy_us": us, "oracle_max_solve_s": max(solve), "missed": missed}


def scenario_main(argv: list[str] | None, doc: str, measure_one: Callable[[Scenario, int, float], dict[str, Any]],
                  report_all: Callable[[list[dict[str, Any]]], dict[str, Any]], desc: str) -> int:  # fmt: skip
    """The command line this benchmark and those that measure its scenarios share: ``--seeds``, ``--duration``,
    ``--jobs``, ``--limit`` and ``--json``; ``report_all`` prints and returns the JSON's body."""
    p = argparse.ArgumentParser(description=doc.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, default=2, help="episodes per scenario (default 2)")
    p.add_argument("--duration", type=float, default=1.5, help="episode length in s (default 1.5)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--limit", type=int, default=None, help="only the first N scenarios")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    args = p.parse_args(argv)
    if args.seeds < 1 or args.duration <= 0.1 or args.jobs < 1:
        p.error("--seeds and --jobs must be >= 1 and --duration > 0.1 s (the metrics start at 0.1 s)")
    results = run(SCENARIOS[: args.limit], args.seeds, args.duration, args.jobs, measure_one, desc)
    out = {"seeds": args.seeds, "duration_s": args.duration, "preview_samples": PREVIEW, **report_all(results)}
    if args.json:
        write_json(args.json, out)
    return 0


def main(argv: list[str] | None = None) -> int:
    return scenario_main(argv, __doc__, measure, report, "limits")


if __name__ == "__main__":
    raise SystemExit(main())
