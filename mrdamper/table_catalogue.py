"""The catalogue of generated tables (``mrdamper tables``): the registry (:class:`Table`, :data:`TABLES`,
:func:`register_table`) and every table of README and docs, each a function from its results JSON to a header and
rows of text. A new table: one :func:`register_table` call here, and the markers in the page where it goes
(:mod:`mrdamper.tables`)."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mr_env.registry import check_name_free

Rows = tuple[list[str], list[list[str]]]


@dataclass(frozen=True)
class Table:
    """A generated table: ``render(json content) -> (header, rows)`` of the JSON at ``source``."""

    name: str
    source: str
    render: Callable[[Any], Rows]
    align: str = ""  # one of "l"/"r" per column (default: first left, the rest right)


TABLES: dict[str, Table] = {}


def register_table(name: str, source: str, align: str = "") -> Callable[[Callable[[Any], Rows]], Callable]:
    """Decorator: register the decorated ``render`` function as the table ``name`` read from ``source``."""

    def add(render: Callable[[Any], Rows]) -> Callable[[Any], Rows]:
        taken = TABLES.get(name)
        check_name_free("table", name, None if taken is None else taken.render, render)
        if taken is not None and (taken.source, taken.align) != (source, align):
            raise ValueError(f"table {name!r} is already registered from {taken.source} (align {taken.align!r})")
        TABLES[name] = Table(name, source, render, align)
        return render

    return add


# ---- the tables -------------------------------------------------------------------------------------
def _f(x: float, digits: int = 1) -> str:
    return f"{x:.{digits}f}"


def _cell(row: dict[str, Any]) -> str:
    """A policy's RMSE (N); a limit row that is not a bound (on a plant the model is not) says so."""
    return _f(row["rmse"]) + (" (model replay)" if row.get("bound") == "model replay" else "")


