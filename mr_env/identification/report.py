"""Figures and metrics of identified models: ``mrdamper report`` (paper Figs. 2-5, 8 and 10).

* Fig. 8: Hammerstein model (forward RNN -> G(s)) vs data at 0.131 m/s for every constant current 0-1 A,
  and its error (paper: within 40 N);
* Fig. 10: inverse model current vs the true current at 0.524 m/s, and its error (paper: within 0.05 A);
* Figs. 2-5: the data's characteristics (``figures.plot_characteristics``);
* a metrics table (Markdown and JSON): RMSE and max |error| per velocity and current.

The metrics use the *validation* tests (the same split as ``mrdamper identify``:
``data.split_train_validation``, by default 30 % of the tests, spread over velocities and currents), each
simulated from the zero state over the whole test and scored on its last period (start-up of the RNN
state and of G(s) excluded; measured tests, which ramp up and stop mid-cycle, over all but the first
``settle`` seconds). Figs. 8 and 10 show every current at their velocity, as the paper does;
the legend marks the validation tests, and the targets are also reported over all currents.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mr_env.identification.data import DamperTest
from mr_env.identification.loading import load_tests
from mr_env.identification.properties import is_constant_current, model_io, test_max_velocity
from mr_env.identification.validation import DEFAULT_SETTLE, evaluate, evaluation_mask, predict, summarize
from mr_env.plants.model_file import load_model
from mr_env.plants.rnn import RNNModel

#: The paper's validation targets (ERRATA.md): (velocity m/s, bound).
FORWARD_TARGET = (0.131, 40.0)  # N
INVERSE_TARGET = (0.524, 0.05)  # A


def at_velocity(tests: Sequence[DamperTest], v_max: float, rtol: float = 0.03) -> list[DamperTest]:
    """The paper's constant-current tests (0-1 A; ``meta["family"]`` "paper" or unset) whose peak velocity
    is within ``rtol`` of ``v_max`` (m/s), by current."""
    chosen = [t for t in tests if is_constant_current(t) and abs(test_max_velocity(t) - v_max) <= rtol * v_max
              and t.meta.get("family", "paper") == "paper"]  # fmt: skip
    return sorted(chosen, key=lambda t: float(t.current[0]))


def target_check(model: RNNModel, tests: Sequence[DamperTest], v_max: float, bound: float,
                 settle: float = DEFAULT_SETTLE) -> dict[str, Any] | None:  # fmt: skip
    """Max |error| over all constant-current tests at ``v_max`` vs the paper's ``bound`` (None without any)."""
    sel = at_velocity(tests, v_max)
    if not sel:
        return None
    rows = evaluate(model, sel, "", settle)
    worst = max(r["max_error"] for r in rows)
    return {
        "velocity": v_max,
        "bound": bound,
        "unit": model.output.unit,
        "max_error": worst,
        "rmse": float(np.sqrt(np.mean([r["rmse"] ** 2 for r in rows]))),
        "met": bool(worst <= bound),
        "n_tests": len(rows),
        "per_current": {f"{r['current']:g}": {"rmse": r["rmse"], "max_error": r["max_error"]} for r in rows},
    }


def identification_metrics(
    forward: RNNModel | None, inverse: RNNModel | None, val_tests: Sequence[DamperTest],
    all_tests: Sequence[DamperTest] | None = None, settle: float = DEFAULT_SETTLE,
) -> dict[str, Any]:  # fmt: skip
    """Paper targets and per-velocity/per-current metrics of the models on the validation tests.

    With ``all_tests`` the targets are also checked over every current at the target velocity, as the
    paper's Figs. 8 and 10 show them (training tests included: a fit figure, not a generalisation one).
    """
    out: dict[str, Any] = {"settle_s": settle, "split": "validation tests"}
    for kind, model, target in (("forward", forward, FORWARD_TARGET), ("inverse", inverse, INVERSE_TARGET)):
        if model is None:
            continue
        use = [t for t in val_tests if kind == "forward" or is_constant_current(t)]
        out[kind] = {
            "target": target_check(model, use, *target, settle=settle),
            **summarize(evaluate(model, use, "validation", settle), model.output.unit),
        }
        if all_tests is not None:
            out[kind]["target_all_currents"] = target_check(model, all_tests, *target, settle=settle)
    if forward is not None and inverse is not None:
        out["round_trip"] = round_trip(forward, inverse, [t for t in val_tests if is_constant_current(t)], settle)
    return out


