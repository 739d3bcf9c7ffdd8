"""Identification pipeline: windows, a small end-to-end training run, the CLI, reports, shipped models."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from mr_env.identification.data import DamperTest, split_train_validation
from mr_env.identification.dataset_format import write_dataset
from mr_env.identification.generate import paper_protocol, varying_current_tests
from mr_env.identification.identify_cli import add_arguments, run
from mr_env.identification.train import Problem, TrainConfig, train_model
from mr_env.identification.validation import evaluate, predict
from mr_env.identification.windows import WindowConfig, make_windows
from mr_env.plants.elman_net import ElmanNet, Normalization
from mr_env.plants.linear_block import LinearBlockParams
from mr_env.plants.model_file import load_model, shipped_models

SMALL_WINDOWS = WindowConfig(cycles=1.0, window=0.05, washout=0.01, stride=10, max_windows=3, varying_windows=3)


@pytest.fixture(scope="module")
def small_tests() -> list[DamperTest]:
    """Eight short rig tests at 1e-4 s: 2 velocities x 3 currents, plus 2 varying-current tests."""
    const = paper_protocol(cycles=1, velocities=(0.262, 0.524), currents=(0.0, 0.5, 1.0), seed=0)
    var = varying_current_tests(duration=0.5, velocities=(0.262, 0.524), kinds=("random",), seed=0)
    return const + var


def test_windows_cover_only_the_requested_tests(small_tests: list[DamperTest]) -> None:
    win = make_windows(small_tests[:3], "forward", SMALL_WINDOWS)
    assert win.inputs.shape == (500, win.test_index.size, 3)
    assert set(win.test_index.tolist()) == {0, 1, 2}
    assert win.keep[0] == 100 and np.all(np.diff(win.keep) == 10)
    # each window is a verbatim slice of its test (inputs current, x, v; target force)
    k = 0
    test, start = small_tests[win.test_index[k]], win.start[k]
    np.testing.assert_array_equal(win.inputs[:, k, 1], test.x[start : start + 500])
    np.testing.assert_array_equal(win.target[:, k], test.force[start : start + 500])
    inv = make_windows(small_tests[:3], "inverse", SMALL_WINDOWS)
    np.testing.assert_array_equal(inv.inputs[:, 0, 0], test.force[start : start + 500])
    np.testing.assert_array_equal(inv.target[:, 0], test.current[start : start + 500])


@pytest.mark.parametrize("kind", ["forward", "inverse"])
def test_problem_jacobian_matches_finite_differences(small_tests: list[DamperTest], kind: str) -> None:
    """The residual Jacobian of the real problem (forward: through G(s) at 1e-4 s) against central differences."""
    cfg = WindowConfig(cycles=1.0, window=0.004, washout=0.001, stride=7, max_windows=1, varying_windows=1)
    win = make_windows(small_tests[:2], kind, cfg)
    net = ElmanNet(3, (3,) if kind == "forward" else (2, 3))
    norm = Normalization.from_data(win.inputs.reshape(-1, 3), win.target)
    prob = Problem(net, norm, win, 1e-4, LinearBlockParams() if kind == "forward" else None)
    theta = net.init_params(np.random.default_rng(0), 0.5)
    r, jac = prob.residual_jacobian(theta)
    np.testing.assert_allclose(r, prob.residual(theta), rtol=1e-10, atol=1e-12)
    eps = 1e-6
    fd = np.stack([(prob.residual(theta + eps * e) - prob.residual(theta - eps * e)) / (2 * eps)
                   for e in np.eye(theta.size)], axis=1)  # fmt: skip
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("kind", ["forward", "inverse"])
def test_small_end_to_end_training(small_tests: list[DamperTest], kind: str, tmp_path: Path) -> None:
    train, val = split_train_validation(small_tests, fraction=0.7)
    assert not {t.name for t in train} & {t.name for t in val}
    if kind == "inverse":
        train = [t for t in train if np.ptp(t.current) == 0]
        val = [t for t in val if np.ptp(t.current) == 0]
    cfg = TrainConfig(kind=kind, hidden=(5,) if kind == "forward" else (4, 4), max_iter=6, windows=SMALL_WINDOWS)
    res = train_model(train, val, cfg)
    losses = [h["loss"] for h in res.lm.history]
    assert losses[-1] < 0.5 * losses[0], losses
    info = res.model.metadata["training"]
    assert set(info["train_tests"]).isdisjoint(info["validation_tests"])
    path = res.model.save(tmp_path / f"{kind}.json")
    loaded = load_model(path, ts=1e-4)
    np.testing.assert_array_equal(loaded.theta, res.model.theta)
    rows = evaluate(loaded, val, "validation")
    assert rows and all(np.isfinite(r["rmse"]) for r in rows)
    np.testing.assert_allclose(predict(loaded, val[0]), predict(res.model, val[0]))


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(argv)


def test_identify_cli_both_models(small_tests: list[DamperTest], tmp_path: Path, capsys) -> None:
    data = write_dataset(small_tests, tmp_path / "data.npz")
    out = tmp_path / "models"
    args = _parse([str(data), "-o", str(out), "--model", "both", "--structure", "elman", "--iterations", "2",
                   "--window", "0.05",
                   "--washout", "0.01", "--max-windows", "2", "--varying-windows", "2", "--quiet",
                   "--report", str(tmp_path / "report.json")])  # fmt: skip
    assert run(args) == 0
    fwd, inv = load_model(out / "forward.json"), load_model(out / "inverse.json")
    assert fwd.hidden == (10,) and inv.hidden == (10, 10)
    assert fwd.metadata["validation"]["validation"]["unit"] == "N"
    report = json.loads((tmp_path / "report.json").read_text())
    assert set(report) == {"forward", "inverse"}
    assert "validation tests" in capsys.readouterr().out

    from mr_env.identification import report as rep

    parser = argparse.ArgumentParser()
    rep.add_arguments(parser)
    figs = tmp_path / "figs"
    argv = [str(data), "-o", str(figs), "--forward", str(out / "forward.json"), "--inverse", str(out / "inverse.json"),
            "--no-characteristics"]  # fmt: skip
    assert rep.run(parser.parse_args(argv)) == 0
    metrics = json.loads((figs / "metrics.json").read_text())
    assert {"forward", "inverse"} <= set(metrics)
    assert (figs / "metrics.md").read_text().startswith("# Identification metrics")


def test_identify_cli_gated_models(small_tests: list[DamperTest], tmp_path: Path, capsys) -> None:
    """The default structure: the gated forward model and its matched inverse, then the inverse alone."""
    from mr_env.plants.gated import GatedModel
    from mr_env.plants.gated_inverse import GatedInverse

    data = write_dataset(small_tests, tmp_path / "data.npz")
    out = tmp_path / "models"
    args = _parse([str(data), "-o", str(out), "--model", "both", "--kappa", "3000,8000", "--beta", "0.006,0.012",
                   "--eta", "190", "--quiet", "--report", str(tmp_path / "report.json")])  # fmt: skip
    assert run(args) == 0
    fwd, inv = load_model(out / "forward.json"), load_model(out / "inverse.json")
    assert isinstance(fwd, GatedModel) and isinstance(inv, GatedInverse)
    assert fwd.eta == 190.0 and fwd.n_hidden == 4 and fwd.current_range == (0.0, 1.0)
    assert fwd.metadata["validation"]["validation"]["overall"]["rmse"] < 100.0
    assert set(json.loads((tmp_path / "report.json").read_text())) == {"forward", "inverse"}
    assert "forward model, validation tests" in capsys.readouterr().out
    again = _parse([str(data), "-o", str(tmp_path / "inv.json"), "--model", "inverse", "--forward",
                    str(out / "forward.json"), "--quiet"])  # fmt: skip
    assert run(again) == 0 and isinstance(load_model(tmp_path / "inv.json"), GatedInverse)
    with pytest.raises(ValueError, match="needs --forward"):
        run(_parse([str(data), "-o", str(tmp_path / "x.json"), "--model", "inverse", "--quiet"]))
    with pytest.raises(ValueError, match="comma-separated numbers"):
        run(_parse([str(data), "-o", str(tmp_path / "x.json"), "--kappa", "fast", "--quiet"]))


def test_identify_cli_rejects_bad_input(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        _parse(["x.npz", "-o", "m.json", "--hidden", "ten"])
    with pytest.raises(ValueError, match="no test matches"):
        from mr_env.identification.loading import select_tests

        select_tests([DamperTest("a", [0, 1], [0, 0], [0, 0], [0, 0], [0, 0])], ["zzz*"])


@pytest.mark.parametrize(
    "name, kind",
    [("forward", "forward"), ("inverse", "inverse"), ("forward-elman", "forward"), ("inverse-elman", "inverse"),
     ("forward-utfsm", "forward")],
)  # fmt: skip
def test_shipped_model_quick_validation(name: str, kind: str) -> None:
    """Shipped models load, match their documented structure, and fit fresh rig data reasonably."""
    if name not in shipped_models():
        pytest.skip(f"shipped model {name!r} not present")
    model = load_model(name)
    assert model.kind == kind
    if name == "forward-utfsm":
        assert model.ts == 1e-3
        return
    assert model.ts == 1e-4
    tests = paper_protocol(cycles=1, velocities=(0.131, 0.524), currents=(0.2, 0.8), seed=123)
    rows = evaluate(model, tests)
    bound = 80.0 if kind == "forward" else 0.2  # sanity bounds (N, A), far looser than the paper's targets
    for r in rows:
        assert r["rmse"] < bound, r
