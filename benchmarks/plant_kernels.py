"""The compiled plant kernels (:mod:`mr_env.plants.kernels`) against the NumPy code they replaced, in one run.

Two recurrences of the Hammerstein plant that a training-mix episode runs for every row (random motion: no shared
memory), at ``--num-envs`` rows (default 1024) and 16 hysteresis units per row:

* **the hysteresis units' step** (``hysteresis_step``): µs per sample of the whole batch, the NumPy ufunc version
  (``tests/plant_oracle.py``) against the two kernels with NumPy's ``tanh`` between them, median of repeats;
* **the forces along a window** of the memory (``HammersteinPlant.forced_from_memory``: coil lag, gated output,
  plant variation, δ, G(s)): ms per window of ``--window`` samples (the episode's largest, 4096), a constant
  current and a filtered one, NumPy + ``scipy.signal.lfilter`` against one kernel pass.

Both are checked bitwise equal on the timed data (the compiled code must not move a trajectory), and the first
call's compile (or load from Numba's on-disk cache) is timed on its own. And why the units' step keeps NumPy's
``tanh`` between two compiled passes: ``tanh`` of 10⁷ draws of N(0, 2²) by NumPy (its SIMD loop) and by compiled
code (libm's, what ``math.tanh`` in a kernel calls), ns per value, and how many values differ and by how many ulp.

    python benchmarks/plant_kernels.py --json docs/results/plant_kernels.json
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the NumPy oracle lives with the tests
from plant_oracle import forced_from_memory as numpy_forced  # noqa: E402
from plant_oracle import hysteresis_step as numpy_step  # noqa: E402

from mr_env.plants import HammersteinPlant  # noqa: E402
from mr_env.plants.hysteresis import HysteresisWork, hysteresis_step  # noqa: E402
from mr_env.results import write_json  # noqa: E402

TS = 1e-4


def median_time(fn, repeats: int) -> float:
    """Median seconds of ``repeats`` calls of ``fn()``."""
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return float(np.median(runs))


@njit(cache=True)
def _libm_tanh(a, out):  # pragma: no cover - compiled
    for i in range(a.size):
        out[i] = math.tanh(a[i])


def tanh_compared(size: int, repeats: int) -> dict:
    """NumPy's ``tanh`` against libm's (compiled): ns per value, the fraction of values that differ, the most ulp."""
    a = np.random.default_rng(2).normal(0.0, 2.0, size)
    ours, theirs = np.empty_like(a), np.empty_like(a)
    _libm_tanh(a, ours)  # compile (or load), and both outputs' pages mapped, before timing
    np.tanh(a, out=theirs)
    t_np = median_time(lambda: np.tanh(a, out=theirs), repeats) / size * 1e9
    t_libm = median_time(lambda: _libm_tanh(a, ours), repeats) / size * 1e9
    ulp = np.abs(ours.view(np.int64) - theirs.view(np.int64))  # same sign: the distance in representable values
    return {"numpy_ns_per_value": t_np, "libm_ns_per_value": t_libm, "ratio": t_libm / t_np,
            "fraction_differing": float(np.mean(ulp > 0)), "max_ulp": int(ulp.max()), "values": size}  # fmt: skip


def units(plant: HammersteinPlant, n: int, steps: int, repeats: int) -> dict:
    """µs per batched sample of the units, NumPy against compiled, over ``steps`` samples of random motion."""
    m = plant.model
    k, b, H = m.kappa, m.beta, m.n_hidden
    v = np.random.default_rng(0).normal(0.0, 0.3, (steps, n, 1))
    work = HysteresisWork((n, H), k, b, TS)

    def run(step):
        z = np.zeros((n, H))
        for vk in v:
            z = step(z, vk)
        return z

    compiled = lambda z, vk: hysteresis_step(z, vk, k, b, TS, work=work)  # noqa: E731
    reference = lambda z, vk: numpy_step(z, vk, k, b, TS)  # noqa: E731
    same = bool(np.array_equal(run(compiled), run(reference)))
    t_np, t_c = (median_time(lambda f=f: run(f), repeats) / steps * 1e6 for f in (reference, compiled))
    return {"numpy_us_per_sample": t_np, "compiled_us_per_sample": t_c, "ratio": t_c / t_np, "bitwise": same}


def forces(plant: HammersteinPlant, n: int, window: int, repeats: int) -> dict:
    """ms per window of forces for a constant current (2 A) and a filtered one, NumPy against compiled."""
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.normal(0.0, 2e-4, (window, n)), axis=0)
    coef = plant.memory(x, np.gradient(x, TS, axis=0))
    delta, scales = rng.normal(0.0, 20.0, (window, n)), rng.uniform(0.8, 1.2, (n, 2))
    out = {}
    for name, current in (("constant current", 2.0), ("filtered current", rng.uniform(0.0, 2.0, (window, n)))):

        def call(f, current=current):
            lag, block = np.zeros((1, n)), np.zeros((2, n))
            return f(coef, current, delta, scales, 0, lag, block), lag, block

        compiled = plant.forced_from_memory
        reference = lambda *a: numpy_forced(plant, *a)  # noqa: E731
        same = all(np.array_equal(p, q) for p, q in zip(call(compiled), call(reference), strict=True))
        t_np, t_c = (median_time(lambda f=f: call(f), repeats) * 1e3 for f in (reference, compiled))
        out[name] = {"numpy_ms_per_window": t_np, "compiled_ms_per_window": t_c, "ratio": t_c / t_np, "bitwise": same}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=1024, help="rows of the batch (default 1024)")
    parser.add_argument("--steps", type=int, default=500, help="samples of the units' run timed (default 500)")
    parser.add_argument("--window", type=int, default=4096, help="samples of a force window (default 4096)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats; the median is reported (default 5)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args(argv)
    for name in ("num_envs", "steps", "window", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be a positive integer, got {getattr(args, name)}")
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")
    plant = HammersteinPlant(TS)
    t0 = time.perf_counter()  # the kernels' first calls: compiled, or loaded from Numba's cache
    units(plant, 2, 2, 1)
    forces(plant, 2, 8, 1)
    first_call = time.perf_counter() - t0
    result = {
        "num_envs": args.num_envs,
        "hidden_units": plant.model.n_hidden,
        "hysteresis_step": units(plant, args.num_envs, args.steps, args.repeats),
        "forced_from_memory": forces(plant, args.num_envs, args.window, args.repeats),
        "window": args.window,
        "tanh": tanh_compared(10_000_000, args.repeats),
        "first_calls_s": first_call,
        "repeats": args.repeats,
    }
    h = result["hysteresis_step"]
    print(f"first calls of the kernels (compile or cache load, with the tiny runs): {first_call:.2f} s")
    print(
        f"hysteresis units, {args.num_envs} rows: NumPy {h['numpy_us_per_sample']:.1f} µs/sample, compiled "
        f"{h['compiled_us_per_sample']:.1f} µs/sample, ratio {h['ratio']:.2f}, bitwise {h['bitwise']}"
    )
    th = result["tanh"]
    print(
        f"tanh of {th['values']} values: NumPy {th['numpy_ns_per_value']:.2f} ns, libm (compiled) "
        f"{th['libm_ns_per_value']:.2f} ns, ratio {th['ratio']:.1f}; {th['fraction_differing']:.1%} differ, "
        f"by at most {th['max_ulp']} ulp"
    )
    for name, f in result["forced_from_memory"].items():
        print(
            f"forces along {args.window} samples × {args.num_envs} rows, {name}: NumPy {f['numpy_ms_per_window']:.1f}"
            f" ms, compiled {f['compiled_ms_per_window']:.1f} ms, ratio {f['ratio']:.2f}, bitwise {f['bitwise']}"
        )
    if args.json:
        write_json(args.json, result)
    ok = h["bitwise"] and all(f["bitwise"] for f in result["forced_from_memory"].values())
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