def round_trip(
    forward: Any, inverse: Any, tests: Sequence[DamperTest], settle: float = DEFAULT_SETTLE
) -> dict[str, Any]:
    """Inverse then forward on each test: i_hat = inverse(F, x, v), F_rt = forward(i_hat, x, v); the force
    error F_rt - F (N) and the current error i_hat - i (A), RMSE and max over the tests."""
    from dataclasses import replace

    rows = []
    for t in tests:
        i_hat = predict(inverse, t)
        f_rt = predict(forward, replace(t, current=i_hat))
        m = evaluation_mask(t, settle)
        ef, ei = (f_rt - t.force)[m], (i_hat - t.current)[m]
        rows.append({
            "test": t.name,
            "force_rmse": float(np.sqrt(np.mean(ef**2))),
            "force_max": float(np.abs(ef).max()),
            "current_rmse": float(np.sqrt(np.mean(ei**2))),
            "current_max": float(np.abs(ei).max()),
        })  # fmt: skip
    agg = {k: (float(np.sqrt(np.mean([r[k] ** 2 for r in rows]))) if "rmse" in k else max(r[k] for r in rows))
           for k in ("force_rmse", "force_max", "current_rmse", "current_max")} if rows else {}  # fmt: skip
    return {"n_tests": len(rows), **agg, "tests": rows}


