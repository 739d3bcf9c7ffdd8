"""Data set files: the CSV and NPZ formats of a set of damper tests
(:class:`~mr_env.identification.data.DamperTest`), their writer and their reader.

Two interchangeable formats, chosen by the file suffix (:func:`write_dataset`, :func:`read_dataset`):

**CSV** (``.csv``; readable anywhere, for small sets and hand-made data)::

    # mrdamper-gym damper tests, format 1
    # units: t=s current=A x=m v=m/s force=N
    # source: mrdamper generate-data            <- free "key: value" metadata, applies to every test
    # test: {"name": "sine_f1_i0.5", "frequency": 1.0, "nominal_current": 0.5}
    test_id,t,current,x,v,force
    sine_f1_i0.5,0,0.5,0,0.131,165.2
    ...

- Lines starting with ``#`` are comments. ``# units:`` is required and gives the unit of every data
  column; accepted units are SI or one explicit, documented conversion (``t``: s, ms; ``current``: A,
  mA; ``x``: m, mm; ``v``: m/s, mm/s; ``force``: N, kN). Anything else (e.g. ``force=lbf``) is an
  error, never a silent guess; converted columns are recorded in ``meta["units_converted"]``.
- ``# test: {json}`` lines hold one test's metadata (``name`` plus any JSON values).
  Other ``# key: value`` lines are free metadata copied into every test's ``meta``. Every reader adds
  ``meta["file"]``, the path the test was read from.
- The first non-comment line names the columns; ``t, current, x, v, force`` are required, ``test_id``
  is optional (without it the file is one test, named by its ``# test:`` line or the file stem), and
  extra columns are ignored. A file may hold many tests: rows are grouped by ``test_id`` (ids contain
  no comma). Within a test, ``t`` must increase strictly; every value must be a finite number.
- ``current[k]`` is the current commanded at ``t[k]`` and held until ``t[k+1]``; ``force[k]`` is the
  load-cell force at ``t[k]``.

**NPZ** (``.npz``; compact and exact, for large generated sets): NumPy arrays ``t, current, x, v,
force`` (float64, all tests concatenated, SI), ``offsets`` (int64, test k is rows
``offsets[k]:offsets[k+1]``), ``names`` (str), ``meta`` (one JSON string per test), ``units`` (the
CSV units string) and ``format``. Read by :func:`mr_env.safety.read_npz`: never through pickle (an object
array is refused), and an array whose header declares more bytes than the file holds is refused.

Every reader error is a :class:`DataFormatError` (a ``ValueError``) whose message starts with
``path:line:`` (CSV, measured text files) or ``path: test 'name', sample i:`` (NPZ), and names the
column.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from mr_env.identification.data import COLUMNS, SI_UNITS, DamperTest, DataFormatError, _check_arrays
from mr_env.safety import read_npz

#: Explicitly supported unit conversions: column -> unit -> factor to SI.
UNIT_FACTORS: dict[str, dict[str, float]] = {
    "t": {"s": 1.0, "ms": 1e-3},
    "current": {"A": 1.0, "mA": 1e-3},
    "x": {"m": 1.0, "mm": 1e-3},
    "v": {"m/s": 1.0, "mm/s": 1e-3},
    "force": {"N": 1.0, "kN": 1e3},
}
FORMAT_LINE = "mrdamper-gym damper tests, format 1"
NPZ_FORMAT = "mrdamper-tests/1"
UNITS_SI_STRING = " ".join(f"{k}={v}" for k, v in SI_UNITS.items())


def _parse_units(text: str, where: str) -> tuple[dict[str, float], dict[str, str]]:
    """Parse ``t=s current=A ...`` → (factor to SI per column, converted columns {col: unit})."""
    units: dict[str, str] = {}
    for token in text.split():
        col, sep, unit = token.partition("=")
        if not sep or not col or not unit:
            raise DataFormatError(f"{where}: units entry {token!r} is not of the form column=unit")
        units[col] = unit
    factors, converted = {}, {}
    for col in COLUMNS:
        if col not in units:
            raise DataFormatError(f"{where}: units line gives no unit for column {col!r} (expected {col}=...)")
        unit = units[col]
        if unit not in UNIT_FACTORS[col]:
            raise DataFormatError(
                f"{where}: column {col!r} has unit {unit!r}; supported: {', '.join(UNIT_FACTORS[col])} "
                "(convert the data first)"
            )
        factors[col] = UNIT_FACTORS[col][unit]
        if unit != SI_UNITS[col]:
            converted[col] = unit
    return factors, converted


def _json_safe(value):
    """Metadata value → JSON-serialisable (NumPy scalars/arrays to Python, others to str)."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return str(value)


