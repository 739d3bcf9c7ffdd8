"""The cascade controller on the Hammerstein plant: the issue's accuracy target, where the error sits, and
the gain sweep behind the defaults; plus two checks of the shipped forward model the figures depend on.

* target: paper sine (2.5 kN, 8 Hz) made feasible, 0.131 m/s sine excitation, paper δ — RMSE of
  e = F*_feasible - F after 0.1 s below 40 N; also the RMSE away from the velocity reversals
  (|ẋ| > 10 % of its maximum) and the same at 0.524 m/s;
* gain sweep: c = m and ω_o of :class:`controllers.cascade.CascadePolicy` (defaults c = m = 2000 1/s,
  ω_o = 5000 rad/s; 6000/20000 is the linear-block tuning);
* model checks: the forward model's force with the piston at rest (0 A and 1 A), and the fraction of a
  reachable reference outside the 0 A / I_max band at I_max = 1 A and 2 A (identified on 0-1 A only).

    python benchmarks/cascade.py --json results/cascade.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import mr_env
from controllers.cascade import CascadePolicy
from controllers.evaluate import run_policy

TARGET_RMSE = 40.0  # N, the forward model's own accuracy (issue 4)
SETTLE = 0.1  # s


def cascade_errors(v_max: float = 0.131, **gains: float) -> dict[str, float]:
    """RMSE (N) after SETTLE, overall and away from velocity reversals, for one episode (seed 0)."""
    venv = gym.make_vec(mr_env.ENV_ID, num_envs=1, excitation_kwargs={"v_max": v_max})
    ep = run_policy(venv, CascadePolicy.from_env(venv, **gains))
    e = (ep.reference - ep.force)[:, 0]
    v = ep.velocity[:, 0]
    m = ep.t >= SETTLE
    away = m & (np.abs(v) > 0.1 * np.abs(v).max())
    return {
        "rmse": float(np.sqrt(np.mean(e[m] ** 2))),
        "rmse_away_from_reversals": float(np.sqrt(np.mean(e[away] ** 2))),
    }


def rest_force(current_frac: float) -> float:
    """Force (N) after 0.2 s at a constant current with the piston at rest (no excitation, no δ)."""
    env = gym.make(mr_env.ENV_ID, excitation="none", disturbance="none", duration=0.2)
    env.reset(seed=0)
    action = np.array([2.0 * current_frac - 1.0])
    info = {}
    for _ in range(env.unwrapped.n_steps):
        *_, info = env.step(action)
    return float(info["force"])


def reachable_infeasible(current_max: float) -> float:
    """Infeasible fraction of a reachable reference (seed 0, 1.5 s) at ``current_max`` (A)."""
    env = gym.make(mr_env.ENV_ID, reference="reachable", current_max=current_max)
    return float(env.reset(seed=0)[1]["infeasible_fraction"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args(argv)
    out: dict[str, object] = {}
    target = cascade_errors(0.131)
    fast = cascade_errors(0.524)
    out["target_0.131"], out["at_0.524"] = target, fast
    met = "met" if target["rmse"] < TARGET_RMSE else "NOT met"
    print("cascade, hammerstein, paper sine made feasible, paper δ (RMSE after 0.1 s, N)")
    print(
        f"  0.131 m/s: {target['rmse']:.1f} (target < {TARGET_RMSE:.0f}: {met}); "
        f"away from reversals {target['rmse_away_from_reversals']:.1f}"
    )
    print(f"  0.524 m/s: {fast['rmse']:.1f}; away from reversals {fast['rmse_away_from_reversals']:.1f}")
    print("\ngain sweep at 0.131 m/s (RMSE, N)\n  c = m    ω_o = 5000   ω_o = 20000")
    sweep = []
    for c in (500.0, 1000.0, 2000.0, 4000.0, 6000.0):
        row = [cascade_errors(0.131, c=c, m=c, omega_o=w)["rmse"] for w in (5000.0, 20000.0)]
        sweep.append({"c": c, "rmse_omega_5000": row[0], "rmse_omega_20000": row[1]})
        print(f"  {c:6.0f}   {row[0]:10.1f}   {row[1]:11.1f}")
    out["gain_sweep"] = sweep
    rest = {"0A": rest_force(0.0), "1A": rest_force(1.0)}
    infeasible = {"1A": reachable_infeasible(1.0), "2A": reachable_infeasible(2.0)}
    out["rest_force_N"], out["reachable_infeasible_fraction"] = rest, infeasible
    print(f"\nforward model, piston at rest: {rest['0A']:.0f} N at 0 A, {rest['1A']:.0f} N at 1 A (the rig: 0 N)")
    print(
        f"reachable reference outside the band: {infeasible['1A']:.2%} at I_max = 1 A, "
        f"{infeasible['2A']:.2%} at I_max = 2 A"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