def markdown_table(metrics: dict[str, Any]) -> str:
    """The metrics as Markdown: targets, then a velocity x current table per model."""
    lines = ["# Identification metrics", "",
             f"Validation tests (never used for gradients), each simulated from the zero state; the last period "
             f"of a generated constant-current test (else all after the first {metrics['settle_s']} s) is scored.",
             ""]  # fmt: skip
    lines += ["| model | velocity (m/s) | max abs error | paper target | met | RMSE |", "|---|---|---|---|---|---|"]
    for kind in ("forward", "inverse"):
        if kind in metrics:
            for key, label in (("target", "validation tests"), ("target_all_currents", "all tests")):
                tg = metrics[kind].get(key)
                if not tg:
                    continue
                lines.append(
                    f"| {kind} ({label}, {tg['n_tests']} currents) | {tg['velocity']} | {tg['max_error']:.4g} "
                    f"{tg['unit']} | {tg['bound']:g} {tg['unit']} | {'yes' if tg['met'] else 'no'} "
                    f"| {tg['rmse']:.4g} {tg['unit']} |"
                )
    for kind in ("forward", "inverse"):
        if kind not in metrics:
            continue
        m = metrics[kind]
        rows = [r for r in m["tests"] if r["current"] is not None]
        vels = sorted({r["v_max"] for r in rows})
        curs = sorted({r["current"] for r in rows})
        cell = {(r["v_max"], r["current"]): r for r in rows}
        lines += ["", f"## {kind}: RMSE / max abs error ({m['unit']}) by peak velocity and current", ""]
        lines.append("| I (A) | " + " | ".join(f"{v:g} m/s" for v in vels) + " |")
        lines.append("|---" * (len(vels) + 1) + "|")
        for c in curs:
            vals = [cell.get((v, c)) for v in vels]
            cells = [f"{r['rmse']:.3g} / {r['max_error']:.3g}" if r else "-" for r in vals]
            lines.append(f"| {c:g} | " + " | ".join(cells) + " |")
        others = [r for r in m["tests"] if r["current"] is None]
        if others:
            lines += ["", f"Time-varying-current tests ({m['unit']}): "
                      + ", ".join(f"{r['test']} {r['rmse']:.3g} / {r['max_error']:.3g}" for r in others)]  # fmt: skip
        rel = m["overall"].get("relative_rmse")
        if kind == "inverse" and metrics.get("round_trip", {}).get("n_tests"):
            rt = metrics["round_trip"]
            lines.append(
                f"\nRound trip inverse → forward on the {rt['n_tests']} constant-current validation tests: "
                f"force RMSE {rt['force_rmse']:.3g} N, max {rt['force_max']:.3g} N "
                f"(current RMSE {rt['current_rmse']:.3g} A, max {rt['current_max']:.3g} A)."
            )
        rel_text = f", RMSE / RMS of the target {rel:.3g}" if rel is not None else ""
        lines.append(f"\nOverall: RMSE {m['overall']['rmse']:.4g}, max abs error {m['overall']['max_error']:.4g} "
                     f"{m['unit']} over {m['overall']['n_tests']} tests{rel_text}.")  # fmt: skip
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------------------
# figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_forward(model: RNNModel, tests: Sequence[DamperTest], path: Path, v_max: float = FORWARD_TARGET[0],
                 bound: float = FORWARD_TARGET[1], settle: float = DEFAULT_SETTLE,
                 validation: set[str] | None = None) -> Path | None:  # fmt: skip
    """Fig. 8: Hammerstein model vs data at ``v_max`` for each current, (a) force-time, (b) force-velocity,
    (c) error; returns the file, or None without tests at that velocity."""
    sel = at_velocity(tests, v_max)
    if not sel:
        return None
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.8))
    cmap = plt.get_cmap("viridis")
    worst = 0.0
    for k, test in enumerate(sel):
        m = evaluation_mask(test, settle)
        f_model = predict(model, test)
        t = test.t[m] - test.t[m][0]
        c = cmap(k / max(len(sel) - 1, 1))
        lab = f"{test.current[0]:g} A" + (" (val)" if validation and test.name in validation else "")
        ax[0].plot(t, test.force[m], color=c, lw=1.4, label=lab)
        ax[0].plot(t, f_model[m], color="k", lw=0.7, ls="--")
        ax[1].plot(test.v[m], test.force[m], color=c, lw=1.4)
        ax[1].plot(test.v[m], f_model[m], color="k", lw=0.7, ls="--")
        err = f_model[m] - test.force[m]
        worst = max(worst, float(np.max(np.abs(err))))
        ax[2].plot(t, err, color=c, lw=0.9)
    ax[0].set(xlabel="time in the scored part (s)", ylabel="force (N)", title="(a) data (colour) vs model (dashed)")
    ax[0].legend(fontsize=7, ncol=2)
    ax[1].set(xlabel="piston velocity (m/s)", ylabel="force (N)", title="(b) force-velocity")
    for s in (-bound, bound):
        ax[2].axhline(s, color="r", lw=0.8, ls=":")
    ax[2].set(xlabel="time in the scored part (s)", ylabel="model - data (N)",
              title=f"(c) error: max |e| = {worst:.1f} N (paper: {bound:g} N)")  # fmt: skip
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"Fig. 8 equivalent: Hammerstein model (RNN + G(s)) at {v_max:g} m/s; (val) = validation test")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_inverse(model: RNNModel, tests: Sequence[DamperTest], path: Path, v_max: float = INVERSE_TARGET[0],
                 bound: float = INVERSE_TARGET[1], settle: float = DEFAULT_SETTLE,
                 validation: set[str] | None = None) -> Path | None:  # fmt: skip
    """Fig. 10: inverse model current vs true current at ``v_max``, (a) currents, (b) error."""
    sel = at_velocity(tests, v_max)
    if not sel:
        return None
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8))
    cmap = plt.get_cmap("viridis")
    worst = 0.0
    for k, test in enumerate(sel):
        m = evaluation_mask(test, settle)
        _, target = model_io(test, "inverse")
        i_model = predict(model, test)
        t = test.t[m] - test.t[m][0]
        c = cmap(k / max(len(sel) - 1, 1))
        ax[0].plot(t, target[m], color=c, lw=1.6)
        ax[0].plot(t, i_model[m], color=c, lw=0.8, ls="--")
        err = i_model[m] - target[m]
        worst = max(worst, float(np.max(np.abs(err))))
        lab = f"{test.current[0]:g} A" + (" (val)" if validation and test.name in validation else "")
        ax[1].plot(t, err, color=c, lw=0.9, label=lab)
    ax[0].set(xlabel="time in the scored part (s)", ylabel="current (A)",
              title="(a) true (solid) vs inverse model (dashed)")  # fmt: skip
    for s in (-bound, bound):
        ax[1].axhline(s, color="r", lw=0.8, ls=":")
    ax[1].set(xlabel="time in the scored part (s)", ylabel="model - true (A)",
              title=f"(b) error: max |e| = {worst:.3f} A (paper: {bound:g} A)")  # fmt: skip
    ax[1].legend(fontsize=7, ncol=2)
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"Fig. 10 equivalent: inverse model at {v_max:g} m/s; (val) = validation test")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------------------
# CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``mrdamper report``."""
    parser.add_argument("data", help="data set file (mrdamper generate-data) or a folder of UTFSM tests")
    parser.add_argument("-o", "--output", default="report", help="output folder (default ./report)")
    parser.add_argument("--forward", default="forward", help="forward model file or shipped name ('none' to skip)")
    parser.add_argument("--inverse", default="inverse", help="inverse model file or shipped name ('none' to skip)")
    parser.add_argument("--ts", type=float, default=None, help="resample the tests to this sample time (s) first")
    parser.add_argument("--fraction", type=float, default=0.7, help="training fraction used by identify (0.7)")
    parser.add_argument("--settle", type=float, default=DEFAULT_SETTLE, help="start-up left out of the metrics, s")
    parser.add_argument("--no-characteristics", action="store_true", help="skip Figs. 2-5")
    parser.add_argument(
        "--forward-velocity",
        type=float,
        default=FORWARD_TARGET[0],
        help=f"peak velocity of Fig. 8, m/s (default the paper's {FORWARD_TARGET[0]})",
    )
    parser.add_argument(
        "--inverse-velocity",
        type=float,
        default=INVERSE_TARGET[0],
        help=f"peak velocity of Fig. 10, m/s (default the paper's {INVERSE_TARGET[0]})",
    )