def _results(data: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    return {(r["scenario"], r["policy"]): r for r in data["results"]}


@register_table("evaluate-rmse", "docs/results/evaluate.json")
def _evaluate_rmse(data: dict[str, Any]) -> Rows:
    """RMSE (N) per scenario and policy of the default evaluation (first training seed of each agent)."""
    by = _results(data)
    scenarios = list(dict.fromkeys(r["scenario"] for r in data["results"]))
    policies = [p for p in dict.fromkeys(r["policy"] for r in data["results"]) if not re.search(r"-s\d+$", p)]
    bounds = {r["policy"] for r in data["results"] if r.get("bound")}
    names = [f"{p} (limit: non-causal bound)" if p in bounds else p for p in policies]
    header = ["scenario (plant/reference/excitation/δ/variation)", *names, "F* infeasible"]
    rows = [
        [sc, *(_cell(by[(sc, p)]) for p in policies), f"{by[(sc, policies[0])]['infeasible']:.1%}"] for sc in scenarios
    ]
    return header, rows


def _seeds_table(data: dict[str, Any]) -> Rows:
    """An ``agents.seeds`` JSON: the reference policies' RMSE and each group's mean ± std (n) and ÷ cascade."""
    first = data["table"][0]
    refs = [k for k, v in first.items() if k != "scenario" and not isinstance(v, dict)]
    groups = [k for k, v in first.items() if isinstance(v, dict)]
    geometric = first[groups[0]].get("mean_kind") == "geometric"  # agents.seeds --geometric
    header = ["scenario", *(f"{r} RMSE (N{', geometric mean' if geometric else ''})" for r in refs)]
    intervals = "interval" in first[groups[0]]  # agents.seeds --bootstrap: 95 % intervals over both kinds of seed
    for g in groups:
        if intervals:
            s = first[g]
            n = f"{s['training_seeds']} × {s['evaluation_seeds']} seeds"
            header += [
                f"{g} {'geometric ' if geometric else ''}mean [95 % interval] ({n})",
                f"÷ {refs[0]} [95 % interval]",
            ]
        else:
            header += [f"{g} (mean ± std, n)", "÷ cascade"]
    rows = []
    for row in data["table"]:
        cells = [row["scenario"], *(_f(row[r]) for r in refs)]
        for g in groups:
            s = row[g]
            if intervals:
                lo, hi = s["interval"]
                rlo, rhi = s["ratio_interval"]
                cells += [f"{s['mean']:.1f} [{lo:.1f}, {hi:.1f}]", f"{s['ratio']:.2f} [{rlo:.2f}, {rhi:.2f}]"]
            else:
                cells += [f"{s['mean']:.1f} ± {s['std']:.1f} ({s['n']})", f"{s['ratio']:.2f}"]
        rows.append(cells)
    return header, rows


register_table("evaluate-seeds", "docs/results/evaluate-seeds.json")(_seeds_table)
register_table("evaluate-mismatch-seeds", "docs/results/evaluate-mismatch-seeds.json")(_seeds_table)
register_table("evaluate-mismatch-gradient", "docs/results/evaluate-mismatch-gradient.json")(_seeds_table)
register_table("preview-seeds", "docs/results/preview-seeds.json")(_seeds_table)
register_table("gradient-duration-seeds", "docs/results/gradient_duration_seeds.json")(_seeds_table)
register_table("default-recipe-seeds", "docs/results/default_recipe_seeds.json")(_seeds_table)
register_table("default-recipe3-seeds", "docs/results/default_recipe3_seeds.json")(_seeds_table)
register_table("rollout-band-seeds", "docs/results/rollout_band_seeds.json")(_seeds_table)
register_table("teacher-mpc-causal-seeds", "docs/results/teacher_mpc_causal_seeds.json")(_seeds_table)


@register_table("default-recipe-paired", "docs/results/default_recipe_seeds.json")
@register_table("default-recipe3-paired", "docs/results/default_recipe3_seeds.json")
@register_table("rollout-band-paired", "docs/results/rollout_band_seeds.json")
@register_table("teacher-mpc-causal-paired", "docs/results/teacher_mpc_causal_seeds.json")
@register_table("gradient-duration-paired", "docs/results/gradient_duration_seeds.json")
@register_table("gradient-duration-screen", "docs/results/gradient_duration_screen.json")
@register_table("gradient-duration-screen-b", "docs/results/gradient_duration_screen_b.json")
@register_table("gradient-duration-screen-c", "docs/results/gradient_duration_screen_c.json")
@register_table("gradient-rows64-paired", "docs/results/gradient_rows64_seeds.json")
@register_table("gradient-variants-paired", "docs/results/gradient_variants_seeds.json")
@register_table("ppo-kl-paired", "docs/results/ppo_kl_seeds.json")
@register_table("evaluate-seeds-paired", "docs/results/evaluate-seeds.json")
def _seeds_paired(data: dict[str, Any]) -> Rows:
    """Agents against where each training seed started (``agents.seeds --paired``): the ratio of means per scenario
    and the geometric mean over the scenarios, with 95 % two-level bootstrap intervals."""
    from agents.seeds import paired_heading

    paired = data["paired"]
    names = list(paired)
    first = paired[names[0]]
    header = ["scenario", *(f"{paired_heading(n)} [95 % interval] ({paired[n]['training_seeds']} × "
                            f"{paired[n]['evaluation_seeds']} seeds)" for n in names)]  # fmt: skip

    def cell(c: dict[str, Any], key: str = "ratio") -> str:
        lo, hi = c[f"{key}_interval"] if key == "ratio" else c["geomean_interval"]
        return f"{c[key] if key == 'ratio' else c['geomean_ratio']:.3f} [{lo:.3f}, {hi:.3f}]"

    rows = [[s, *(cell(paired[n]["scenarios"][s]) for n in names)] for s in first["scenarios"]]
    rows.append(["geometric mean", *(cell(paired[n], "geomean") for n in names)])
    return header, rows


register_table("evaluate-mismatch-paired", "docs/results/evaluate-mismatch-gradient.json")(_seeds_paired)
register_table("evaluate-seeds-mm-paired", "docs/results/evaluate-seeds-mm.json")(_seeds_paired)


def preview_agents_table(data: dict[str, Any]) -> Rows:
    """``benchmarks/preview_agents.py``'s JSON: per scenario the limit, ``mpc``, the cascade and every preview
    agent's RMSE (N, mean over the evaluation seeds), × the limit on the Hammerstein plant (on the rig the limit is
    a model-optimal replay, not a bound), then each agent's µs per step (``policy_us``)."""
    agents = list(data["agents"])
    first = data["agents"][agents[0]]["rows"]
    header = ["scenario", "limit", "mpc", "cascade", *agents]
    rows = []
    for i, r in enumerate(first):
        plant, _, rest = r["scenario"].partition("/")

        def cell(value: float, r: dict[str, Any] = r) -> str:
            return f"{value:.1f} ({value / r['limit_N']:.2f}×)" if r["plant"] == "hammerstein" else f"{value:.1f}"

        cells = [f"{r['limit_N']:.1f}", cell(r["mpc_N"]), cell(r["cascade_N"])]
        rows.append([f"{plant}/{rest.split('/')[1]}", *cells, *(cell(data["agents"][a]["rows"][i]["rmse_N"])
                                                                for a in agents)])  # fmt: skip
    rows.append(["agent µs per step (`policy_us`)", "–", "–", "–",
                 *(f"{data['agents'][a]['policy_us_max']:.1f}" for a in agents)])  # fmt: skip
    return header, rows


register_table("preview-agents", "docs/results/preview_agents.json")(preview_agents_table)
register_table("preview-agents-seeds", "docs/results/preview_agents_seeds.json")(preview_agents_table)
register_table("preview-agents-s2", "docs/results/preview_agents_s2.json")(preview_agents_table)
register_table("preview-agents-s2b", "docs/results/preview_agents_s2b.json")(preview_agents_table)


@register_table("preview-training", "docs/results/preview_agents.json", align="llr")
def _preview_training(data: dict[str, Any]) -> Rows:
    """The training runs of ``benchmarks/preview_agents.py --training``: each folder's command and its wall time
    (``agent.json``'s ``wall_time_s``: a fine-tuned agent's includes its clone's)."""
    rows = [[folder.rsplit("/", 1)[-1], f"`{t['command'].split(' --out ')[0]}`", f"{t['wall_time_s'] / 60:.1f}"]
            for folder, t in data["training"].items()]  # fmt: skip
    return ["run", "command", "wall (min, with the clone's)"], rows


@register_table("gradient-finetune", "docs/results/gradient_finetune.json", align="lllrrrrr")
def _gradient_finetune(data: dict[str, Any]) -> Rows:
    """Fine-tuning along the model's action gradient (``python -m agents.gradient_finetune --report``): each run's
    recipe and its validation RMSE (N, geometric mean over the held-out episodes) at the start (the agent it started
    from), at its best round and their ratio; the references on the same episodes below."""
    header = ["run", "from", "recipe", "start (N)", "best (N)", "÷ start", "best round", "wall (min)"]
    rows = []
    for r in data["runs"]:
        s = r["settings"]
        eta = f"η {s['eta']:g}" + (f" → {s['eta_final']:g}" if s.get("eta_final") else "")
        recipe = f"{s['normalize']}, {eta}, {s['rounds']} rounds × {s['rows']} episodes per env"
        if s.get("env_kwargs"):  # --env-kwargs: another mix than the agent's own
            recipe += f" of a {len(s['env_kwargs'])}-env mix"
        best = r["rmse"][r["rounds"].index(r["best_round"])]
        start = r["rmse"][0]
        rows.append([r["label"], str(r["init_from"]).rsplit("/", 1)[-1], recipe, _f(start, 2), _f(best, 2),
                     f"{best / start:.3f}", str(r["best_round"]), f"{r['wall_time_s'] / 60:.1f}"])  # fmt: skip
    for name, value in data["references"].items():
        rows.append([f"{name} (reference)", "–", "–", "", _f(value, 2), "", "", ""])
    return header, rows


register_table("gradient-normalize", "docs/results/gradient_normalize.json", align="lllrrrrr")(_gradient_finetune)
register_table("gradient-mismatch", "docs/results/gradient_mismatch.json", align="lllrrrrr")(_gradient_finetune)
register_table("gradient-residual", "docs/results/gradient_residual.json", align="lllrrrrr")(_gradient_finetune)
register_table("gradient-train-default", "docs/results/gradient_train_default.json", align="lllrrrrr")(
    _gradient_finetune
)


@register_table("table1", "docs/results/table1.json")
def _table1(data: dict[str, Any]) -> Rows:
    """Table I: max |e| / RMSE (N) over the metrics window, the paper's beside ours (* = above the paper)."""
    names = list(data["controllers"])
    header = ["reference", "paper (Table I)", *names]
    rows = []
    for signal, per in data["results"].items():
        paper = data["paper"][signal]
        cells = [signal, f"{paper['max_error']:.4g} / {paper['rmse']:.4g}"]
        for n in names:
            w, ok = per[n]["window"], per[n]["at_or_below_paper"]
            cells.append(
                f"{w['max_error']:.3g}{'' if ok['max_error'] else '*'} / {w['rmse']:.3g}{'' if ok['rmse'] else '*'}"
            )
        rows.append(cells)
    return header, rows


def _identification(data: dict[str, Any], by_velocity: bool = False) -> Rows:
    """An identification benchmark JSON: each model against the paper's target (where it has one), over all
    its validation tests, (``by_velocity``) per peak velocity, and the inverse -> forward round trip."""

    def row(name: str, tests: str, max_error: float, target: str, rmse: float, unit: str) -> list[str]:
        return [name, tests, f"{max_error:.4g} {unit}", target, f"{rmse:.4g} {unit}"]

    header = ["model", "tests", "max |e|", "paper's target", "RMSE"]
    rows = []
    for kind in ("forward", "inverse"):
        m = data.get(kind)
        if not m:
            continue
        unit, t = m.get("unit", ""), m.get("target")
        if t:
            met = "met" if t["met"] else "**not met**"
            target = f"≤ {t['bound']:g} {unit}: {met}"
            rows.append(row(kind, f"{t['n_tests']} at {t['velocity']:g} m/s", t["max_error"], target, t["rmse"], unit))
        o = m["overall"]
        rows.append(row(kind, f"all {o['n_tests']}", o["max_error"], "–", o["rmse"], unit))
        for v, b in (m.get("by_velocity") or {}).items() if by_velocity else ():
            rows.append(row(kind, f"{b['n_tests']} at {float(v):g} m/s", b["max_error"], "–", b["rmse"], unit))
    rt = data.get("round_trip")
    if rt:  # the force the forward model gives for the inverse's current
        rows.append(
            row("inverse → forward", f"{rt['n_tests']} constant-current", rt["force_max"], "–", rt["force_rmse"], "N")
        )
    return header, rows


register_table("identification", "docs/results/identification.json", align="llrlr")(_identification)
register_table("identification-utfsm", "docs/results/identification-utfsm.json", align="llrlr")(
    lambda data: _identification(data, by_velocity=True)
)


@register_table("limits", "docs/results/limits.json", align="lrlrrrrl")
def _limits(data: dict[str, Any]) -> Rows:
    """Each scenario's limit (bound or model-optimal replay) and every policy's RMSE (N) with its ratio to it."""
    policies = [p for p in data["rows"][0]["mean_rmse"] if p != "oracle"]
    header = ["scenario", "limit (N)", "limit is", *(f"{p} (N, × limit)" for p in policies), "targets"]
    rows = []
    for r in data["rows"]:
        cells = [r["scenario"], _f(r["mean_rmse"]["oracle"]), "bound" if r["limit_is_bound"] else "model replay"]
        cells += [f"{_f(r['mean_rmse'][p])} ({r['ratio_to_limit'][p]:.2f}×)" for p in policies]
        cells.append("; ".join(f"{name} {'met' if ok else 'NOT met'}" for name, ok in r["targets"].items()))
        rows.append(cells)
    return header, rows


@register_table("mpc-projection", "docs/results/mpc_projection.json", align="lrrrrr")
def _mpc_projection(data: dict[str, Any]) -> Rows:
    """``mpc`` and ``mpc-causal`` tracking the reference as given or clipped to their model's band: RMSE (N) and
    × the limit of the same episodes; the geometric mean over the Hammerstein scenarios last; (default) marks the
    shipped choice."""
    labels = list(data["geomean_ratio_hammerstein"])
    shipped = set(data["defaults"].values())
    header = ["scenario", "limit (N)", *(f"{k}{' (default)' if k in shipped else ''}" for k in labels)]
    rows = [
        [r["scenario"], _f(r["mean_rmse"]["limit"])]
        + [f"{_f(r['mean_rmse'][k])} ({r['ratio_to_limit'][k]:.2f}×)" for k in labels]
        for r in data["rows"]
    ]
    rows.append(
        ["geometric mean × limit, Hammerstein", "–"] + [f"{v:.2f}×" for v in data["geomean_ratio_hammerstein"].values()]
    )
    return header, rows


@register_table("mpc-horizon", "docs/results/mpc_horizon.json", align="lrrrrrrrrr")
def _mpc_horizon(data: dict[str, Any]) -> Rows:
    """``mpc-causal``'s horizon (and ``mpc``'s two) beside the cascade on the selection episodes: RMSE (N); the
    geometric mean over the Hammerstein sine scenarios ÷ the shipped horizon's last; (default) marks it."""
    labels = list(data["rows"][0]["mean_rmse"])
    header = ["scenario", *(f"{k}{' (default)' if k == data['shipped'] else ''}" for k in labels)]
    rows = [[r["scenario"], *(_f(r["mean_rmse"][k]) for k in labels)] for r in data["rows"]]
    geo = data["geomean_hammerstein_sine"]
    rows.append([f"Hammerstein sine: geometric mean ÷ {data['shipped']}", *(f"{geo[k]:.3f}" for k in labels)])
    return header, rows


@register_table("limits-compute", "docs/results/limits.json")
def _limits_compute(data: dict[str, Any]) -> Rows:
    """Compute per 10 kHz sample and env (µs, mean over the scenarios, one run) and its ratio to the cascade's."""
    us = data["policy_us"]
    rows = [[p, f"{v:.1f}", f"{v / us['cascade']:.2f}"] for p, v in us.items()]
    rows.append(["oracle, slowest solve of a 1.5 s episode", f"{data['oracle_max_solve_s']:.1f} s", "–"])
    return ["policy", "µs per sample", "÷ cascade"], rows


@register_table("cascade-variation", "docs/results/cascade.json")
def _cascade_variation(data: dict[str, Any]) -> Rows:
    """Under temperature / degradation: RMSE (N) and the ratio to the same policy's nominal RMSE, for the cascade
    and ``cascade-adaptive`` (target ≤ 1.5×)."""
    header = ["scenario", "cascade (N)", "÷ its nominal", "cascade-adaptive (N)", "÷ its nominal"]
    rows = []
    for r in data["rows"]:
        if "variation_ratio" not in r:
            continue
        rows.append(
            [
                r["scenario"],
                _f(r["rmse"]["cascade"], 2),
                f"{r['variation_ratio']:.2f}",
                _f(r["rmse"]["cascade-adaptive"], 2),
                f"{r['variation_ratio_adaptive']:.2f}",
            ]
        )
    return header, rows


@register_table("rl-control-rate", "docs/results/rl_design.json")
def _control_rate(data: dict[str, Any]) -> Rows:
    """The cascade's own action held for k env steps: RMSE (N) and saturation per scenario."""
    rows = data["control_rate"]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    holds = list(dict.fromkeys(r["hold"] for r in rows))
    by = {(r["scenario"], r["hold"]): r for r in rows}
    header = ["cascade action held for", *scenarios]
    body = [
        [f"{h} step{'s' * (h > 1)} ({h * 0.1:g} ms)"]
        + [f"{by[(s, h)]['rmse']:.1f} N ({by[(s, h)]['saturation']:.0%} saturated)" for s in scenarios]
        for h in holds
    ]
    return header, body


@register_table("rl-learning-signal", "docs/results/rl_design.json")
def _learning_signal(data: dict[str, Any]) -> Rows:
    """Per-step mean training reward of the cascade, PID and 0 A under each reward transform, and the share
    of the range that separates the cascade from PID."""
    rows = data["learning_signal"]
    first = rows[0]
    header = [
        "training reward",
        f"cascade ({first['rmse_cascade']:.1f} N)",
        f"PID ({first['rmse_pid']:.1f} N)",
        f"0 A ({first['rmse_passive-off']:.0f} N)",
        "(cascade − PID) / range",
    ]
    body = [
        [r["transform"], *(f"{r[k]:.3g}" for k in ("reward_cascade", "reward_pid", "reward_passive-off")),
         f"{r['separation']:.4f}"]
        for r in rows
    ]  # fmt: skip
    return header, body


@register_table("throughput-random", "docs/results/throughput_random.json", align="lrrl")
def _throughput_random(data: dict[str, Any]) -> Rows:
    """The training mix against the default env at N rows: resets, a whole episode, the memory floor, memory."""
    n = data["num_envs"]
    resets = data["vector_reset_all_rows_s_by_scenario"]
    default, mix = data["default_episode_s"], data["training_mix_episode_s"]
    rows = [[f"reset of {n} rows: {name}", f"{s:.3f} s", "", "≤ 0.2 s"] for name, s in resets.items()]
    later, mix_later = data["default_later_episode_s"], data["training_mix_later_episode_s"]
    rows += [
        [f"one whole episode of {n} rows (reset and 15 000 steps): default env", f"{default:.2f} s", "1.00", ""],
        ["the same: training mix", f"{mix:.2f} s", f"{mix / default:.2f}", "≤ 1.5 × default"],
        [
            "of which the plant's memory alone (no env)",
            f"{data['training_mix_memory_run_s']:.2f} s",
            f"{data['ratio_memory_run_over_default_episode']:.2f}",
            "",
        ],
        ["a later episode in the same env: default env", f"{later:.2f} s", "1.00", ""],
        ["the same: training mix", f"{mix_later:.2f} s", f"{mix_later / later:.2f}", "≤ 1.5 × default"],
    ]
    for name in ("default", "training_mix"):
        m = data[f"{name}_memory"]
        rows.append([f"reset peak allocation, {name.replace('_', ' ')}", f"{m['reset_peak_mib']:.0f} MiB", "", ""])
    return ["measurement", "figure", "× default episode", "target"], rows


@register_table("reset-compare", "docs/results/reset_compare.json", align="llrrl")
def _reset_compare(data: dict[str, Any]) -> Rows:
    """``benchmarks/reset_compare.py``: the training mix's reset by each checkout, alternating, in one session."""
    rows = [
        [
            f"`{c['commit']}`",
            ", ".join(f"{t:.3f}" for t in c["rounds_s"]),
            f"{c['median_s']:.3f} s",
            f"{c['ratio_to_first']:.2f}",
            "≤ 0.2 s",
        ]
        for c in data["checkouts"]
    ]
    return ["code", f"reset of {data['rows']} rows, each round (s)", "median", "× the first", "target"], rows


@register_table("throughput", "docs/results/throughput.json", align="lrrrl")
def _throughput(data: dict[str, Any]) -> Rows:
    """``benchmarks/throughput.py``: the env and the cascade against Gymnasium's references, one run."""
    p, n = data["pendulum_us_per_step"], data["num_envs"]
    rows = [
        ["single env step, Hammerstein plant (µs)", f"{data['mrdamper_hammerstein_us_per_step']:.2f}",
         f"{p:.2f}", f"{data['ratio_hammerstein_over_pendulum']:.2f}", "≤ 0.7"],
        ["single env step, linear plant (µs)", f"{data['mrdamper_linear_us_per_step']:.2f}", f"{p:.2f}",
         f"{data['ratio_linear_over_pendulum']:.2f}", ""],
        ["the same with each reset spread over its episode (µs)",
         f"{data['mrdamper_hammerstein_us_per_step_with_resets']:.2f}",
         f"{data['pendulum_us_per_step_with_resets']:.2f}", f"{data['ratio_with_resets']:.2f}", ""],
        ["cascade predict, one observation (µs)", f"{data['cascade_us_per_step_single']:.2f}", f"{p:.2f}",
         f"{data['cascade_us_per_step_single'] / p:.2f}", "≤ 0.5"],
        [f"cascade predict, per row of {n} (µs)", f"{data['cascade_us_per_step_per_row_batched']:.2f}", "", "", ""],
        [f"vector env, {n} rows (env-steps/s; CartPoleVectorEnv)", f"{data['mrdamper_vector_steps_per_s']:.3g}",
         f"{data['cartpole_vector_steps_per_s']:.3g}", f"{data['ratio_vector_over_cartpole']:.2f}", "≥ 0.8"],
    ]  # fmt: skip
    return ["measurement", "ours", "reference (Pendulum-v1)", "ratio", "target"], rows


@register_table("plant-kernels", "docs/results/plant_kernels.json", align="lrrrl")
def _plant_kernels(data: dict[str, Any]) -> Rows:
    """``benchmarks/plant_kernels.py``: the compiled plant recurrences against the NumPy code they replaced."""
    n, h = data["num_envs"], data["hysteresis_step"]
    rows = [[f"hysteresis units' step, {n} rows × {data['hidden_units']} units (µs per sample)",
             f"{h['numpy_us_per_sample']:.1f}", f"{h['compiled_us_per_sample']:.1f}", f"{h['ratio']:.2f}",
             "yes" if h["bitwise"] else "NO"]]  # fmt: skip
    for name, f in data["forced_from_memory"].items():
        rows.append(
            [f"forces along {data['window']} samples × {n} rows, {name} (ms)", f"{f['numpy_ms_per_window']:.1f}",
             f"{f['compiled_ms_per_window']:.1f}", f"{f['ratio']:.2f}", "yes" if f["bitwise"] else "NO"]
        )  # fmt: skip
    th = data.get("tanh")
    if th is not None:
        rows.append(
            [f"tanh of {th['values']:.0e} values, libm's in compiled code (ns per value)",
             f"{th['numpy_ns_per_value']:.2f}", f"{th['libm_ns_per_value']:.2f}", f"{th['ratio']:.1f}",
             f"no: {th['fraction_differing']:.0%} differ, ≤ {th['max_ulp']} ulp"]
        )  # fmt: skip
    return ["recurrence", "NumPy", "compiled", "× NumPy", "bitwise"], rows


@register_table("rl-throughput", "docs/results/rl_throughput.json", align="lrrrrl")
def _rl_throughput(data: dict[str, Any]) -> Rows:
    """SB3 training env-steps/s on the training env against Pendulum-v1 (medians), with the env's share of it."""
    rows = []
    for algo in ("ppo", "sac"):
        d = data[algo]
        per_run = ", ".join(f"{r:.2f}" for r in d.get("ratio_per_run", [d["ratio"]]))
        rows.append(
            [algo.upper(), f"{d['ours']:.0f}", f"{d['pendulum']:.0f}", f"{d['ratio']:.2f} ({per_run})",
             f"{d['env_share']:.0%} ({d['pendulum_env_share']:.0%})", "≥ 1.0"]
        )  # fmt: skip
    header = ["algorithm", "ours (steps/s)", "Pendulum-v1 (steps/s)", "ratio (per run)", "in the env (Pendulum)"]
    return [*header, "goal"], rows


@register_table("reproduce", "docs/results/reproduce.json", align="lrrrl")
def _reproduce(data: dict[str, Any]) -> Rows:
    """``benchmarks/reproduce.py``: a ``mrdamper evaluate`` run against another, per policy: the rows equal to the
    bit and the largest relative RMSE difference (with the row's two figures)."""
    rows = []
    for name, p in data["policies"].items():
        where = "" if p["at"] is None else f"{p['at']}: {p['reference_rmse']:.3f} → {p['other_rmse']:.3f} N"
        rows.append([name, str(p["rows"]), str(p["identical"]), f"{p['max_relative']:.2g}", where])
    return ["policy", "rows", "equal to the bit", "largest relative difference", "where"], rows


@register_table("evaluate-speed", "docs/results/evaluate_speed.json", align="lrrrl")
def _evaluate_speed(data: dict[str, Any]) -> Rows:
    """``mrdamper evaluate``'s defaults by how they are run (one after the other, same machine), and the CLI."""
    rows = [
        [c["configuration"], f"{c['wall_s']:.1f}", f"{c['cpu_s']:.1f}", f"{c['ratio']:.2f}", ""]
        for c in data["configurations"]
    ]
    if "cli_wall_s" in data:
        cli = f"{data['cli_wall_s']:.1f}"
        rows.append(["`mrdamper evaluate` (CLI: imports, tables, plots)", cli, "", "", "≤ 60 s"])
    if "cli_cold_jit_wall_s" in data:
        cold = f"{data['cli_cold_jit_wall_s']:.1f}"
        rows.append(["the same with an empty Numba cache (every kernel compiled)", cold, "", "", "≤ 60 s"])
    rows.append(["same figures in every configuration (bitwise)", "yes" if data["same_figures"] else "NO", "", "", ""])
    return ["how it runs", "wall (s)", "CPU (s)", "× first", "target"], rows


@register_table("evaluate-speed-parts", "docs/results/evaluate_speed.json", align="lrrrl")
def _evaluate_speed_parts(data: dict[str, Any]) -> Rows:
    """Where the main job's time goes: each process of the last configuration, its policies' compute and the rest."""
    rows = []
    for j, part in enumerate(data["parts"]):
        own = sorted(part["policy_s"].items(), key=lambda x: -x[1])
        rows.append([
            str(j), f"{part['wall_s']:.1f}", f"{sum(t for _, t in own):.1f}", f"{part['rest_s']:.1f}",
            ", ".join(f"{name} {t:.1f}" for name, t in own),
        ])  # fmt: skip
    return ["process", "wall (s)", "policies' compute (s)", "envs, episodes, bookkeeping (s)", "per policy (s)"], rows


@register_table("leak", "docs/results/leak.json")
def _leak(data: dict[str, Any]) -> Rows:
    """RMSE (N) of every policy on the v0 observation and on v1's, the same episodes (``benchmarks/leak.py``)."""
    policies = data["policies"]
    rows = []
    for sc, cells in data["table"].items():
        v0, v1 = sorted(next(iter(cells.values())))
        rows.append([sc, *(f"{_f(cells[p][v0])} → {_f(cells[p][v1])}" for p in policies)])
    return ["scenario", *(f"{p} v0 → v1" for p in policies)], rows


@register_table("causal-rates", "docs/results/causal_rates.json")
def _causal_rates(data: dict[str, Any]) -> Rows:
    """The cascade's RMSE (N) with the observation's F*', F*'' from backward differences or a TD (several ω)."""
    keys = list(data["geometric_mean"])
    rows = [[sc, *(_f(row[k], 2) for k in keys)] for sc, row in data["table"].items()]
    rows.append(["geometric mean", *(_f(data["geometric_mean"][k], 2) for k in keys)])
    names = [k if k == "backward" else f"TD, ω = {k[3:]} rad/s" for k in keys]
    return ["scenario", *(f"{n} (N)" for n in names)], rows


# ---- the structures in the loop (benchmarks/structure.py) ----------------------------------------------
def _g(x: float | None, digits: int = 2) -> str:
    """``x`` with ``digits`` decimals; "—" for None or NaN (a row without a demand has no tracking error)."""
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def structure_rows(structure: str, rows: list[dict[str, Any]]) -> Rows:
    """A structure comparison's table (``mrdamper.structure_evaluation``): a building's J-indices (normalised by
    the uncontrolled row) or a car's metrics (beside passive-off), the tracking RMSE beside them."""
    from mr_env.structures.metrics import BUILDING_METRICS, REFERENCE, j_indices

    f = _g
    if structure not in REFERENCE:
        raise ValueError(f"unknown structure {structure!r}; accepted: {', '.join(REFERENCE)}")
    ref = next(r for r in rows if r["controller"] == REFERENCE[structure])
    if structure == "building":
        header = ["controller", "J peak drift", "J rms drift", "J peak acc", "J rms acc", "J peak shear",
                  "J rms shear", "peak drift mm", "peak acc m/s²", "peak F N", "RMSE N", "RMSE diss. N"]  # fmt: skip
        cells = []
        for r in rows:
            j = j_indices(r, ref)
            cells.append(
                [
                    r["controller"],
                    *(f(j[f"J_{m}"], 3) for m in BUILDING_METRICS),
                    f(r["peak_drift"] * 1e3, 3),
                    f(r["peak_acceleration"]),
                    f(r["peak_force"], 0),
                    f(r["tracking_rmse"], 1),
                    f(r["tracking_rmse_dissipative"], 1),
                ]  # fmt: skip
            )
        return header, cells
    header = ["controller", "rms acc m/s²", "W_k rms acc m/s²", "vs passive-off", "rms travel mm", "peak travel mm",
              "rms tyre load / static", "peak F N", "RMSE N", "RMSE diss. N"]  # fmt: skip
    cells = [
        [
            r["controller"],
            f(r["rms_acceleration"], 3),
            f(r["rms_weighted_acceleration"], 3),
            f(r["rms_weighted_acceleration"] / ref["rms_weighted_acceleration"], 3),
            f(r["rms_travel"] * 1e3, 2),
            f(r["peak_travel"] * 1e3, 2),
            f(r["rms_tyre_load"], 4),
            f(r["peak_force"], 0),
            f(r["tracking_rmse"], 1),
            f(r["tracking_rmse_dissipative"], 1),
        ]  # fmt: skip
        for r in rows
    ]
    return header, cells


def _pearson(x: list[float], y: list[float]) -> float:
    """Pearson's r of two equally long samples (NaN where either is constant or shorter than 3)."""
    n = len(x)
    if n < 3:
        return math.nan
    mx, my = sum(x) / n, sum(y) / n
    sxy = sum((a - mx) * (b - my) for a, b in zip(x, y, strict=True))
    sxx, syy = sum((a - mx) ** 2 for a in x), sum((b - my) ** 2 for b in y)
    return sxy / math.sqrt(sxx * syy) if sxx > 0 and syy > 0 else math.nan


def structure_tracking(structure: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Does better tracking buy a better structure? The inner loops under one outer law (the rows named
    ``outer+inner``): per inner loop its tracking RMSE (N, all and dissipative samples) and the structure's
    ratios to the reference row (the J-indices; the car's metrics over passive-off's), the lowest of each column
    at the table's three decimals (ties shared), and Pearson's r across the inner loops between the tracking RMSE
    and each ratio (> 0: the better tracker is the better structure)."""
    from mr_env.structures.metrics import BUILDING_METRICS, CAR_METRICS, REFERENCE

    metrics = BUILDING_METRICS if structure == "building" else CAR_METRICS
    ref = next(r for r in rows if r["controller"] == REFERENCE[structure])
    loops = [r for r in rows if "+" in r["controller"]]
    if len(loops) < 2:
        raise ValueError(f"{structure}: {len(loops)} inner loop(s) under the outer law; the comparison needs two")
    ratio = {m: [r[m] / ref[m] for r in loops] for m in metrics}
    errors = {k: [r[k] for r in loops] for k in ("tracking_rmse", "tracking_rmse_dissipative")}
    columns = {**{k: (v, 1) for k, v in errors.items()}, **{m: (v, 3) for m, v in ratio.items()}}
    best = {k: min(round(x, d) for x in v) for k, (v, d) in columns.items()}
    winners = {k: [r["controller"] for r, x in zip(loops, v, strict=True) if round(x, d) == best[k]]
               for k, (v, d) in columns.items()}  # fmt: skip
    r = {e: {m: _pearson(errors[e], ratio[m]) for m in metrics} for e in errors}
    return {"loops": loops, "ratio": ratio, "columns": columns, "winners": winners, "r": r, "metrics": metrics}


_TRACKING_LABELS = {
    "tracking_rmse": "RMSE N",
    "tracking_rmse_dissipative": "RMSE diss. N",
    "peak_drift": "J peak drift",
    "rms_drift": "J rms drift",
    "peak_acceleration": "J peak acc",
    "rms_acceleration": "J rms acc",
    "peak_base_shear": "J peak shear",
    "rms_base_shear": "J rms shear",
    "rms_weighted_acceleration": "W_k rms acc",
    "rms_travel": "rms travel",
    "peak_travel": "peak travel",
    "rms_tyre_load": "rms tyre load",
}


def structure_tracking_rows(structure: str, rows: list[dict[str, Any]]) -> Rows:
    """:func:`structure_tracking` as a table: a row per inner loop (the lowest of each column in bold), then
    Pearson's r of each ratio with the RMSE and with the dissipative RMSE."""
    t = structure_tracking(structure, rows)
    label = dict(_TRACKING_LABELS, rms_acceleration="J rms acc" if structure == "building" else "rms acc")
    suffix = "" if structure == "building" else " ÷ passive-off"
    keys = list(t["columns"])
    header = ["inner loop", *(label[k] + ("" if k.startswith("tracking") else suffix) for k in keys)]
    cells = []
    for i, row in enumerate(t["loops"]):
        out = [row["controller"]]
        for k in keys:
            values, digits = t["columns"][k]
            text = f"{values[i]:.{digits}f}"
            out.append(f"**{text}**" if row["controller"] in t["winners"][k] else text)
        cells.append(out)
    for e, name in (("tracking_rmse", "RMSE"), ("tracking_rmse_dissipative", "RMSE diss.")):
        cells.append([f"r with {name}", "—", "—", *(_g(t["r"][e][m]) for m in t["metrics"])])
    return header, cells


def structure_tracking_answer(structure: str, rows: list[dict[str, Any]]) -> str:
    """:func:`structure_tracking` in one sentence: the best tracker against the first inner loop (the field's
    baseline, clipped-optimal by default) column by column, what the best and the worst tracker are lowest in, and
    the correlation."""
    t = structure_tracking(structure, rows)
    label = dict(_TRACKING_LABELS, rms_acceleration="J rms acc" if structure == "building" else "rms acc")
    what = "J-indices" if structure == "building" else "ratios to passive-off"
    rmse = {r["controller"]: r["tracking_rmse"] for r in t["loops"]}
    ranked = sorted(rmse, key=rmse.get)
    index = {r["controller"]: i for i, r in enumerate(t["loops"])}

    def listed(names: list[str]) -> str:
        return f" ({', '.join(label[m] for m in names)})" if names else ""

    def lowest(name: str) -> str:
        won = [m for m in t["metrics"] if name in t["winners"][m]]
        return f"{name} ({rmse[name]:.1f} N) is lowest in {len(won) or 'none'}{listed(won)}"

    best, base = ranked[0], t["loops"][0]["controller"]
    sentence = f"{structure}: the best tracker, {lowest(best)} of the {len(t['metrics'])} {what}"
    if base != best:
        shown = {m: [round(v, 3) for v in t["ratio"][m]] for m in t["metrics"]}
        i, j = index[best], index[base]
        better = [m for m in t["metrics"] if shown[m][i] < shown[m][j]]
        worse = [m for m in t["metrics"] if shown[m][i] > shown[m][j]]
        ties = len(t["metrics"]) - len(better) - len(worse)
        sentence += (
            f"; against {base} ({rmse[base]:.1f} N) it is lower in {len(better)}{listed(better)}, equal in {ties}, "
            f"higher in {len(worse)}{listed(worse)}"
        )
    rs = [x for x in t["r"]["tracking_rmse"].values() if math.isfinite(x)]
    spread = f"from {min(rs):.2f} to {max(rs):.2f}" if rs else "undefined"
    return (
        f"{sentence}; the worst tracker, {lowest(ranked[-1])}. Across the {len(ranked)} inner loops Pearson's r "
        f"between the tracking RMSE and each of the {what} runs {spread} (> 0: the better tracker, the better "
        "structure)."
    )


@register_table("structure-tracking-building", "docs/results/structure.json")
def _structure_tracking_building(data: dict[str, Any]) -> Rows:
    return structure_tracking_rows("building", data["scenarios"]["building"]["rows"])


@register_table("structure-tracking-car", "docs/results/structure.json")
def _structure_tracking_car(data: dict[str, Any]) -> Rows:
    return structure_tracking_rows("quarter-car", data["scenarios"]["quarter-car"]["rows"])


def _answers(cases: list[dict[str, Any]], plant: bool = False) -> Rows:
    """A one-column table: :func:`structure_tracking_answer` for each case (``structure``, ``rows``; ``plant``: the
    case's plant first)."""
    answers = [
        (f"{c['plant']}, " if plant else "") + structure_tracking_answer(c["structure"], c["rows"]) for c in cases
    ]
    return ["what the measurement says (generated from the JSON)"], [[a] for a in answers]


@register_table("structure-tracking-answer", "docs/results/structure.json", align="l")
def _structure_tracking_answer(data: dict[str, Any]) -> Rows:
    return _answers(list(data["scenarios"].values()))


@register_table("structure-building", "docs/results/structure.json")
def _structure_building(data: dict[str, Any]) -> Rows:
    return structure_rows("building", data["scenarios"]["building"]["rows"])


@register_table("structure-car", "docs/results/structure.json")
def _structure_car(data: dict[str, Any]) -> Rows:
    return structure_rows("quarter-car", data["scenarios"]["quarter-car"]["rows"])


@register_table("structure-building-rig", "docs/results/structure-rig.json")
def _structure_building_rig(data: dict[str, Any]) -> Rows:
    return structure_rows("building", data["scenarios"]["building"]["rows"])


EVALUATE_STRUCTURES = "docs/results/evaluate-structures/structures.json"


def _evaluate_case(data: dict[str, Any], structure: str) -> dict[str, Any]:
    """The first case of ``structure`` in a ``mrdamper evaluate --structures`` JSON."""
    cases = [c for c in data["scenarios"].values() if c["structure"] == structure]
    if not cases:
        raise ValueError(f"no {structure} case among {', '.join(data['scenarios'])}")
    return cases[0]


@register_table("evaluate-structures-building", EVALUATE_STRUCTURES)
def _evaluate_structures_building(data: dict[str, Any]) -> Rows:
    return structure_rows("building", _evaluate_case(data, "building")["rows"])


@register_table("evaluate-structures-car", EVALUATE_STRUCTURES)
def _evaluate_structures_car(data: dict[str, Any]) -> Rows:
    return structure_rows("quarter-car", _evaluate_case(data, "quarter-car")["rows"])


@register_table("evaluate-structures-answer", EVALUATE_STRUCTURES, align="l")
def _evaluate_structures_answer(data: dict[str, Any]) -> Rows:
    return _answers(list(data["scenarios"].values()), plant=True)


@register_table("structure-timing", "docs/results/structure-timing.json")
def _structure_timing(data: dict[str, Any]) -> Rows:
    rows = [
        [plant, name, f"{r['us_per_step']:.1f}", f"{r['episode_ratio']:.2f}", f"{r['first_episode_s']:.2f}"]
        for plant, envs in data["envs"].items()
        for name, r in envs.items()
    ]
    return ["plant", "env", "µs per step", "episode ÷ force-tracking episode", "first episode s"], rows


@register_table("structure-agent", "docs/results/structure-agent.json")
def _structure_agent(data: dict[str, Any]) -> Rows:
    header = ["controller", "J peak drift", "J rms drift", "J peak acc", "J rms acc", "peak drift mm", "peak acc m/s²"]
    rows = [
        [
            name,
            *(f"{r[k]:.3f}" for k in ("J_peak_drift", "J_rms_drift", "J_peak_acceleration", "J_rms_acceleration")),
            f"{r['peak_drift'] * 1e3:.3f}",
            f"{r['peak_acceleration']:.2f}",
        ]  # fmt: skip
        for name, r in data["rows"].items()
    ]
    return header, rows


# ---- RL fine-tuning from the clone (docs/rl.md) ----------------------------------------------------------
@register_table("finetune-runs", "docs/results/finetune.json")
def _finetune_runs(data: dict[str, Any]) -> Rows:
    """Fine-tuning runs (``python -m agents.curves LABEL=FOLDER ... --json``): their settings and the periodic
    evaluation's RMSE (N) at each step count any of them reached."""
    runs = data["runs"]
    steps = sorted({t for r in runs for t in r["timesteps"]})

    def settings(r: dict[str, Any]) -> str:
        s = r["settings"]
        if max(r["timesteps"]) == 0:
            return "the clone (0 RL steps)"
        bc = "kept" if not s.get("bc_anneal") else f"annealed over {s['bc_anneal'] // 1000} k"
        return f"{s['policy']}, {s['reward']} reward, γ {s['gamma']:.3f}, α {s['td3bc_alpha']:g}, BC {bc}"

    rows = []
    for r in runs:
        at = dict(zip(r["timesteps"], r["rmse"], strict=True))
        rows.append([r["label"], settings(r), *(_f(at[t]) if t in at else "" for t in steps)])
    return ["run", "settings", *(f"{t // 1000} k" for t in steps)], rows


@register_table("ppo-kl-runs", "docs/results/ppo_kl.json")
def _ppo_kl_runs(data: dict[str, Any]) -> Rows:
    """PPO runs with a KL term to the clone (``python -m agents.curves LABEL=FOLDER ... --json``): their KL weight
    and learning rate, and the periodic evaluation's RMSE (N) at the start, its best and at the end."""
    rows = []
    for r in data["runs"]:
        s, rmse = r["settings"], r["rmse"]
        best = min(range(len(rmse)), key=rmse.__getitem__)
        kl = "–" if s.get("kl_coef") is None else f"{s['kl_coef']:g}"
        rows.append([r["label"], kl, f"{s.get('learning_rate') or 0:g}", f"{r['timesteps'][-1] / 1e6:g} M",
                     _f(rmse[0]), f"{_f(rmse[best])} ({r['timesteps'][best] / 1e6:g} M)", _f(rmse[-1])])  # fmt: skip
    return ["run", "KL weight", "learning rate", "steps", "start (N)", "best (N) (at)", "end (N)"], rows


@register_table("critic-gradient", "docs/results/critic_gradient.json", align="lrrrrr")
def _critic_gradient(data: dict[str, Any]) -> Rows:
    """``benchmarks/critic_gradient.py``: how often a fine-tuning critic's ∂Q/∂a points where the cascade's
    correction does, on the states its agent visits."""
    rows = [
        [r.get("label") or r["folder"], f"{r['timesteps'] // 1000} k", f"{r['agreement']:.3f}",
         f"{r['correlation']:.3f}", f"{r['gradient_rms']:.3g}", f"{r['q_rms']:.3g}"]
        for r in data["runs"]
    ]  # fmt: skip
    return ["run (checkpoint)", "steps", "sign agreement", "r", "RMS ∂Q/∂a", "RMS Q"], rows


@register_table("float32-sensitivity", "docs/results/float32_sensitivity.json")
def _float32_sensitivity(data: dict[str, Any]) -> Rows:
    """``benchmarks/float32_sensitivity.py``: each agent's RMSE and max |e| (N) with its rows inferred together and
    one by one (float32 rounding alone)."""
    agents = list(data["table"])
    scenarios = list(data["table"][agents[0]])
    header = ["scenario", *(f"{a} {m} (N)" for a in agents for m in ("RMSE", "max |e|"))]
    rows = []
    for sc in scenarios:
        cells = [sc]
        for a in agents:
            c = data["table"][a][sc]
            t, o = c["together"], c["one by one"]
            cells += [f"{t['rmse']:.2f} → {o['rmse']:.2f}", f"{t['max_error']:.1f} → {o['max_error']:.1f}"]
        rows.append(cells)
    change = data["largest_relative_change"]
    rows.append(["largest relative change", *(f"{change[a][m]:.1%}" for a in agents for m in ("rmse", "max_error"))])
    return header, rows
