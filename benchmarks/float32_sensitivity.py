"""How much an agent's figures move with float32 rounding alone: the same network, the same episodes, inferred in
blocks of the evaluation's rows or one row at a time.

A matrix product's rounding depends on how many rows it multiplies at once (BLAS blocks the sums differently), so
two valid float32 evaluations of one agent differ in the last bits of its actions; through a closed loop at 10 kHz
those bits can grow. ``mrdamper evaluate`` fixes the blocking (each env's rows on their own,
``AgentPolicy.infer_in_blocks``), so its numbers repeat; this benchmark shows what another blocking gives: per
agent and default scenario, RMSE and max |e| (N, after 0.1 s, mean over ``--seeds`` episodes) with the seeds'
rows inferred together and one by one, and the largest relative change.

    python benchmarks/float32_sensitivity.py --agents dagger,residual-td3 --seeds 10 --json results/float32.json
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mr_env
from controllers.registry import make_policy
from mr_env.results import write_json
from mr_env.rollout import episode_metrics, run_policy
from mrdamper.scenarios import DEFAULTS, Scenario

#: the two blockings compared: every seed's row in one product, and one product per row
BLOCKINGS = {"together": None, "one by one": 1}


def sensitivity(agent: str, scenario: Scenario, seeds: int, duration: float = 1.5) -> dict[str, dict[str, float]]:
    """RMSE and max |e| (N) of ``agent`` on ``scenario`` under each of :data:`BLOCKINGS`."""
    out = {}
    for label, rows in BLOCKINGS.items():
        venv = gym.make_vec(mr_env.ENV_ID, num_envs=seeds, **scenario.env_kwargs(duration))
        policy = make_policy(agent, venv)
        policy.infer_in_blocks(rows)
        metrics = episode_metrics(run_policy(venv, policy), 0.1, venv.current_max)
        venv.close()
        out[label] = {k: float(np.mean([m[k] for m in metrics])) for k in ("rmse", "max_error")}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", default="dagger,residual-td3", help="shipped agents (comma-separated)")
    parser.add_argument("--seeds", type=int, default=10, help="episodes per scenario (default 10)")
    parser.add_argument("--json", type=Path, help="also write the table to this JSON file")
    args = parser.parse_args(argv)
    if args.seeds < 2:
        raise SystemExit("--seeds must be at least 2 (one row alone has one blocking)")
    names = [a for a in args.agents.split(",") if a]
    scenarios = [
        Scenario(p, r, e, DEFAULTS["disturbances"], DEFAULTS["variations"])
        for p, r, e in itertools.product(*(DEFAULTS[k].split(",") for k in ("plants", "references", "excitations")))
    ]
    table: dict[str, dict[str, Any]] = {}
    print("| agent | scenario | RMSE together → one by one (N) | max abs(e) together → one by one (N) |")
    print("|---|---|---|---|")
    for agent in names:
        for sc in scenarios:
            cell = sensitivity(agent, sc, args.seeds)
            table.setdefault(agent, {})[sc.name] = cell
            a, b = cell["together"], cell["one by one"]
            print(f"| {agent} | {sc.name} | {a['rmse']:.2f} → {b['rmse']:.2f} | {a['max_error']:.1f} → "
                  f"{b['max_error']:.1f} |")  # fmt: skip
    change = {
        agent: {
            k: max(abs(c["one by one"][k] / c["together"][k] - 1) for c in cells.values())
            for k in ("rmse", "max_error")
        }
        for agent, cells in table.items()
    }
    for agent, c in change.items():
        print(f"{agent}: largest relative change RMSE {c['rmse']:.1%}, max |e| {c['max_error']:.1%}")
    if args.json:
        write_json(args.json, {"seeds": args.seeds, "table": table, "largest_relative_change": change}, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
