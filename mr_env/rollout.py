"""The episode runner and per-episode metrics every evaluation shares (``mrdamper evaluate``, training's
periodic evaluation, benchmarks).

:func:`run_policy` runs one episode on every row of a vector env with Stable-Baselines3's ``predict``
protocol (``action, state = policy.predict(obs, state, episode_start, deterministic=True)``), so an SB3 model
and a model-based policy are measured alike, and keeps the traces (:class:`Episode`, physical units: N, A,
m/s). :func:`episode_metrics` gives per row: the return (sum of rewards), max |e| and RMSE (N) of
e = F*_feasible - F after ``settle`` s, RMSE relative to the reference's RMS, the fraction of steps the current
is at 0 A or I_max (saturation), the fraction of time the raw reference was infeasible, and the policy's
compute time per step and env (µs).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mr_env.metrics import tracking_metrics

#: the per-episode metrics :func:`episode_metrics` returns, in order
METRICS = ("return", "max_error", "rmse", "relative_rmse", "saturation", "infeasible", "policy_us")


@dataclass
class Episode:
    """Traces of one evaluated batch (time-major (T, n)) and the per-episode metrics."""

    t: np.ndarray
    reference: np.ndarray
    reference_raw: np.ndarray
    force: np.ndarray
    current: np.ndarray
    velocity: np.ndarray
    rewards: np.ndarray
    policy_us: float
    infeasible: np.ndarray


def run_policy(venv: Any, policy: Any, seed: int = 0) -> Episode:
    """One episode on every row of the vector env with SB3's predict protocol; returns the traces."""
    obs, infos = venv.reset(seed=seed)
    n, T = venv.num_envs, venv.n_steps
    out = {k: np.empty((T, n)) for k in ("reference", "reference_raw", "force", "current", "velocity", "rewards")}
    ep = venv.episode
    state, start = None, np.ones(n, dtype=bool)
    spent = 0.0
    for k in range(T):
        tic = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        spent += time.perf_counter() - tic
        start = np.zeros(n, dtype=bool)
        obs, reward, _, _, infos = venv.step(np.asarray(action, dtype=np.float32).reshape(n, 1))
        out["rewards"][k] = reward
        out["force"][k] = infos["force"]
        out["reference"][k] = infos["reference"]
        out["current"][k] = infos["action_physical"]
        out["reference_raw"][k] = ep.reference_raw[:, k + 1]
        out["velocity"][k] = ep.v[:, k + 1]
    return Episode(t=venv.config.t_grid[1:], policy_us=spent / (T * n) * 1e6, infeasible=ep.infeasible.copy(), **out)


def episode_metrics(ep: Episode, settle: float, current_max: float | None) -> list[dict[str, float]]:
    """Per-row metrics of an evaluated batch (see the module docstring); ``settle`` in s, ``current_max`` in A
    (None: the plant is not current-driven, saturation is NaN)."""
    window = (settle, float(ep.t[-1]))
    rows = []
    for j in range(ep.force.shape[1]):
        m = tracking_metrics(ep.t, ep.reference[:, j], ep.force[:, j], window)
        cur = ep.current[:, j]
        sat = float(np.mean((cur <= 1e-9) | (cur >= current_max - 1e-9))) if current_max else float("nan")
        rows.append(
            {
                "return": float(ep.rewards[:, j].sum()),
                "max_error": m["max_error"],
                "rmse": m["rmse"],
                "relative_rmse": m["relative_rmse"],
                "saturation": sat,
                "infeasible": float(ep.infeasible[j]),
                "policy_us": ep.policy_us,
            }
        )
    return rows