# --------------------------------------------------------------------------------------------------------
# Writers


def write_dataset(tests: Iterable[DamperTest], path: str | Path, precision: int = 10) -> Path:
    """Write ``tests`` to ``path``: CSV (``.csv``, ``precision`` significant digits) or NPZ (``.npz``, exact).

    Test names must be unique, non-empty and free of commas and line breaks. Returns the path.
    """
    tests = list(tests)
    path = Path(path)
    if not tests:
        raise ValueError("write_dataset: no tests to write")
    names = [t.name for t in tests]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"write_dataset: duplicate test names {dup}")
    for name in names:
        if not name or re.search(r"[,\r\n]", name) or name != name.strip():
            raise ValueError(
                f"write_dataset: test name {name!r} must be non-empty, without commas, line breaks or edge spaces"
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        _write_csv(tests, path, int(precision))
    elif suffix == ".npz":
        _write_npz(tests, path)
    else:
        raise ValueError(f"write_dataset: unknown format for {path} (use .csv or .npz)")
    return path


def _write_csv(tests: list[DamperTest], path: Path, precision: int) -> None:
    with path.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(f"# {FORMAT_LINE}\n# units: {UNITS_SI_STRING}\n")
        for test in tests:
            fh.write("# test: " + json.dumps(_json_safe({"name": test.name, **test.meta})) + "\n")
        fh.write("test_id," + ",".join(COLUMNS) + "\n")
        num = ",".join([f"%.{precision}g"] * len(COLUMNS))
        for test in tests:
            row = test.name.replace("%", "%%") + "," + num + "\n"
            data = np.column_stack([getattr(test, c) for c in COLUMNS]).tolist()
            fh.writelines(row % tuple(r) for r in data)


def _write_npz(tests: list[DamperTest], path: Path) -> None:
    lengths = [len(t) for t in tests]
    arrays = {c: np.concatenate([getattr(t, c) for t in tests]) for c in COLUMNS}
    np.savez(
        path,
        format=np.array(NPZ_FORMAT),
        units=np.array(UNITS_SI_STRING),
        names=np.array([t.name for t in tests]),
        meta=np.array([json.dumps(_json_safe(t.meta)) for t in tests]),
        offsets=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        **arrays,
    )


# --------------------------------------------------------------------------------------------------------
# Readers


def read_dataset(path: str | Path) -> list[DamperTest]:
    """Read a data set file (``.csv`` or ``.npz``) or every such file in a directory (sorted by name)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".csv", ".npz"))
        if not files:
            raise DataFormatError(f"{path}: no .csv or .npz files in this directory")
        return [t for f in files for t in read_dataset(f)]
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such data set file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _read_csv(path)
    if suffix == ".npz":
        return _read_npz(path)
    raise DataFormatError(f"{path}: unknown data set format (expected .csv or .npz)")


def _read_csv(path: Path) -> list[DamperTest]:
    factors = converted = None
    file_meta: dict[str, str] = {}
    test_meta: list[dict] = []
    header: list[str] | None = None
    header_line = 0
    rows: list[list[str]] = []
    line_no: list[int] = []
    with path.open("r", encoding="utf-8") as fh:
        for lineno, raw in enumerate(fh, start=1):
            line = raw.strip()
            if not line:
                continue
            if line.startswith("#"):
                body = line[1:].strip()
                key, sep, value = body.partition(":")
                key, value = key.strip(), value.strip()
                if not sep or " " in key:
                    continue  # a plain comment
                if key == "units":
                    factors, converted = _parse_units(value, f"{path}:{lineno}")
                elif key == "test":
                    try:
                        meta = json.loads(value)
                    except json.JSONDecodeError as exc:
                        raise DataFormatError(
                            f"{path}:{lineno}: '# test:' metadata is not valid JSON ({exc})"
                        ) from None
                    if not isinstance(meta, dict) or not isinstance(meta.get("name"), str):
                        raise DataFormatError(
                            f"{path}:{lineno}: '# test:' metadata must be a JSON object with a 'name'"
                        )
                    test_meta.append(meta)
                else:
                    file_meta[key] = value
                continue
            parts = line.split(",")  # numbers may keep surrounding spaces: float() ignores them
            if header is None:
                header, header_line = [p.strip() for p in parts], lineno
                continue
            if len(parts) != len(header):
                raise DataFormatError(
                    f"{path}:{lineno}: expected {len(header)} comma-separated fields "
                    f"({','.join(header)}), got {len(parts)}"
                )
            rows.append(parts)
            line_no.append(lineno)
    if header is None:
        raise DataFormatError(f"{path}: no header line (expected test_id,{','.join(COLUMNS)})")
    if factors is None:
        raise DataFormatError(f"{path}: missing '# units:' line (e.g. '# units: {UNITS_SI_STRING}')")
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise DataFormatError(f"{path}:{header_line}: missing column(s) {missing} in header {header}")
    if len(set(header)) != len(header):
        raise DataFormatError(f"{path}:{header_line}: duplicate column names in header {header}")
    if not rows:
        raise DataFormatError(f"{path}: no data rows")
    lines = np.asarray(line_no)
    fields = list(zip(*rows, strict=True))
    cols = {c: _parse_column(fields[header.index(c)], c, lines, path) * factors[c] for c in COLUMNS}
    if "test_id" in header:
        names, first, inverse, counts = np.unique(
            np.char.strip(np.asarray(fields[header.index("test_id")])),
            return_index=True,
            return_inverse=True,
            return_counts=True,
        )
        rows_by_id = np.split(np.argsort(inverse, kind="stable"), np.cumsum(counts)[:-1])
        groups = [(str(names[g]), rows_by_id[g]) for g in np.argsort(first)]  # in order of first appearance
    else:
        name = test_meta[0]["name"] if len(test_meta) == 1 else path.stem
        groups = [(name, np.arange(len(rows)))]
    meta_by_name = {m["name"]: {k: v for k, v in m.items() if k != "name"} for m in test_meta}
    tests = []
    for name, idx in groups:
        part = {c: cols[c][idx] for c in COLUMNS}
        _check_arrays(part, lambda i, col, idx=idx: f"{path}:{lines[idx[i]]}: column {col!r}")
        meta = {**file_meta, **meta_by_name.get(name, {}), "file": str(path)}
        if converted:
            meta["units_converted"] = dict(converted)
        tests.append(DamperTest(name, **part, meta=meta))
    return tests


def _parse_column(values: Sequence[str], col: str, lines: np.ndarray, path: Path) -> np.ndarray:
    """Strings → float64; on failure, name the first unparseable cell's line."""
    try:
        return np.array(values, dtype=float)
    except ValueError:
        for i, s in enumerate(values):
            try:
                float(s)
            except ValueError:
                raise DataFormatError(f"{path}:{lines[i]}: column {col!r}: cannot parse {s!r} as a number") from None
        raise


def _read_npz(path: Path) -> list[DamperTest]:
    try:
        data = read_npz(path)  # no pickle; object arrays and headers declaring absurd sizes refused
    except ValueError as exc:
        raise DataFormatError(str(exc)) from None
    required = ("format", "units", "names", "meta", "offsets", *COLUMNS)
    missing = [k for k in required if k not in data]
    if missing:
        raise DataFormatError(f"{path}: missing array(s) {missing}")
    if str(data["format"]) != NPZ_FORMAT:
        raise DataFormatError(f"{path}: format {str(data['format'])!r}, expected {NPZ_FORMAT!r}")
    factors, converted = _parse_units(str(data["units"]), f"{path}: array 'units'")
    names = [str(s) for s in data["names"]]
    metas = [str(s) for s in data["meta"]]
    offsets = np.asarray(data["offsets"])
    try:
        cols = {c: np.asarray(data[c], dtype=float) * factors[c] for c in COLUMNS}
    except (TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: arrays {COLUMNS} must be numbers ({exc})") from None
    total = cols["t"].shape[0]
    if any(cols[c].shape != (total,) for c in COLUMNS):
        raise DataFormatError(f"{path}: arrays {COLUMNS} must be 1-D of one length")
    if (
        offsets.ndim != 1 or len(offsets) != len(names) + 1 or len(metas) != len(names)
        or offsets[0] != 0 or offsets[-1] != total or (np.diff(offsets) < 0).any()
    ):  # fmt: skip
        raise DataFormatError(f"{path}: 'offsets' must run from 0 to {total} in order, one entry per test + 1")
    tests = []
    for k, name in enumerate(names):
        a, b = int(offsets[k]), int(offsets[k + 1])
        part = {c: cols[c][a:b] for c in COLUMNS}
        _check_arrays(part, lambda i, col, name=name: f"{path}: test {name!r}, sample {i}, column {col!r}")
        try:
            meta = json.loads(metas[k])
        except json.JSONDecodeError as exc:
            raise DataFormatError(f"{path}: test {name!r}: metadata is not valid JSON ({exc})") from None
        meta["file"] = str(path)
        if converted:
            meta["units_converted"] = dict(converted)
        tests.append(DamperTest(name, **part, meta=meta))
    return tests
