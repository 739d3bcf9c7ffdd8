"""``benchmarks/cascade.py``: the table and the Optuna sweep run, on a couple of short scenarios."""

from __future__ import annotations

import json

import pytest


@pytest.fixture(scope="module")
def bench(load_benchmark):
    return load_benchmark("cascade")


def test_scenarios_cover_the_defaults_and_the_sweep_set(bench):
    names = [s.name for s in bench.scenarios()]
    assert len(names) == len(set(names)) == 34
    assert "hammerstein/sine/sine-0.131/paper/none" in names
    assert "rig/reachable/sine-0.524/paper/degradation" in names


def test_table_smoke(bench, tmp_path, capsys):
    out = tmp_path / "cascade.json"
    argv = ["--limit", "1", "--duration", "0.15", "--seeds", "1", "--jobs", "1", "--json", str(out)]
    assert bench.main(argv) == 0
    data = json.loads(out.read_text())
    (row,) = data["rows"]
    assert row["scenario"] == "hammerstein/sine/sine-0.131/paper/none"
    assert set(row["rmse"]) == {"cascade", *bench.BASELINES, *bench.VARIANTS, bench.LIMIT}
    assert row["rmse"][bench.LIMIT] < row["rmse"]["cascade"]  # the limit bounds every policy on this plant
    assert row["ratio_to_limit"]["cascade"] == pytest.approx(row["rmse"]["cascade"] / row["rmse"][bench.LIMIT])
    assert row["lost"] == (row["rmse"]["cascade"] > row["rmse"][row["best_baseline"]])
    assert any(name.endswith("× limit ≤ 1.4") for name in row["targets"])
    assert "scenarios lost to a baseline" in capsys.readouterr().out


def test_sweep_on_journal_storage(bench, tmp_path):
    journal, out = tmp_path / "sweep.journal", tmp_path / "sweep.json"
    argv = ["--sweep", "2", "--limit", "1", "--duration", "0.15", "--seeds", "1", "--jobs", "1"]
    assert bench.main([*argv, "--storage", str(journal), "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert len(data["trials"]) == 2 and journal.stat().st_size > 0
    from controllers.cascade import C_TS, HOLD_FORCE_PER_A

    first = data["trials"][0]["params"]  # a new study starts from the shipped defaults
    assert first["c_ts"] == pytest.approx(C_TS) and first["hold_force_per_A"] == pytest.approx(HOLD_FORCE_PER_A)
    with pytest.raises(SystemExit):
        bench.main(["--seeds", "0"])


def test_variation_only(bench, tmp_path):
    out = tmp_path / "variation.json"
    argv = ["--variation", "--limit", "12", "--duration", "0.15", "--seeds", "1", "--jobs", "1", "--json", str(out)]
    assert bench.main(argv) == 0
    rows = json.loads(out.read_text())["rows"]
    assert rows and all(set(r["rmse"]) == {"cascade", bench.ADAPTIVE} for r in rows)
    varied = [r for r in rows if "variation_ratio" in r]
    assert varied and all("variation_ratio_adaptive" in r for r in varied)
