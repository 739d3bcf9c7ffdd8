"""``benchmarks/reset_compare.py``: checkouts timed in alternation, their ratio to the first, bad folders refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench(load_benchmark):
    return load_benchmark("reset_compare")


def test_two_checkouts_timed_in_rounds(bench, tmp_path, capsys):
    out = tmp_path / "reset.json"
    argv = [str(ROOT), str(ROOT), "--num-envs", "4", "--repeats", "1", "--rounds", "2", "--json", str(out)]
    assert bench.main(argv) == 0
    data = json.loads(out.read_text())
    assert data["rows"] == 4 and data["rounds"] == 2
    first, second = data["checkouts"]
    assert len(first["rounds_s"]) == len(second["rounds_s"]) == 2 and all(t > 0 for t in first["rounds_s"])
    assert first["ratio_to_first"] == 1.0 and second["ratio_to_first"] > 0
    assert first["commit"] == second["commit"] and first["commit"] != "not a git checkout"
    assert "the first" in capsys.readouterr().out


def test_a_folder_that_is_not_a_checkout_is_refused(bench, tmp_path, capsys):
    with pytest.raises(SystemExit):
        bench.main([str(tmp_path)])
    assert "not a checkout of this project" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.main([str(ROOT), "--rounds", "0"])
    assert "must be positive" in capsys.readouterr().err
