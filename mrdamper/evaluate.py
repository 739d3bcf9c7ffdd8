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

    mrdamper evaluate                                   # the default set (README's main job)
    mrdamper evaluate --plants hammerstein --references sine --excitations sine-0.131 --seeds 1
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, astuple, dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

import mr_env  # noqa: F401  (registers the env)
from agents.policy import AgentFolder  # importing agents registers the shipped agents by name
from controllers.registry import make_policy, policy_entry, policy_names
from controllers.table1 import _grid
from mr_env.plants import VARIATIONS, plant_names
from mr_env.results import provenance
from mr_env.rollout import (
    METRICS,
    BatchRows,
    Episode,
    RowPolicies,
    VectorEnvBatch,
    episode_metrics,
    episode_rows,
    run_policy,
    split_episode,
)
from mr_env.signals import RowExcitations
from mr_env.signals.disturbances import DISTURBANCES
from mr_env.signals.references import REFERENCES

__all__ = [
    "DEFAULTS",
    "ENV_ID",
    "EXCITATIONS",
    "EXTRA_POLICIES",
    "METRICS",
    "PLANT_VARIANTS",
    "POLICIES",
    "Episode",
    "Scenario",
    "add_arguments",
    "default_policies",
    "episode_metrics",
    "evaluate",
    "format_tables",
    "load_agent",
    "make_policy",
    "plot",
    "run",
    "run_policy",
    "scenarios_from",
    "write_outputs",
]

ENV_ID = "MRDamperForceTracking-v0"
#: the model-based policies of the default set (registered by :mod:`controllers`)
POLICIES = tuple(policy_names(default=True, family="controllers"))
#: policies that can be named but are not in the default set
EXTRA_POLICIES = tuple(policy_names(default=False))
EXCITATIONS = {
    "sine-0.052": ("sine", {"v_max": 0.052}),
    "sine-0.131": ("sine", {"v_max": 0.131}),
    "sine-0.262": ("sine", {"v_max": 0.262}),
    "sine-0.524": ("sine", {"v_max": 0.524}),
    "road": ("road", {}),
}
#: plants by evaluation name beyond the registered ones: the rig with its Bouc–Wen parameters perturbed by
#: independent factors in [0.7, 1.3], drawn per episode (seed s: one perturbed rig), a model mismatch the
#: identified model was not fitted to
PLANT_VARIANTS = {"rig-perturbed": ("rig", {"perturbation": 0.3})}
DEFAULTS = {
    "plants": "hammerstein,rig",
    "references": "sine,reachable",
    "excitations": "sine-0.131,road",
    "disturbances": "paper",
    "variations": "none",
}


@dataclass(frozen=True)
class Scenario:
    """One cell of the scenario product."""

    plant: str
    reference: str
    excitation: str
    disturbance: str
    variation: str

    @property
    def name(self) -> str:
        return "/".join(asdict(self).values())

    def env_kwargs(self, duration: float) -> dict[str, Any]:
        exc, exc_kwargs = EXCITATIONS[self.excitation]
        plant, plant_kwargs = PLANT_VARIANTS.get(self.plant, (self.plant, {}))
        return {
            "plant": plant,
            **({"plant_kwargs": plant_kwargs} if plant_kwargs else {}),
            "reference": self.reference,
            "excitation": exc,
            "excitation_kwargs": exc_kwargs,
            "disturbance": self.disturbance,
            "plant_variation": self.variation,
            "duration": duration,
        }


def default_policies() -> list[str]:
    """The default set: the model-based policies and, where Stable-Baselines3 is installed, the shipped agents."""
    return policy_names(default=True)


def load_agent(spec: str) -> tuple[str, Any]:
    """``NAME=FOLDER`` (a ``mrdamper train`` output, loaded per scenario as an :class:`agents.policy.AgentPolicy`)
    or ``NAME=ALGO:PATH`` (an SB3 zip) -> (name, agent); clear errors for a bad spec or file."""
    name, sep, rest = spec.partition("=")
    if not sep or not name or not rest:
        raise ValueError(
            "--agent must look like NAME=FOLDER or NAME=ALGO:PATH (e.g. sac=runs/sac, sac=SAC:runs/sac.zip), "
            f"got {spec!r}"
        )
    if Path(rest).is_dir():
        return name, AgentFolder(rest)
    algo, sep, path = rest.partition(":")
    if not sep:
        raise ValueError(f"--agent {spec!r}: no such agent folder {rest!r} (or give NAME=ALGO:PATH for an SB3 zip)")
    import stable_baselines3 as sb3

    cls = getattr(sb3, algo.upper(), None)
    if cls is None:
        raise ValueError(f"--agent {spec!r}: unknown algorithm {algo!r}; accepted: SAC, TD3, PPO, A2C, DDPG, DQN")
    if not Path(path).is_file():
        raise ValueError(f"--agent {spec!r}: no such file {path!r}")
    try:
        model = cls.load(path, device="cpu")
    except Exception as exc:  # SB3 raises many kinds for a corrupt zip
        raise ValueError(f"--agent {spec!r}: cannot load {path!r} as {algo.upper()} ({exc})") from None
    return name, model


