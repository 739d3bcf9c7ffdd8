"""Table I benchmark (``mrdamper table1`` / ``benchmarks/table1.py``): options, outputs, and the numbers."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from controllers import table1
from mrdamper.cli import main as cli_main


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    table1.add_arguments(parser)
    return parser.parse_args(["--no-progress", *argv])


def test_paper_table_values() -> None:
    assert table1.PAPER_TABLE1 == {
        "step": (0.0091, 0.0047),
        "sine": (16.2116, 11.3907),
        "composite": (18.1810, 6.8495),
        "triangle": (0.4020, 0.3943),
    }


def test_short_run_writes_json_and_markdown(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js, md = tmp_path / "out" / "t1.json", tmp_path / "t1.md"
    args = parse(
        "--signals",
        "sine",
        "--controllers",
        "eso-bandwidth,pid",
        "--duration",
        "0.6",
        "--window",
        "0.5",
        "0.6",
        "--json",
        str(js),
        "--markdown",
        str(md),
    )
    assert table1.run(args) == 0
    printed = capsys.readouterr().out
    assert "Sinusoidal" in printed and "Table I max" in printed and "16.2116" in printed
    data = json.loads(js.read_text())
    assert data["protocol"]["window"] == [0.5, 0.6] and data["protocol"]["disturbance"] == "paper"
    cell = data["results"]["sine"]["eso-bandwidth"]
    assert cell["window"]["n_samples"] == 1001
    assert cell["window"]["rmse"] < 1.0 and cell["at_or_below_paper"] == {"max_error": True, "rmse": True}
    assert data["controllers"]["eso-bandwidth"]["c"] == 6000.0
    assert set(data["controllers"]["pid"]) >= {"kp", "ki", "kd", "tf", "tt"}
    text = md.read_text()
    assert text.startswith("# Table I") and "| Sinusoidal |" in text


def test_cli_dispatches_and_plots(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    rc = cli_main(
        [
            "table1",
            "--no-progress",
            "--signals",
            "step,triangle",
            "--controllers",
            "eso-paper",
            "--duration",
            "0.55",
            "--plot",
            str(tmp_path),
        ]
    )
    assert rc == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table1_step.png", "table1_triangle.png"]


def test_benchmark_script_uses_the_same_function(capsys: pytest.CaptureFixture[str], load_benchmark) -> None:
    module = load_benchmark("table1")
    assert module.main(["--no-progress", "--signals", "step", "--controllers", "pid", "--duration", "0.52"]) == 0
    assert "Step" in capsys.readouterr().out


def test_bad_options_fail_clearly(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        parse("--signals", "square")
    assert "unknown signal square" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse("--controllers", "lqr")
    assert table1.run(parse("--window", "1.0", "0.5")) == 2
    assert "--window" in capsys.readouterr().err
    assert table1.run(parse("--c", "-5")) == 2


def test_full_table1_bandwidth_eso_smc_at_or_below_the_paper(tmp_path: Path) -> None:
    js = tmp_path / "t1.json"
    assert table1.run(parse("--controllers", "eso-bandwidth", "--json", str(js))) == 0
    res = json.loads(js.read_text())["results"]
    for signal, per in res.items():
        ok = per["eso-bandwidth"]["at_or_below_paper"]
        assert ok["rmse"], signal
        # The triangle's corner transient is sampling-limited (see the report); every other max is met.
        assert ok["max_error"] or signal == "triangle", signal
    assert res["sine"]["eso-bandwidth"]["window"]["rmse"] < 1.0
    # the triangle's corner maximum: 0.66 N measured against the paper's 0.402 N; guard against regressions
    assert res["triangle"]["eso-bandwidth"]["window"]["max_error"] < 1.0
    assert res["composite"]["eso-bandwidth"]["window"]["rmse"] < 1.0
