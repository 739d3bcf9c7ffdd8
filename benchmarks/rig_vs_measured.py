"""The virtual rig against the 30 measured tests: per-test and overall normalised RMSE of the force.

Each measured test (data/utfsm-sine-tests) drives the rig with its own displacement, velocity (linearly
interpolated between samples) and constant nominal current, from rest (z = 0, effective current =
the nominal one). Two normalisations of RMSE(F_rig - F_measured), both printed:

- ``nrmse`` = RMSE / max|F_measured| per test; "overall" is its mean over the tests. This is the figure
  RIG.md's "normalised RMSE 0.12 over all tests" matches.
- ``nrmse_rms`` = RMSE / RMS(F_measured) (= RMSE/std, the forces being zero-mean); "pooled" is
  sqrt(Σe² / ΣF²) over every sample of every test. Stricter: about 0.15 for this parameter set.

``--warmup`` leaves the first seconds of each test (the rig's start from rest) out of the error.

Tests of one sample time are simulated as one batch (padded to the longest by holding the last sample).

    python benchmarks/rig_vs_measured.py [--data DIR] [--method rk4|lsoda] [--warmup S] [--json PATH]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mr_env.identification.data import DamperTest  # noqa: E402
from mr_env.identification.utfsm import UTFSM_DIR, read_utfsm  # noqa: E402
from mr_env.metrics import rmse  # noqa: E402
from mr_env.plants.rig import BoucWenParams  # noqa: E402
from mr_env.plants.rig_simulation import simulate  # noqa: E402
from mr_env.results import write_json  # noqa: E402

#: The measured tests: the 30 shipped with the package (mr_env/data/utfsm-sine-tests)
DEFAULT_DATA = UTFSM_DIR


def rig_forces(tests: list[DamperTest], params: BoucWenParams | None = None, method: str = "rk4") -> list[np.ndarray]:
    """The rig's force (N) for each measured test, batching tests of equal sample time."""
    out: list[np.ndarray | None] = [None] * len(tests)
    groups: dict[float, list[int]] = {}
    for k, t in enumerate(tests):
        groups.setdefault(round(t.ts, 9), []).append(k)
    for ts, idx in groups.items():
        T = max(len(tests[k]) for k in idx)

        def padded(col: str, idx=idx, T=T) -> np.ndarray:
            a = [getattr(tests[k], col) for k in idx]
            return np.stack([np.pad(c, (0, T - len(c)), mode="edge") for c in a], axis=1)

        current = padded("current")
        force = simulate(ts * np.arange(T), padded("x"), padded("v"), current, params, method, u0=current[0])
        for j, k in enumerate(idx):
            out[k] = force[: len(tests[k]), j]
    return out  # type: ignore[return-value]


def compare(tests: list[DamperTest], forces: list[np.ndarray], warmup: float = 0.0) -> dict:
    """Per-test and overall error figures (N and normalised)."""
    rows, err2, ref2 = [], 0.0, 0.0
    for test, f in zip(tests, forces, strict=True):
        m = test.t - test.t[0] >= warmup
        e = f[m] - test.force[m]
        peak = float(np.max(np.abs(test.force[m])))
        rows.append(
            {
                "test": test.name,
                "amplitude_mm": test.meta["amplitude"] * 1e3,
                "frequency_hz": test.meta["frequency"],
                "current_a": test.meta["nominal_current"],
                "max_velocity_mps": float(np.max(np.abs(test.v))),
                "samples": int(m.sum()),
                "rmse_n": rmse(e),
                "nrmse": rmse(e) / peak,
                "nrmse_rms": rmse(e) / rmse(test.force[m]),
                "peak_measured_n": peak,
                "peak_rig_n": float(np.max(np.abs(f[m]))),
            }
        )
        err2 += float(np.sum(e * e))
        ref2 += float(np.sum(test.force[m] ** 2))
    return {
        "tests": rows,
        "overall_nrmse": float(np.mean([r["nrmse"] for r in rows])),
        "pooled_nrmse_rms": (err2 / ref2) ** 0.5,
        "warmup_s": warmup,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help="folder of measured tests (default: %(default)s)")
    p.add_argument("--method", choices=("rk4", "lsoda"), default="rk4", help="rig integrator (default rk4)")
    p.add_argument("--warmup", type=float, default=0.0, help="seconds at each test's start left out of the error")
    p.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    args = p.parse_args(argv)

    tests = read_utfsm(args.data)
    t0 = time.perf_counter()
    forces = rig_forces(tests, method=args.method)
    elapsed = time.perf_counter() - t0
    res = compare(tests, forces, args.warmup)
    res.update(method=args.method, elapsed_s=elapsed, data=str(args.data))

    head = ("test", "v_max m/s", "I A", "RMSE N", "NRMSE", "/RMS", "peak meas", "peak rig")
    print(f"{head[0]:<18}" + "".join(f"{h:>10}" for h in head[1:]))
    for r in res["tests"]:
        print(
            f"{r['test']:<18}{r['max_velocity_mps']:>10.3f}{r['current_a']:>10.2f}{r['rmse_n']:>10.1f}"
            f"{r['nrmse']:>10.3f}{r['nrmse_rms']:>10.3f}{r['peak_measured_n']:>10.0f}{r['peak_rig_n']:>10.0f}"
        )
    print(
        f"overall NRMSE (RMSE / peak |F|, mean over tests) {res['overall_nrmse']:.3f}; "
        f"pooled RMSE / RMS {res['pooled_nrmse_rms']:.3f}; {len(tests)} tests, warm-up {args.warmup:g} s "
        f"excluded, {args.method}, {elapsed:.1f} s"
    )
    if args.json:
        write_json(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