def evaluate(
    scenarios: Sequence[Scenario],
    policies: Sequence[str],
    agents: dict[str, Any],
    seeds: int,
    duration: float,
    settle: float,
    progress: bool = True,
    keep: Callable[[Scenario, str], bool] | None = None,
) -> tuple[list[dict[str, Any]], dict[tuple[str, str], Episode]]:
    """Run every policy on every scenario; returns result rows (mean over seeds, with the spread), scenario by
    scenario, and the traces of the scenarios/policies ``keep`` selects (default all).

    Every policy runs in one batch: the scenarios that share the controller interface (all of the built-in ones)
    are the rows of a :class:`mr_env.rollout.VectorEnvBatch` (each scenario a block of ``seeds`` rows, seeded
    0 … S-1; scenarios that differ only in their excitation share an env), with one copy of those rows per
    policy. The copies run the same episodes, evaluated once (``reset(options={"episode_of": ...})``), and each
    policy is built on and sees only its own copy (:class:`mr_env.rollout.BatchRows`,
    :class:`mr_env.rollout.RowPolicies`): its rows, in its rows' order, are what it was given alone, so every
    row's numbers are the ones its scenario and policy give alone. Policies that need other env arguments (a
    preview) run in batches of their own."""
    names = list(policies) + list(agents)
    venvs: list[Any] = []

    def make_batches(extra: dict[str, Any], copies: int) -> list[tuple[list[int], VectorEnvBatch]]:
        """The scenarios' envs (with the env arguments ``extra`` a policy needs, e.g. a preview) in batches, each
        env's rows repeated ``copies`` times."""
        # scenarios that differ only in their excitation share one env (RowExcitations: one block of seeds each)
        cells: dict[tuple, list[int]] = {}
        for i, sc in enumerate(scenarios):
            cells.setdefault(astuple(replace(sc, excitation="")), []).append(i)
        made, blocks, members_of = [], [], []
        for members in cells.values():
            kwargs = scenarios[members[0]].env_kwargs(duration)
            kwargs.pop("excitation_kwargs")
            rows = [EXCITATIONS[scenarios[i].excitation] for i in members for _ in range(seeds)] * copies
            kwargs["excitation"] = RowExcitations(rows)
            made.append(gym.make_vec(ENV_ID, num_envs=len(rows), **kwargs, **extra))
            blocks.append(len(members) * copies)
            members_of.append(members)
        venvs.extend(made)
        # envs that share the controller interface (all of the built-in ones) are stepped as one batch
        groups: dict[tuple, list[int]] = {}
        for j, venv in enumerate(made):
            groups.setdefault(tuple(repr(getattr(venv, a, None)) for a in VectorEnvBatch.INTERFACE), []).append(j)
        return [
            (
                [i for j in envs for i in members_of[j]],
                VectorEnvBatch([made[j] for j in envs], [blocks[j] for j in envs], [copies] * len(envs)),
            )
            for envs in groups.values()
        ]

    def extra_of(name: str) -> dict[str, Any]:
        entry = None if name in agents else policy_entry(name)
        return dict(entry.env_kwargs or {}) if entry is not None else {}

    by_extra: dict[str, list[str]] = {}
    for name in names:
        by_extra.setdefault(repr(sorted(extra_of(name).items())), []).append(name)
    runs = [(group, make_batches(extra_of(group[0]), len(group))) for group in by_extra.values()]
    steps = sum(batch.n_steps for _, batches in runs for _, batch in batches)
    bar = tqdm(total=steps, desc="evaluate", unit="step", disable=not progress, file=sys.stderr, unit_scale=True)
    rows: dict[tuple[int, str], dict[str, Any]] = {}
    traces: dict[tuple[str, str], Episode] = {}
    for group, batches in runs:
        for members, batch in batches:
            bar.set_postfix_str(f"{len(group)} policies on {len(members)} scenario(s)")
            built = []
            for c, name in enumerate(group):
                view = BatchRows(batch, batch.rows_of_copy(c))
                agent = agents.get(name)
                if agent is None:
                    policy = make_policy(name, view)
                else:
                    policy = agent.load_for(view) if hasattr(agent, "load_for") else agent
                if hasattr(policy, "row_block"):  # each scenario's rows inferred on their own, as alone
                    policy.row_block = seeds
                built.append((policy, view.rows))
            mux = RowPolicies(built)
            ep = run_policy(batch, mux, progress=bar.update)
            for (policy, own), name, spent in zip(built, group, mux.spent, strict=True):
                mine = episode_rows(ep, own, spent / (batch.n_steps * own.size) * 1e6)
                for i, sc_ep in zip(members, split_episode(mine, [seeds] * len(members)), strict=True):
                    sc = scenarios[i]
                    per_seed = episode_metrics(sc_ep, settle, batch.current_max)
                    row: dict[str, Any] = {"scenario": sc.name, **asdict(sc), "policy": name, "seeds": seeds}
                    if getattr(policy, "row_is_bound", None) is not None:  # the limit: never ranked as a controller
                        row["bound"] = "bound" if policy.row_is_bound[members.index(i) * seeds] else "model replay"
                    for key in METRICS:
                        vals = np.array([r[key] for r in per_seed])
                        row[key] = float(np.mean(vals))
                        row[key + "_std"] = float(np.std(vals))
                    rows[(i, name)] = row
                    if keep is None or keep(sc, name):
                        traces[(sc.name, name)] = sc_ep
    bar.close()
    for venv in venvs:
        venv.close()
    results = [rows[(i, name)] for i in range(len(scenarios)) for name in names]
    order = [(sc.name, name) for sc in scenarios for name in names]
    traces = {key: traces[key] for key in order if key in traces}
    return results, traces


