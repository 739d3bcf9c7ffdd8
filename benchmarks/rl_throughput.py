"""Training speed of SB3 on our env against Pendulum-v1, same algorithm, hyperparameters and ``n_envs``, in one run.

* PPO: env-steps/s of ``PPO.learn`` on ``mrdamper train``'s env (the native vector env through
  :class:`mr_env.sb3.Sb3VecEnv`, action repeat 1, the shipped PPO hyperparameters) and on Pendulum-v1 with
  SB3's ``make_vec_env`` (DummyVecEnv); the ratio (goal ≥ 1.0).
* SAC: the same, and the share of SAC's wall time spent stepping the env.

Each is the median of ``--repeats`` runs, ours and Pendulum-v1 alternating, torch on ``--threads`` threads: on
a shared 2-core machine a single run pair's ratio varies by tens of percent (``ratio_per_run`` shows it), most
for SAC, whose wall time is its updates.

    python benchmarks/rl_throughput.py --json results/rl_throughput.json
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.envs import make_training_env
from agents.folders import algorithm
from agents.hyperparameters import load_hyperparams, split_hyperparams
from mr_env.results import write_json


class StepTimer(VecEnvWrapper):
    """Counts the wall time spent in ``reset`` and ``step`` (the env's share of training)."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self.spent = 0.0

    def reset(self):
        tic = time.perf_counter()
        out = self.venv.reset()
        self.spent += time.perf_counter() - tic
        return out

    def step_wait(self):
        tic = time.perf_counter()
        out = self.venv.step_wait()
        self.spent += time.perf_counter() - tic
        return out


def rate(algo: str, env: Any, steps: int) -> tuple[float, float]:
    """(env-steps/s, share of wall time in the env) of ``algo`` learning ``steps`` steps on ``env``."""
    cls = algorithm(algo)
    ours, kwargs = split_hyperparams(cls, load_hyperparams(algo))
    kwargs.pop("learning_starts", None)
    timed = StepTimer(env)
    model = cls(ours.get("policy", "MlpPolicy"), timed, seed=0, device="cpu", verbose=0, **kwargs)
    timed.spent = 0.0
    tic = time.perf_counter()
    model.learn(steps)  # includes the first reset, as every training run does
    wall = time.perf_counter() - tic
    return model.num_timesteps / wall, timed.spent / wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-envs", type=int, default=16, help="rows / envs (default 16)")
    parser.add_argument("--ppo-steps", type=int, default=65536, help="PPO env-steps per run (default 65536)")
    parser.add_argument("--sac-steps", type=int, default=4000, help="SAC env-steps per run (default 4000)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each, alternating; medians (default 3)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as training runs)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    out: dict[str, Any] = {"n_envs": args.n_envs, "repeats": args.repeats, "torch_threads": args.threads}
    print(
        f"SB3 training env-steps/s, n_envs = {args.n_envs}, the shipped hyperparameters, median of {args.repeats} "
        "runs of each, alternating"
    )
    for algo, steps in (("ppo", args.ppo_steps), ("sac", args.sac_steps)):
        runs = []
        for _ in range(args.repeats):  # alternating, so a slow spell of the machine hits both alike
            runs.append(
                (
                    *rate(algo, make_training_env(args.n_envs, 0, action_repeat=1), steps),
                    *rate(algo, make_vec_env("Pendulum-v1", n_envs=args.n_envs, seed=0), steps),
                )
            )
        ours, ours_env, pend, pend_env = (float(np.median(col)) for col in zip(*runs, strict=True))
        out[algo] = {
            "ours": ours,
            "pendulum": pend,
            "ratio": ours / pend,
            "ratio_per_run": [r[0] / r[2] for r in runs],
            "env_share": ours_env,
            "pendulum_env_share": pend_env,
        }
        goal = " (goal >= 1.0)" if algo == "ppo" else ""
        print(
            f"  {algo.upper()}: ours {ours:8.0f}, Pendulum-v1 {pend:8.0f}, ratio {ours / pend:.2f}{goal}; "
            f"time in the env {ours_env:.0%} (Pendulum {pend_env:.0%}); per run "
            + ", ".join(f"{r:.2f}" for r in out[algo]["ratio_per_run"])
        )
    if args.json:
        write_json(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
