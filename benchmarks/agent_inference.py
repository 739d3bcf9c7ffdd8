"""A loaded agent's network in NumPy (``agents.policy.numpy_actor``) against SB3's ``predict``, same run.

    python benchmarks/agent_inference.py --json results/agent_inference.json

For each shipped agent named (default ``dagger``, ``residual-td3``): µs per call of the deterministic action on
normalised stacked observations at batch sizes 2 (``mrdamper evaluate``'s default seeds) and 1024, both ways,
their ratio, and the largest difference between the two actions.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mr_env  # noqa: E402, F401
from agents.policy import TRAINED, AgentPolicy, numpy_actor  # noqa: E402


def per_call_us(fn, obs: np.ndarray, repeats: int) -> float:
    fn(obs)  # warm up
    tic = time.perf_counter()
    for _ in range(repeats):
        fn(obs)
    return (time.perf_counter() - tic) / repeats * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", default="dagger,residual-td3", help="shipped agents (comma-separated)")
    parser.add_argument("--repeats", type=int, default=2000, help="calls per measurement (default 2000)")
    parser.add_argument("--json", type=Path, help="write the figures as JSON")
    args = parser.parse_args(argv)
    env = gym.make("MRDamperForceTracking-v0", duration=0.01)
    rows = []
    for name in args.agents.split(","):
        policy = AgentPolicy.load(TRAINED / name, env)
        fast = numpy_actor(policy.model)
        if fast is None:
            raise SystemExit(f"{name}: its network has no NumPy path")
        dim = policy.model.observation_space.shape[0]
        for n in (2, 1024):
            obs = np.random.default_rng(0).standard_normal((n, dim)).astype(np.float32)
            sb3 = per_call_us(lambda o, m=policy.model: m.predict(o, deterministic=True), obs, args.repeats)
            ours = per_call_us(fast, obs, args.repeats)
            diff = float(np.abs(fast(obs) - policy.model.predict(obs, deterministic=True)[0]).max())
            rows.append({"agent": name, "batch": n, "sb3_us": sb3, "numpy_us": ours, "ratio": ours / sb3,
                         "max_abs_diff": diff})  # fmt: skip
            print(f"{name:14s} batch {n:5d}: SB3 predict {sb3:8.1f} µs, NumPy {ours:8.1f} µs "
                  f"(ratio {ours / sb3:.3f}), largest action difference {diff:.1e}")  # fmt: skip
    if args.json:
        from mr_env.results import write_json

        write_json(args.json, {"rows": rows, "repeats": args.repeats})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
