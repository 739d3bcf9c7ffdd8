"""Env step throughput of MRDamperForceTracking-v0 beside Gymnasium's Pendulum-v1, in the same run.

Prints µs/step for each env (median of repeats, through ``gymnasium.make`` so both carry the same
wrappers) and the ratio ours / Pendulum (below 1 means faster). Writes JSON with ``--json``.

    python benchmarks/throughput.py --steps 20000 --repeats 5 --json results/throughput.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import mr_env


def time_env(env_id: str, steps: int, repeats: int, **kwargs) -> float:
    """Median µs per ``env.step`` over ``repeats`` runs of ``steps`` steps (resets excluded)."""
    env = gym.make(env_id, **kwargs)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    env.reset(seed=0)
    runs = []
    for _ in range(repeats):
        done_steps, elapsed = 0, 0.0
        while done_steps < steps:
            t0 = time.perf_counter()
            n = 0
            while done_steps + n < steps:
                _, _, term, trunc, _ = env.step(action)
                n += 1
                if term or trunc:
                    break
            elapsed += time.perf_counter() - t0
            done_steps += n
            if done_steps < steps:
                env.reset()
        runs.append(elapsed / steps * 1e6)
    env.close()
    return float(np.median(runs))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20000, help="steps per repeat (default 20000)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats; the median is reported (default 5)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args(argv)

    pendulum = time_env("Pendulum-v1", args.steps, args.repeats)
    ours = time_env(mr_env.ENV_ID, args.steps, args.repeats, plant="linear", reference="sine", disturbance="paper")
    result = {
        "pendulum_us_per_step": pendulum,
        "mrdamper_linear_us_per_step": ours,
        "ratio_mrdamper_over_pendulum": ours / pendulum,
        "steps": args.steps,
        "repeats": args.repeats,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    print(f"{'env':<40} {'µs/step':>10}")
    print(f"{'Pendulum-v1':<40} {pendulum:>10.2f}")
    print(f"{mr_env.ENV_ID + ' (linear, sine, δ)':<40} {ours:>10.2f}")
    print(f"ratio MRDamper / Pendulum: {ours / pendulum:.2f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
