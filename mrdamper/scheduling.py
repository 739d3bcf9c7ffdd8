"""How ``mrdamper evaluate`` spreads its work: the policies split into parts balanced by their cost hints
(:func:`policy_parts`; those that share a controller pool stay together), each part run in a forked process of its
own (:func:`run_parts`), its progress and results relayed back."""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from agents.policy import AgentFolder
from controllers.registry import policy_entry
from mr_env.rollout import Episode
from mrdamper.batches import EvaluationRun, Results, evaluate_part

#: the cost hint of an agent given as an SB3 zip (no description to read: an MLP at every step)
SB3_ZIP_COST = 8.0
#: what every policy adds to its process beyond its own compute, in the cost hints' units: its copy of the rows in
#: every env step and its share of the batch's bookkeeping (the processes' "rest" in benchmarks/evaluate_speed.py
#: grew by about this per policy)
PER_POLICY_COST = 1.0


def pool_of(name: str, agents: dict[str, Any]) -> str | None:
    """The pool a policy joins in a batch: its own name where its registered class declares itself ``poolable``
    (:class:`controllers.base.BatchPolicy`), else its registry entry's ``pool`` hint (a shipped residual agent's
    base), or an ``--agent`` folder's residual base; None: none."""
    from agents.folders import residual_base

    agent = agents.get(name)
    if agent is None:
        entry = policy_entry(name)
        if getattr(getattr(entry.build, "__self__", None), "poolable", False):  # a class, by its from_env
            return name
        return entry.pool
    base = residual_base(agent.path) if isinstance(agent, AgentFolder) else "none"
    return None if base == "none" else base


def _cost(name: str, agents: dict[str, Any]) -> float:
    from agents.folders import agent_cost

    agent = agents.get(name)
    if agent is None:
        return policy_entry(name).cost
    return agent_cost(agent.path) if isinstance(agent, AgentFolder) else SB3_ZIP_COST


def policy_parts(names: list[str], agents: dict[str, Any], jobs: int) -> list[list[str]]:
    """``names`` split into at most ``jobs`` parts: policies that share a pool together, the parts balanced by
    their cost hints (longest first, each to the lightest part), each part in the order of ``names``."""
    if jobs <= 1 or len(names) <= 1:
        return [names]
    units: dict[Any, list[str]] = {}
    for name in names:
        key = pool_of(name, agents)
        units.setdefault(("pool", key) if key is not None else ("alone", name), []).append(name)
    cost = {name: _cost(name, agents) + PER_POLICY_COST for name in names}
    loads, parts = [0.0] * min(jobs, len(units)), [[] for _ in range(min(jobs, len(units)))]
    for unit in sorted(units.values(), key=lambda u: -sum(cost[n] for n in u)):
        j = int(np.argmin(loads))
        loads[j] += sum(cost[n] for n in unit)
        parts[j] += unit
    rank = {name: i for i, name in enumerate(names)}
    return [sorted(p, key=rank.__getitem__) for p in parts if p]


def run_parts(
    run: EvaluationRun, parts: list[list[str]], report: Callable[[int, str, Any], None], walls: dict[int, float]
) -> Results:
    """Each part in a forked process (:func:`~mrdamper.batches.evaluate_part`), its progress relayed to ``report``,
    its wall time put in ``walls``."""
    ctx = multiprocessing.get_context("fork")
    conns, procs = [], []
    rows: dict[tuple[int, str], dict[str, Any]] = {}
    traces: dict[tuple[str, str], Episode] = {}
    try:
        for j, part in enumerate(parts):
            reader, writer = ctx.Pipe(duplex=False)
            mine = replace(run, agents={k: v for k, v in run.agents.items() if k in part})
            proc = ctx.Process(target=_part_process, args=(writer, mine, part), name=f"mrdamper-evaluate-{j}")
            proc.start()
            writer.close()
            conns.append(reader)
            procs.append(proc)
        pending = dict(enumerate(conns))  # part -> its connection, until its results arrive
        while pending:
            for conn in multiprocessing.connection.wait(list(pending.values())):
                j = conns.index(conn)
                try:
                    kind, value = conn.recv()
                except EOFError:
                    procs[j].join()
                    raise RuntimeError(
                        f"evaluation process {j} ({', '.join(parts[j])}) ended without its results "
                        f"(exit code {procs[j].exitcode})"
                    ) from None
                if kind == "done":
                    rows.update(value[0])
                    traces.update(value[1])
                    walls[j] = value[2]
                    del pending[j]
                elif kind == "error":
                    raise RuntimeError(f"evaluation process {j} ({', '.join(parts[j])}) failed:\n{value}")
                else:
                    report(j, kind, value)
    finally:
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
            proc.join()
        for conn in conns:
            conn.close()
    return rows, traces


def _part_process(writer: Any, run: EvaluationRun, names: list[str]) -> None:
    """One part of :func:`run_parts` in its process: results or the error sent back through ``writer``."""
    try:
        torch = sys.modules.get("torch")
        if torch is not None:  # no intra-op threads in a forked child (and the CPUs are the parts')
            torch.set_num_threads(1)
        tic = time.perf_counter()
        with threadpool_limits(1, user_api="blas"):
            out = evaluate_part(run, names, lambda kind, value: writer.send((kind, value)))
        writer.send(("done", (*out, time.perf_counter() - tic)))
    except BaseException:  # noqa: BLE001 (everything reaches the parent, which raises it)
        writer.send(("error", traceback.format_exc()))
    finally:
        writer.close()


def default_jobs() -> int:
    """The CPUs this process may use (1 where processes cannot be forked)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    return max(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1), 1)
