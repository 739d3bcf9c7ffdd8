"""Validation of identified models on whole tests: each simulated from rest (:func:`predict`,
:func:`predict_many`), scored per test (:func:`evaluate`, :func:`evaluation_mask`), grouped by peak velocity
(:func:`summarize`) and tabulated (:func:`format_table`, :func:`validation_report`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mr_env.identification.data import DamperTest
from mr_env.identification.properties import (
    is_constant_current,
    model_io,
    test_current,
    test_frequency,
    test_max_velocity,
)
from mr_env.plants.linear_block import LinearBlock, LinearBlockParams
from mr_env.plants.rnn import RNNModel

#: Start-up time excluded from the full-test validation metrics (s): RNN state and G(s) settle.
DEFAULT_SETTLE = 0.05


def evaluation_mask(test: DamperTest, settle: float = DEFAULT_SETTLE) -> np.ndarray:
    """Samples used for metrics: the last full period of a generated constant-current periodic test (its
    steady state, as the paper's figures show), else every sample after the first ``settle`` s.

    Measured tests (``meta["kind"] == "measured"``) are always scored over the whole test: the UTFSM
    recordings ramp the stroke up at the start and stop mid-cycle, so their last period is no steady state.
    """
    mask = test.t - test.t[0] >= settle
    f = test_frequency(test)
    periodic = is_constant_current(test) and f is not None and test.meta.get("kind") != "measured"
    if periodic and test.t[-1] - test.t[0] >= 1.0 / f + settle:
        mask &= test.t >= test.t[-1] - 1.0 / f
    return mask


def predict(model: RNNModel, test: DamperTest) -> np.ndarray:
    """The model's prediction over a whole test from rest: force (N) for forward, current (A) for inverse."""
    from mr_env.plants.gated import GatedModel

    x, _ = model_io(test, model.kind)
    if isinstance(model, GatedModel):  # the data sets' convention: w_k from the currents before t_k
        lb = LinearBlockParams(**model.linear_block) if model.linear_block else LinearBlockParams()
        return LinearBlock(model.ts, lb).simulate(model.nonlinear_force(test.current, test.x, test.v))
    y = model.simulate(x)
    if model.kind == "forward":
        lb = LinearBlockParams(**model.linear_block) if model.linear_block else LinearBlockParams()
        y = LinearBlock(model.ts, lb).simulate(y)
    return y


def predict_many(model: Any, tests: Sequence[DamperTest]) -> list[np.ndarray]:
    """:func:`predict` for every test; a gated model steps the tests of one length side by side."""
    from mr_env.plants.gated import GatedModel
    from mr_env.plants.gated_inverse import GatedInverse

    if not isinstance(model, (GatedModel, GatedInverse)):
        return [predict(model, t) for t in tests]
    out: list[Any] = [None] * len(tests)
    for length in sorted({len(t) for t in tests}):
        group = [j for j, t in enumerate(tests) if len(t) == length]
        cols = {f: np.stack([getattr(tests[j], f) for j in group], axis=1) for f in ("current", "x", "v", "force")}
        if isinstance(model, GatedModel):
            lb = LinearBlockParams(**model.linear_block) if model.linear_block else LinearBlockParams()
            y = LinearBlock(model.ts, lb).simulate(model.nonlinear_force(cols["current"], cols["x"], cols["v"]))
        else:
            y = model.simulate(np.stack([cols["force"], cols["x"], cols["v"]], axis=-1))
        for c, j in enumerate(group):
            out[j] = y[:, c]
    return out


def evaluate(
    model: RNNModel, tests: Sequence[DamperTest], split: str = "", settle: float = DEFAULT_SETTLE
) -> list[dict[str, Any]]:
    """Per-test RMSE and max |error| of a model simulated over each whole test (see :func:`evaluation_mask`)."""
    from mr_env.metrics import max_abs_error, rmse

    rows = []
    for test, y in zip(tests, predict_many(model, tests), strict=True):
        _, target = model_io(test, model.kind)
        err = y - target
        m = evaluation_mask(test, settle)
        rows.append({
            "test": test.name,
            "split": split,
            "v_max": test_max_velocity(test),
            "current": test_current(test),
            "rmse": rmse(err[m]),
            "max_error": max_abs_error(err[m]),
            "target_range": float(np.ptp(target[m])),
            "target_rms": rmse(target[m]),
        })  # fmt: skip
    return rows


def summarize(rows: Sequence[dict[str, Any]], unit: str) -> dict[str, Any]:
    """Group per-test metrics by peak velocity (and current): RMSE over the group, max of max |error|."""
    groups: dict[float, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["v_max"], []).append(r)
    by_v = {}
    for v in sorted(groups):
        g = groups[v]
        by_v[f"{v:g}"] = {
            "rmse": float(np.sqrt(np.mean([r["rmse"] ** 2 for r in g]))),
            "max_error": max(r["max_error"] for r in g),
            "n_tests": len(g),
        }
    return {
        "unit": unit,
        "overall": {
            "rmse": float(np.sqrt(np.mean([r["rmse"] ** 2 for r in rows]))) if rows else None,
            "max_error": max((r["max_error"] for r in rows), default=None),
            # pooled RMSE over pooled RMS of the target (the rig-vs-measured benchmark's second figure)
            "relative_rmse": float(
                np.sqrt(np.sum([r["rmse"] ** 2 for r in rows]) / np.sum([r["target_rms"] ** 2 for r in rows]))
            )
            if rows and any(r["target_rms"] > 0 for r in rows)
            else None,
            "n_tests": len(rows),
        },
        "by_velocity": by_v,
        "tests": list(rows),
    }


def format_table(rows: Sequence[dict[str, Any]], unit: str, title: str = "") -> str:
    """Plain-text table of per-test metrics."""
    lines = [title] if title else []
    lines.append(f"{'test':<28} {'split':<10} {'v_max':>7} {'I (A)':>6} {'RMSE':>9} {'max|e|':>9}  [{unit}]")
    for r in sorted(rows, key=lambda r: (r["v_max"], r["current"] if r["current"] is not None else -1, r["test"])):
        cur = "var" if r["current"] is None else f"{r['current']:.2f}"
        lines.append(
            f"{r['test'][:28]:<28} {r['split']:<10} {r['v_max']:7.3f} {cur:>6} {r['rmse']:9.4g} {r['max_error']:9.4g}"
        )
    return "\n".join(lines)


def validation_report(model: RNNModel, train: Sequence[DamperTest], val: Sequence[DamperTest]) -> dict[str, Any]:
    """Metrics on the validation tests (and, for reference, the training tests) of a model."""
    unit = model.output.unit
    use = (lambda t: is_constant_current(t)) if model.kind == "inverse" else (lambda t: True)
    val_rows = evaluate(model, [t for t in val if use(t)], "validation")
    train_rows = evaluate(model, [t for t in train if use(t)], "train")
    return {"validation": summarize(val_rows, unit), "train": summarize(train_rows, unit)}