def run(args: argparse.Namespace) -> int:
    """``mrdamper report``: Figs. 2-5, 8, 10 and the metrics table into ``--output``."""
    from mr_env.identification import data

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    tests, desc = load_tests(args.data, args.ts)
    forward = None if args.forward == "none" else load_model(args.forward, ts=tests[0].ts)
    inverse = None if args.inverse == "none" else load_model(args.inverse, ts=tests[0].ts)
    _, val = data.split_train_validation(tests, fraction=args.fraction)
    val_names = {t.name for t in val}
    written = []
    if not args.no_characteristics:
        try:
            from mr_env.identification.figures import plot_characteristics
        except ImportError as exc:
            print(f"Figs. 2-5 skipped ({exc})")
        else:
            written += [str(p) for p in (plot_characteristics(tests, out) or [])]
    if forward is not None:
        p = plot_forward(forward, tests, out / "fig08_hammerstein.png", args.forward_velocity, settle=args.settle,
                         validation=val_names)  # fmt: skip
        written.append(str(p) if p else f"Fig. 8 skipped: no tests at {args.forward_velocity} m/s")
    if inverse is not None:
        p = plot_inverse(inverse, tests, out / "fig10_inverse.png", args.inverse_velocity, settle=args.settle,
                         validation=val_names)  # fmt: skip
        written.append(str(p) if p else f"Fig. 10 skipped: no tests at {args.inverse_velocity} m/s")
    metrics = identification_metrics(forward, inverse, val, tests, args.settle)
    metrics["data"] = desc
    metrics["models"] = {"forward": getattr(forward, "source", None), "inverse": getattr(inverse, "source", None)}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    md = markdown_table(metrics)
    (out / "metrics.md").write_text(md)
    print(md)
    for w in written + [str(out / "metrics.json"), str(out / "metrics.md")]:
        print("wrote", w)
    return 0
