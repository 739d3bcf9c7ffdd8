"""``mr_env.results.write_json``: the JSON the benchmarks write."""

import json

import numpy as np

from mr_env.results import write_json


def test_write_json_makes_folders_prints_and_writes_what_json_cannot_hold_as_text(tmp_path, capsys):
    data = {"x": 1.5, "path": tmp_path, "n": np.int64(3), "a": np.arange(2.0)}
    path = write_json(tmp_path / "a" / "b.json", data, note=" (2 s)")
    assert path.is_file() and capsys.readouterr().out == f"wrote {path} (2 s)\n"
    data = json.loads(path.read_text())
    assert data == {"x": 1.5, "path": str(tmp_path), "n": 3, "a": [0.0, 1.0]}
