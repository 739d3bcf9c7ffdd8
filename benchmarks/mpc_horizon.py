"""How far ahead ``mpc-causal`` should plan: its horizon, measured on episodes apart from the reported ones.

``mpc-causal`` (:class:`controllers.mpc.CausalMpcPolicy`) fits its currents to a reference and a piston motion it
extrapolates to second order from the present samples. The longer the horizon, the further the extrapolation runs
from what will happen (an 8 Hz road motion turns by a radian in 20 ms), the shorter, the less of the coil lag's
(τ ≈ 5.3 ms) consequences the plan sees. Each horizon runs on the scenarios of ``benchmarks/limits.py`` with the
episodes of reset seed :data:`SELECTION_SEED` (the road's and the reachable reference's realisations differ from
the reported ones; the paper's sine tests are the same deterministic episodes), beside the cascade and ``mpc``
with its 20 ms of true preview at two horizons: RMSE (N) after 0.1 s, mean over the seeds, and the geometric mean
over the Hammerstein sine scenarios relative to the shipped horizon's.

    python benchmarks/mpc_horizon.py --json docs/results/mpc_horizon.json     # 2 seeds, several minutes
"""

from __future__ import annotations

from typing import Any

import numpy as np
from limits import PREVIEW, scenario_main  # (benchmarks/: the folder of the script run)

from controllers.cascade import CascadePolicy
from controllers.mpc import CAUSAL_HORIZON, CausalMpcPolicy, MpcPolicy
from mr_env.rollout import episode_metrics, run_policy
from mrdamper.evaluate import Scenario

#: the reset seed of the episodes the horizon is chosen on (the reported tables use 0)
SELECTION_SEED = 100
#: mpc-causal's horizons (s), on its 1 ms blocks
HORIZONS = (0.006, 0.008, 0.01, 0.012, 0.015, 0.02)
#: mpc (with preview) at its shipped 20 ms and at 10 ms
MPC_HORIZONS = (0.01, 0.02)


def label(horizon: float, causal: bool = True) -> str:
    return f"{'mpc-causal' if causal else 'mpc'} {1e3 * horizon:g} ms"


def measure(scenario: Scenario, seeds: int, duration: float) -> dict[str, Any]:
    """The cascade, every horizon of ``mpc-causal`` and ``mpc``'s two on ``seeds`` episodes: RMSE (N) per seed."""
    import gymnasium as gym

    import mr_env

    venv = gym.make_vec(mr_env.ENV_ID, num_envs=seeds, preview=PREVIEW, **scenario.env_kwargs(duration))

    def rmse(policy: Any) -> list[float]:
        return [r["rmse"] for r in episode_metrics(run_policy(venv, policy, SELECTION_SEED), 0.1, venv.current_max)]

    out = {"scenario": scenario.name, "rmse": {"cascade": rmse(CascadePolicy.from_env(venv))}}
    for h in HORIZONS:
        out["rmse"][label(h)] = rmse(CausalMpcPolicy.from_env(venv, horizon=h))
    for h in MPC_HORIZONS:
        out["rmse"][label(h, causal=False)] = rmse(MpcPolicy.from_env(venv, horizon=h))
    venv.close()
    return out


def report(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Means per scenario, printed; each column's geometric mean over the Hammerstein sine scenarios ÷ the shipped
    horizon's."""
    labels = list(results[0]["rmse"])
    rows = [{**r, "mean_rmse": {k: float(np.mean(v)) for k, v in r["rmse"].items()}} for r in results]
    ham = [row for row in rows if row["scenario"].startswith("hammerstein/sine/")]
    shipped = label(CAUSAL_HORIZON)
    geo = {}
    if ham:
        for k in labels:
            logs = [np.log(row["mean_rmse"][k] / row["mean_rmse"][shipped]) for row in ham]
            geo[k] = float(np.exp(np.mean(logs)))
    print(f"RMSE after 0.1 s (N), mean over the seeds of reset seed {SELECTION_SEED}")
    print(f"{'scenario':42s} " + " ".join(f"{k:>16s}" for k in labels))
    for row in rows:
        print(f"{row['scenario']:42s} " + " ".join(f"{row['mean_rmse'][k]:16.1f}" for k in labels))
    if geo:
        print(f"{'hammerstein sine, geometric mean ÷ ' + shipped:42s} " + " ".join(f"{geo[k]:16.3f}" for k in labels))
    return {"selection_seed": SELECTION_SEED, "shipped": shipped, "rows": rows, "geomean_hammerstein_sine": geo}


def main(argv: list[str] | None = None) -> int:
    return scenario_main(argv, __doc__, measure, report, "mpc horizon")


if __name__ == "__main__":
    raise SystemExit(main())
