"""``mr_env.results.write_json``: the JSON the benchmarks write."""

import json
import re
import sys

import numpy as np
import pytest

import mr_env
from mr_env.results import provenance, write_json


def test_write_json_makes_folders_prints_and_writes_what_json_cannot_hold_as_text(tmp_path, capsys):
    data = {"x": 1.5, "path": tmp_path, "n": np.int64(3), "a": np.arange(2.0)}
    path = write_json(tmp_path / "a" / "b.json", data, note=" (2 s)")
    assert path.is_file() and capsys.readouterr().out == f"wrote {path} (2 s)\n"
    data = json.loads(path.read_text())
    prov = data.pop("provenance")
    assert data == {"x": 1.5, "path": str(tmp_path), "n": 3, "a": [0.0, 1.0]}
    assert prov["version"].endswith("signals version 2")
    assert set(prov) == {"command", "date", "machine", "version", "env_id"} and prov["env_id"] == mr_env.ENV_ID
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", prov["date"])
    assert "cores" in prov["machine"] and prov["command"]
    from mr_env.results import simd

    found = simd().get("found")
    if found:  # NumPy >= 2 says which SIMD kernels it dispatches to: CPUs of one model name can differ there
        assert prov["machine"].endswith(f"(SIMD {found[-1]})")


def test_write_json_keeps_a_given_provenance_and_lists_unchanged(tmp_path, capsys):
    given = {"command": "mrdamper x", "date": "2026-01-01", "machine": "m"}
    assert json.loads(write_json(tmp_path / "p.json", {"provenance": given}).read_text())["provenance"] == given
    assert json.loads(write_json(tmp_path / "l.json", [1, 2]).read_text()) == [1, 2]


def test_provenance_names_the_command_as_typed(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/x/y/.venv/bin/mrdamper", "evaluate", "--out", "a b"])
    assert provenance()["command"] == "mrdamper evaluate --out 'a b'"
    monkeypatch.setattr(sys, "argv", ["/x/mrdamper/__main__.py", "table1"])
    assert provenance()["command"] == "python -m mrdamper table1"
    assert provenance("given")["command"] == "given"


def test_reproduce_counts_bitwise_equal_rows_and_the_largest_difference(load_benchmark, tmp_path):
    bench = load_benchmark("reproduce")

    def run(*rows):
        return {"results": [{"scenario": s, "policy": p, "rmse": r} for s, p, r in rows]}

    ref = run(("a", "cascade", 2.0), ("b", "cascade", 4.0), ("a", "agent", 10.0), ("c", "agent", 1.0))
    other = run(("a", "cascade", 2.0), ("b", "cascade", 4.0 * (1 + 1e-12)), ("a", "agent", 11.0), ("d", "agent", 1.0))
    out = bench.compare(ref, other)
    assert (out["rows"], out["identical"]) == (3, 1)
    assert out["policies"]["cascade"]["identical"] == 1 and 0 < out["policies"]["cascade"]["max_relative"] < 1e-11
    agent = out["policies"]["agent"]
    assert agent["max_relative"] == pytest.approx(0.1) and agent["at"] == "a" and agent["other_rmse"] == 11.0
    assert out["only_in_reference"] == ["c agent"] and out["only_in_other"] == ["d agent"]
    (tmp_path / "bad.json").write_text('{"results": [{"policy": "x"}]}')
    (tmp_path / "ok.json").write_text(json.dumps(ref))
    with pytest.raises(SystemExit, match="not a mrdamper evaluate results.json"):
        bench.main([str(tmp_path / "ok.json"), str(tmp_path / "bad.json")])
