"""A loaded agent's network in NumPy (``agents.actor.numpy_actor``) against SB3's ``predict``, same run.

    python benchmarks/agent_inference.py --json results/agent_inference.json

For each shipped agent named (default ``dagger``, ``residual-td3``): µs per call of the deterministic action on
normalised stacked observations at batch sizes 2 (``mrdamper evaluate``'s default seeds) and 1024, both ways,
their ratio, and the largest difference between the two actions. Then the seconds ``AgentPolicy.load`` of those
agents takes in a fresh process, from their folders as shipped (with ``actor.npz``) and from copies without it
(the zip and SB3), and whether torch was imported.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mr_env  # noqa: E402, F401
from agents.actor import numpy_actor  # noqa: E402
from agents.policy import AgentPolicy  # noqa: E402
from agents.shipped import TRAINED  # noqa: E402


def per_call_us(fn, obs: np.ndarray, repeats: int) -> float:
    fn(obs)  # warm up
    tic = time.perf_counter()
    for _ in range(repeats):
        fn(obs)
    return (time.perf_counter() - tic) / repeats * 1e6


_LOAD = (
    "import sys, time, gymnasium as gym, mr_env; from agents.policy import AgentPolicy; "
    "env = gym.make('MRDamperForceTracking-v1', duration=0.01); t = time.perf_counter(); "
    "[AgentPolicy.load(f, env, trust=True) for f in sys.argv[1:]]; "  # the shipped agents (a zip where no actor.npz)
    "print(time.perf_counter() - t, 'torch' in sys.modules)"
)


def load_seconds(folders: list[Path]) -> tuple[float, bool]:
    """Seconds to load the agents in ``folders`` in a fresh process (imports included), and whether torch was."""
    out = subprocess.run([sys.executable, "-c", _LOAD, *map(str, folders)], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parents[1]).stdout.split()  # fmt: skip
    return float(out[0]), out[1] == "True"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", default="dagger,residual-td3", help="shipped agents (comma-separated)")
    parser.add_argument("--repeats", type=int, default=2000, help="calls per measurement (default 2000)")
    parser.add_argument("--json", type=Path, help="write the figures as JSON")
    args = parser.parse_args(argv)
    env = gym.make("MRDamperForceTracking-v1", duration=0.01)
    rows = []
    for name in args.agents.split(","):
        policy = AgentPolicy.load(TRAINED / name, env, trust=True)  # the shipped agent's SB3 model, from its zip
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
    names = args.agents.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        bare = []
        for name in names:  # the same agents without their actor file: loaded from the zip with SB3
            shutil.copytree(TRAINED / name, Path(tmp) / name, ignore=shutil.ignore_patterns("actor.npz"))
            bare.append(Path(tmp) / name)
        loads = {"actor_file": load_seconds([TRAINED / n for n in names]), "zip": load_seconds(bare)}
    for way, (seconds, torch) in loads.items():
        print(f"load {', '.join(names)} in a fresh process from {way}: {seconds:.3f} s (torch imported: {torch})")
    if args.json:
        from mr_env.results import write_json

        load = {way: {"seconds": s, "torch_imported": t} for way, (s, t) in loads.items()}
        write_json(args.json, {"rows": rows, "repeats": args.repeats, "load": load})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
