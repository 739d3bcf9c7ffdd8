"""Whether ``mpc`` and ``mpc-causal`` should clip the reference they track to their own model's band.

On ``MRDamperForceTracking-v1`` the preview is the raw reference, most of which (84–85 % of the paper's sine
references) no current can reach. Tracking it as given lets the unreachable part pull the plan; clipping it to the
band the controller's own model predicts over the horizon (0 A or I_max held from the present state,
:meth:`controllers.mpc.MpcPolicy._project`) does not. The band is the controller's prediction, never the plant's.
Each controller runs both ways on the same episodes as ``benchmarks/limits.py`` (its scenarios, 20 ms of preview),
beside the limit of those episodes: RMSE (N) after 0.1 s, mean over the seeds, and the ratio to the limit.

    python benchmarks/mpc_projection.py --json docs/results/mpc_projection.json     # 2 seeds, a few minutes
"""

from __future__ import annotations

from typing import Any

import numpy as np
from limits import PREVIEW, scenario_main  # (benchmarks/: the folder of the script run)

from controllers.mpc import CausalMpcPolicy, MpcPolicy
from controllers.oracle import OraclePolicy
from mr_env.rollout import episode_metrics, run_policy
from mrdamper.evaluate import Scenario

#: (label, class, project): the shipped default of each is marked in the table
VARIANTS = (
    ("mpc, raw preview", MpcPolicy, False),
    ("mpc, projected", MpcPolicy, True),
    ("mpc-causal, raw", CausalMpcPolicy, False),
    ("mpc-causal, projected", CausalMpcPolicy, True),
)
DEFAULTS = {"mpc": "mpc, projected", "mpc-causal": "mpc-causal, raw"}


def measure(scenario: Scenario, seeds: int, duration: float) -> dict[str, Any]:
    """The limit and every variant on ``seeds`` episodes of ``scenario``: RMSE (N) per seed."""
    import gymnasium as gym

    import mr_env

    venv = gym.make_vec(mr_env.ENV_ID, num_envs=seeds, preview=PREVIEW, **scenario.env_kwargs(duration))

    def rmse(policy: Any) -> list[float]:
        return [r["rmse"] for r in episode_metrics(run_policy(venv, policy), 0.1, venv.current_max)]

    out = {"scenario": scenario.name, "rmse": {"limit": rmse(OraclePolicy(venv))}}
    for label, cls, project in VARIANTS:
        out["rmse"][label] = rmse(cls.from_env(venv, project=project))
    venv.close()
    return out


def report(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Means and ratios to the limit, printed; the geometric mean of the ratios over the Hammerstein scenarios."""
    labels = [v[0] for v in VARIANTS]
    rows = []
    for r in results:
        mean = {k: float(np.mean(v)) for k, v in r["rmse"].items()}
        rows.append({**r, "mean_rmse": mean, "ratio_to_limit": {k: mean[k] / mean["limit"] for k in labels}})
    ham = [row for row in rows if row["scenario"].startswith("hammerstein/")]
    geo = {k: float(np.exp(np.mean([np.log(row["ratio_to_limit"][k]) for row in ham]))) for k in labels} if ham else {}
    print("RMSE after 0.1 s (N), mean over seeds (× the limit of the same episodes)")
    print(f"{'scenario':42s} {'limit':>7s} " + " ".join(f"{k:>22s}" for k in labels))
    for row in rows:
        cells = " ".join(f"{row['mean_rmse'][k]:12.1f} ({row['ratio_to_limit'][k]:4.2f}×)" for k in labels)
        print(f"{row['scenario']:42s} {row['mean_rmse']['limit']:7.1f} {cells}")
    if geo:
        print(f"{'geometric mean of × limit, hammerstein':50s} " + " ".join(f"{geo[k]:20.2f}× " for k in labels))
    print("shipped defaults: " + ", ".join(f"{k}: {v}" for k, v in DEFAULTS.items()))
    return {"rows": rows, "geomean_ratio_hammerstein": geo, "defaults": DEFAULTS}


def main(argv: list[str] | None = None) -> int:
    return scenario_main(argv, __doc__, measure, report, "mpc projection")


if __name__ == "__main__":
    raise SystemExit(main())