# ---- output --------------------------------------------------------------------------------------
COLUMNS = (
    ("policy", "policy", "{}"),
    ("return", "return", "{:.1f}"),
    ("max_error", "max |e| (N)", "{:.1f}"),
    ("rmse", "RMSE (N)", "{:.1f}"),
    ("relative_rmse", "RMSE / RMS(F*)", "{:.3f}"),
    ("saturation", "saturated", "{:.1%}"),
    ("infeasible", "F* infeasible", "{:.1%}"),
    ("policy_us", "µs/step", "{:.1f}"),
)


def _label(row: dict[str, Any]) -> str:
    """The policy's name, with what a limit row is (a non-causal bound, or a model-optimal replay)."""
    return f"{row['policy']} ({row['bound']}, non-causal)" if row.get("bound") else row["policy"]


def format_tables(results: Sequence[dict[str, Any]], markdown: bool) -> str:
    """One table per scenario (mean over seeds)."""
    parts = []
    for scenario in dict.fromkeys(r["scenario"] for r in results):
        rows = [
            [fmt.format(_label(r) if key == "policy" else r[key]) for key, _, fmt in COLUMNS]
            for r in results
            if r["scenario"] == scenario
        ]
        title = f"### {scenario}" if markdown else f"== {scenario}"
        parts.append(
            title + "\n\n" * markdown + "\n" * (not markdown) + _grid([h for _, h, _ in COLUMNS], rows, markdown)
        )
    return "\n\n".join(parts)


