"""``mrdamper evaluate``: every controller on the same scenarios, the same reward and the same metrics.

Policies: the paper's cascade controller with the coil lag modelled (``cascade``), the paper's cascade as
printed (``cascade-paper``, not in the default set), the baselines (``clipped-optimal``, the on/off law of
Dyke et al. 1996; ``inverse``; ``pid``; ``passive-off`` = 0 A; ``passive-on`` = I_max) and trained RL agents
loaded from Stable-Baselines3 zip files (``--agent NAME=ALGO:PATH``, e.g. ``sac=SAC:runs/sac.zip``). All run
through one loop with SB3's ``evaluate_policy`` conventions — ``action, state = policy.predict(obs, state,
episode_start, deterministic=True)`` on a batch of envs — so an SB3 model and our policies are measured alike.

Scenarios are the product ``plants × references × excitations × disturbances × variations``; each runs
``--seeds`` episodes at once in the native vector env (seeds 0 .. S-1). Per episode: return (sum of
rewards), max |e| and RMSE of e = F*_feasible - F after ``--settle`` s, RMSE relative to the reference's
RMS, the fraction of steps the current is at 0 A or I_max (saturation), the fraction of time the raw
reference was infeasible, and the policy's compute time per step and env (µs). Tables: terminal,
Markdown, CSV, JSON; plots: tracking and error per scenario, force–velocity loops.

The work is split by job: :mod:`mrdamper.scenarios` (what runs), :mod:`mrdamper.scheduling` (processes),
:mod:`mrdamper.batches` and :mod:`mrdamper.pooling` (the batched rows), :mod:`mrdamper.report` (tables, files,
figures) and :mod:`mrdamper.evaluate_cli` (the command line); :func:`evaluate` runs them, and this module
re-exports the names benchmarks and tests use.

    mrdamper evaluate                                   # the default set (README's main job)
    mrdamper evaluate --plants hammerstein --references sine --excitations sine-0.131 --seeds 1
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

from tqdm.auto import tqdm

from mr_env import ENV_ID, ENV_VERSION, env_id  # (importing mr_env registers the env)
from mr_env.env_config import EnvConfig
from mr_env.rollout import METRICS, Episode
from mrdamper.batches import EvaluationRun, evaluate_part
from mrdamper.report import format_tables, plot, write_outputs
from mrdamper.scenarios import (
    DEFAULTS,
    EXCITATION_CASES,
    EXTRA_POLICIES,
    PER_SEED,
    PLANT_VARIANTS,
    POLICIES,
    Scenario,
    default_policies,
    load_agent,
)
from mrdamper.scheduling import policy_parts, run_parts

__all__ = [
    "DEFAULTS",
    "ENV_ID",
    "EXCITATION_CASES",
    "EXTRA_POLICIES",
    "METRICS",
    "PER_SEED",
    "PLANT_VARIANTS",
    "POLICIES",
    "Episode",
    "Scenario",
    "default_policies",
    "evaluate",
    "format_tables",
    "load_agent",
    "plot",
    "write_outputs",
]


def evaluate(
    scenarios: Sequence[Scenario],
    policies: Sequence[str],
    agents: dict[str, Any],
    seeds: int,
    duration: float,
    settle: float,
    progress: bool = True,
    keep: Callable[[Scenario, str], bool] | None = None,
    jobs: int = 1,
    pool: bool = True,
    timings: dict[str, Any] | None = None,
    env_version: int = ENV_VERSION,
) -> tuple[list[dict[str, Any]], dict[tuple[str, str], Episode]]:
    """Run every policy on every scenario; returns result rows (mean over seeds, with the spread), scenario by
    scenario, and the traces of the scenarios/policies ``keep`` selects (default all).

    Every policy runs in one batch: the scenarios that share the controller interface (all of the built-in ones)
    are the rows of a :class:`mrdamper.batches.VectorEnvBatch` (each scenario a block of ``seeds`` rows, seeded
    0 … S-1; scenarios that differ only in their excitation share an env), with one copy of those rows per
    policy. The copies run the same episodes, evaluated once (``reset(options={"episode_of": ...})``), and each
    policy is built on and sees only its own copy (:class:`mrdamper.batches.BatchRows`,
    :class:`mrdamper.pooling.RowPolicies`): its rows, in its rows' order, are what it was given alone, so every
    row's numbers are the ones its scenario and policy give alone. Copies of one controller (the ``cascade`` and
    the residual agents' cascade bases) run as one call per step (:class:`mrdamper.pooling.PolicyPool`; ``pool=False``
    calls each on its own, the same figures). Policies that need other env arguments (a preview) run in batches of
    their own.

    With ``jobs`` > 1 the policies are split into up to ``jobs`` parts (those that share a pool stay together;
    parts balanced by the registry's :attr:`~controllers.registry.PolicyEntry.cost` hints), each part run as
    above in a process of its own (forked, on Linux) with its own copy of the envs. A policy's rows do not depend
    on which policies run beside it, so every figure is the same as with ``jobs=1``; the compute-time column is
    measured in each policy's own process.

    ``timings``, if given, is filled with ``"parts"``: for each part, its ``policies`` and its ``wall_s`` (the
    part's own run: envs, episodes, steps and policies; what ``benchmarks/evaluate_speed.py`` breaks down).

    ``env_version`` picks the env's version (``MRDamperForceTracking-v1`` by default; a shipped agent runs as
    its copy trained on that version)."""
    if int(jobs) != jobs or jobs < 1:
        raise ValueError(f"jobs must be a positive number of processes, got {jobs!r}")
    names = list(policies) + list(agents)
    parts = policy_parts(names, agents, int(jobs))
    # the bar counts env steps (a step of one episode: scenario x seed x policy), all known before any env is built;
    # the parts' own counts replace it once every part has reported (the same number: tested)
    expected = len(names) * seeds * sum(EnvConfig(**sc.env_kwargs(duration)).n_steps for sc in scenarios)
    bar = tqdm(total=expected, desc="evaluate", unit=" env-steps", disable=not progress, file=sys.stderr,
               unit_scale=True)  # fmt: skip
    postfix: dict[int, str] = {}
    totals: dict[int, int] = {}

    def report(part: int, kind: str, value: Any) -> None:
        if kind == "total":
            totals[part] = value
            if len(totals) == len(parts):
                bar.total = sum(totals.values())
                bar.refresh()
        elif kind == "steps":
            bar.update(value)
        else:
            postfix[part] = value
            bar.set_postfix_str("; ".join(postfix[k] for k in sorted(postfix)))

    run = EvaluationRun(scenarios, agents, seeds, duration, settle, keep, pool, env_id(env_version))
    walls: dict[int, float] = {}
    try:
        if len(parts) == 1:
            tic = time.perf_counter()
            rows, traces = evaluate_part(run, names, partial(report, 0))
            walls[0] = time.perf_counter() - tic
        else:
            rows, traces = run_parts(run, parts, report, walls)
    finally:
        bar.close()
    if timings is not None:
        timings["parts"] = [{"policies": part, "wall_s": walls[j]} for j, part in enumerate(parts)]
    results = [rows[(i, name)] for i in range(len(scenarios)) for name in names]
    order = [(sc.name, name) for sc in scenarios for name in names]
    traces = {key: traces[key] for key in order if key in traces}
    return results, traces
