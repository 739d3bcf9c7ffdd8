"""Which causal estimate of F*' and F*'' the v1 observation should hold: backward differences or the paper's
tracking differentiator (TD, Remark 3).

``MRDamperForceTracking-v1`` observes the raw reference and its backward differences, F*' ≈ (F*_k − F*_{k−1}) / ts
and F*'' ≈ (F*'_k − F*'_{k−1}) / ts. The alternative is a linear TD on the samples of F* (order 4, all poles at
exp(−ω ts): :class:`controllers.differentiator.TrackingDifferentiator`). Both are causal. Here the cascade runs on
the same episodes with the observation as the env gives it (``backward``) and with entries 1–2 replaced by a TD's
estimates from entry 0 (``td-ω``, for several ω), on ``mrdamper evaluate``'s default scenarios and the perturbed
rig; RMSE (N) after 0.1 s, mean over the seeds, and the geometric mean over the scenarios.

    python benchmarks/causal_rates.py --json docs/results/causal_rates.json     # 2 seeds (a few minutes)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from leak import run_arguments  # (benchmarks/: the folder of the script run)

from controllers.differentiator import TrackingDifferentiator
from controllers.registry import make_policy, register_policy
from mr_env.env_config import OBS, OBS_BOUND
from mr_env.results import write_json
from mrdamper.evaluate import Scenario, evaluate

SCENARIOS = [
    *(Scenario(p, r, e, "paper", "none") for p in ("hammerstein", "rig", "rig-perturbed") for r in ("sine", "reachable")
      for e in ("sine-0.131", "road")),
]  # fmt: skip
#: TD bandwidths tried (rad/s): the ESO-SMC's default is 5000
OMEGAS = (2000.0, 5000.0, 10000.0)
TD_ORDER = 4


class TdRates:
    """``policy`` fed the observation with F*' and F*'' (entries 1–2) replaced by a TD's estimates from entry 0.

    The TD's state is per row, reset at an episode's start on that sample (its rates 0), as the env's backward
    differences are. It declares no ``poolable``: it is never pooled with a plain cascade."""

    def __init__(self, policy: Any, env: Any, omega: float) -> None:
        u = getattr(env, "unwrapped", env)
        self.policy, self.scales = policy, u.obs_scales
        self.td = TrackingDifferentiator(omega, float(u.ts), TD_ORDER)
        self._x: np.ndarray | None = None

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        obs = np.array(obs, dtype=np.float32, ndmin=2)
        n = obs.shape[0]
        ref = obs[:, OBS.REF].astype(float) * self.scales.force
        fresh = np.ones(n, bool) if episode_start is None or self._x is None else np.asarray(episode_start, bool)
        if self._x is None or self._x.shape[0] != n:
            self._x = np.zeros((n, TD_ORDER))
        d1, d2 = self.td.update(self._x, ref)
        rate, acc = d1.copy(), d2.copy()
        if fresh.any():
            self.td.reset(self._x, ref, fresh)
            rate[fresh] = acc[fresh] = 0.0
        obs[:, OBS.REF_RATE] = np.clip(rate / self.scales.force_rate, -OBS_BOUND, OBS_BOUND)
        obs[:, OBS.REF_ACC] = np.clip(acc / self.scales.force_acc, -OBS_BOUND, OBS_BOUND)
        return self.policy.predict(obs, state, episode_start, deterministic)


def _name(omega: float) -> str:
    return f"cascade-td{omega:g}"


for _omega in OMEGAS:
    register_policy(
        _name(_omega),
        lambda env, w=_omega: TdRates(make_policy("cascade", env), env, w),
        family="benchmarks",
        default=False,
        description=f"cascade on TD rates, ω = {_omega:g} rad/s",
    )


def measure(seeds: int, duration: float, jobs: int) -> dict[str, Any]:
    names = {"backward": "cascade", **{f"td-{w:g}": _name(w) for w in OMEGAS}}
    results, _ = evaluate(SCENARIOS, list(names.values()), {}, seeds, duration, 0.1, jobs=jobs, pool=False,
                          keep=lambda sc, name: False)  # fmt: skip
    by = {(r["scenario"], r["policy"]): r["rmse"] for r in results}
    table = {sc.name: {k: by[(sc.name, p)] for k, p in names.items()} for sc in SCENARIOS}
    geo = {k: math.exp(np.mean([math.log(max(row[k], 1e-9)) for row in table.values()])) for k in names}
    best = min(geo, key=geo.get)
    return {"seeds": seeds, "duration_s": duration, "td_order": TD_ORDER, "table": table, "geometric_mean": geo,
            "best": best}  # fmt: skip


def report(data: dict[str, Any]) -> None:
    keys = list(data["geometric_mean"])
    print(f"cascade RMSE after 0.1 s (N), mean of {data['seeds']} seeds, by the observation's F*', F*'' estimate")
    head = f"{'scenario':44s}" + "".join(f"{k:>12s}" for k in keys)
    print(head + "\n" + "-" * len(head))
    for sc, row in data["table"].items():
        print(f"{sc:44s}" + "".join(f"{row[k]:12.2f}" for k in keys))
    print(f"{'geometric mean':44s}" + "".join(f"{data['geometric_mean'][k]:12.2f}" for k in keys))
    print(f"best: {data['best']}")


def main(argv: list[str] | None = None) -> int:
    args = run_arguments(__doc__, argv)
    data = measure(args.seeds, args.duration, args.jobs)
    report(data)
    if args.json:
        write_json(args.json, data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