def write_outputs(results: Sequence[dict[str, Any]], meta: dict[str, Any], directory: Path) -> list[Path]:
    """results.md, results.csv, results.json in ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    md = directory / "results.md"
    md.write_text(f"# mrdamper evaluate\n\n`{meta['command']}`\n\n" + format_tables(results, markdown=True) + "\n")
    csv_path = directory / "results.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in results for k in r)), restval="")
        w.writeheader()
        w.writerows(results)
    js = directory / "results.json"
    prov = provenance(meta["command"])  # the command, date and machine under every table made from this file
    js.write_text(json.dumps({"meta": meta, "results": list(results), "provenance": prov}, indent=1) + "\n")
    return [md, csv_path, js]


def plot(traces: dict[tuple[str, str], Episode], directory: Path, settle: float) -> list[Path]:
    """Per scenario: tracking (reference and every policy's force, seed 0) and error; force–velocity loops."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for scenario in dict.fromkeys(s for s, _ in traces):
        eps = {p: e for (s, p), e in traces.items() if s == scenario}
        first = next(iter(eps.values()))
        fig, (ax_f, ax_e) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True, height_ratios=(2, 1))
        ax_f.plot(first.t, first.reference_raw[:, 0] / 1e3, color="0.7", lw=1, label="F* raw")
        ax_f.plot(first.t, first.reference[:, 0] / 1e3, color="k", lw=1.5, label="F* feasible")
        for p, e in eps.items():
            ax_f.plot(e.t, e.force[:, 0] / 1e3, lw=1, label=p)
            ax_e.plot(e.t, (e.reference[:, 0] - e.force[:, 0]), lw=1, label=p)
        ax_e.axvline(settle, color="0.5", ls=":", lw=1)
        ax_f.set_ylabel("force (kN)")
        ax_e.set_ylabel("error F* - F (N)")
        ax_e.set_xlabel("t (s)")
        ax_f.set_title(scenario)
        ax_f.legend(fontsize=8, ncol=4, loc="upper right")
        fig.tight_layout()
        slug = scenario.replace("/", "_")
        paths.append(directory / f"tracking_{slug}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6.5, 5))
        m = first.t >= settle
        ax.plot(first.velocity[m, 0], first.reference[m, 0] / 1e3, color="k", lw=1.5, label="F* feasible")
        for p, e in eps.items():
            ax.plot(e.velocity[m, 0], e.force[m, 0] / 1e3, lw=1, label=p)
        ax.set_xlabel("piston velocity (m/s)")
        ax.set_ylabel("force (kN)")
        ax.set_title(f"force–velocity: {scenario}", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(directory / f"force_velocity_{slug}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


# ---- CLI -----------------------------------------------------------------------------------------
def _list(kind: str, accepted: Sequence[str] | None = None) -> Callable[[str], list[str]]:
    def parse(text: str) -> list[str]:
        items = [s.strip() for s in text.split(",") if s.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"give at least one {kind}")
        bad = [s for s in items if accepted is not None and s not in accepted]
        if bad:
            raise argparse.ArgumentTypeError(f"unknown {kind} {', '.join(bad)}; accepted: {', '.join(accepted)}")
        return items

    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``mrdamper evaluate`` options."""
    parser.add_argument(
        "--policies",
        type=_list("policy", policy_names()),
        default=default_policies(),
        help=f"comma-separated policies (default: {','.join(default_policies())}; also: {','.join(EXTRA_POLICIES)})",
    )
    parser.add_argument(
        "--agent",
        action="append",
        default=[],
        metavar="NAME=FOLDER|NAME=ALGO:PATH",
        help="an agent to evaluate too: a mrdamper train folder (sac=runs/sac) or an SB3 zip (sac=SAC:runs/sac.zip); "
        "repeatable",
    )
    parser.add_argument(
        "--plants",
        type=_list("plant", [p for p in plant_names() if p != "linear"] + list(PLANT_VARIANTS)),
        default=DEFAULTS["plants"].split(","),
        help=f"(default: {DEFAULTS['plants']}; also rig-perturbed: the rig, Bouc–Wen parameters ×[0.7, 1.3] per seed)",
    )
    parser.add_argument(
        "--references",
        type=_list("reference", REFERENCES.names()),
        default=DEFAULTS["references"].split(","),
        help=f"(default: {DEFAULTS['references']})",
    )
    parser.add_argument(
        "--excitations",
        type=_list("excitation", list(EXCITATIONS)),
        default=DEFAULTS["excitations"].split(","),
        help=f"{', '.join(EXCITATIONS)} (default: {DEFAULTS['excitations']})",
    )
    parser.add_argument(
        "--disturbances",
        type=_list("disturbance", DISTURBANCES.names()),
        default=DEFAULTS["disturbances"].split(","),
        help=f"(default: {DEFAULTS['disturbances']})",
    )
    parser.add_argument(
        "--variations",
        type=_list("variation", list(VARIATIONS)),
        default=DEFAULTS["variations"].split(","),
        help=f"{', '.join(VARIATIONS)} (default: none)",
    )
    parser.add_argument("--seeds", type=int, default=2, help="episodes per scenario, seeds 0..S-1 (default 2)")
    parser.add_argument("--duration", type=float, default=1.5, help="episode length in s (default 1.5)")
    parser.add_argument("--settle", type=float, default=0.1, help="metrics skip the first SETTLE s (default 0.1)")
    parser.add_argument("--out", type=Path, default=Path("results/evaluate"), help="output folder")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def scenarios_from(args: argparse.Namespace) -> list[Scenario]:
    axes = (args.plants, args.references, args.excitations, args.disturbances, args.variations)
    return [Scenario(*combo) for combo in itertools.product(*axes)]


def run(args: argparse.Namespace) -> int:
    if args.seeds < 1:
        raise SystemExit("--seeds must be at least 1")
    if not (0 <= args.settle < args.duration):
        raise SystemExit(f"--settle must lie in [0, duration = {args.duration}) s")
    try:
        agents = dict(load_agent(spec) for spec in args.agent)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    scenarios = scenarios_from(args)
    # the policies' and the envs' matrix products are small: BLAS threads only add contention
    with threadpool_limits(1, user_api="blas"):
        results, traces = evaluate(
            scenarios, args.policies, agents, args.seeds, args.duration, args.settle, not args.quiet
        )
    meta = {
        "command": "mrdamper " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["evaluate"] else "mrdamper evaluate",
        "seeds": args.seeds,
        "duration_s": args.duration,
        "settle_s": args.settle,
        "agents": args.agent,
    }
    print(format_tables(results, markdown=False))
    paths = write_outputs(results, meta, args.out)
    if not args.no_plots:
        paths += plot(traces, args.out, args.settle)
    print("\nwrote " + ", ".join(str(p) for p in paths))
    return 0
