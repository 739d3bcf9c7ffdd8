"""The measured UTFSM tests: the 30 shipped with the package (:data:`UTFSM_DIR`) and their reader
(:func:`read_utfsm`: whitespace-separated text files, plain or gzip-compressed, converted to SI).
"""

from __future__ import annotations

import gzip
import re
from pathlib import Path

import numpy as np

from mr_env.identification.data import DamperTest, DataFormatError, _check_arrays

#: The 30 measured UTFSM tests shipped with the package (gzip-compressed originals, MIT licence: see the
#: folder's LICENSE and README.md).
UTFSM_DIR = Path(__file__).resolve().parent.parent / "data" / "utfsm-sine-tests"
#: ``<amplitude>mm<frequency>Hz<current>A.txt``, ``x`` for the decimal point (data/utfsm-sine-tests).
_UTFSM_NAME = re.compile(r"^(?P<amp>\d+(?:x\d+)?)mm(?P<freq>\d+(?:x\d+)?)Hz(?P<cur>\d+(?:x\d+)?)A$")


def _utfsm_number(s: str) -> float:
    return float(s.replace("x", "."))


def _utfsm_stem(path: Path) -> str:
    """``25mm0x25Hz0x75A`` for ``25mm0x25Hz0x75A.txt`` or ``25mm0x25Hz0x75A.txt.gz``."""
    name = path.name[: -len(".gz")] if path.name.endswith(".gz") else path.name
    return name[: -len(".txt")] if name.endswith(".txt") else Path(name).stem


def read_utfsm(path: str | Path = UTFSM_DIR) -> list[DamperTest]:
    """Read measured UTFSM tests: one file, or every matching file of a directory (default: the 30 shipped
    with the package, :data:`UTFSM_DIR`).

    Files: whitespace-separated columns time (s), displacement (mm), velocity (mm/s), force (N), named
    ``<amplitude>mm<frequency>Hz<current>A.txt`` (``x`` = decimal point), or the same gzip-compressed
    (``.txt.gz``). Converted to SI; the current is
    the constant nominal current from the file name. Tests are sorted by (amplitude, frequency, current).
    ``meta``: ``amplitude`` (m, nominal), ``frequency`` (Hz), ``nominal_current`` (A), ``kind``
    ("measured"), ``source``, ``file`` and ``origin`` (the public repository and licence).
    """
    path = Path(path)
    if path.is_dir():
        files = [p for p in [*path.glob("*.txt"), *path.glob("*.txt.gz")] if _UTFSM_NAME.match(_utfsm_stem(p))]
        if not files:
            raise DataFormatError(f"{path}: no files named like '25mm0x25Hz0x75A.txt' in this directory")
        tests = [_read_utfsm_file(p) for p in files]
        return sorted(tests, key=lambda t: (t.meta["amplitude"], t.meta["frequency"], t.meta["nominal_current"]))
    return [_read_utfsm_file(path)]


def _read_utfsm_file(path: Path) -> DamperTest:
    m = _UTFSM_NAME.match(_utfsm_stem(path))
    if not m or not path.name.endswith((".txt", ".txt.gz")):
        raise DataFormatError(
            f"{path}: file name is not of the form <amp>mm<freq>Hz<current>A.txt or .txt.gz (x = decimal point)"
        )
    amplitude, frequency, current = (_utfsm_number(m[g]) for g in ("amp", "freq", "cur"))
    rows = []
    with gzip.open(path, "rt", encoding="utf-8") if path.name.endswith(".gz") else path.open(encoding="utf-8") as fh:
        for lineno, raw in enumerate(fh, start=1):
            parts = raw.split()
            if not parts:
                continue
            if len(parts) != 4:
                raise DataFormatError(
                    f"{path}:{lineno}: expected 4 columns (t, x mm, v mm/s, force N), got {len(parts)}"
                )
            try:
                rows.append([float(p) for p in parts])
            except ValueError:
                bad = next(i for i, p in enumerate(parts) if not _is_float(p))
                raise DataFormatError(
                    f"{path}:{lineno}: column {bad + 1} ({('t', 'x', 'v', 'force')[bad]}): cannot parse {parts[bad]!r}"
                ) from None
            rows[-1].append(lineno)
    if len(rows) < 2:
        raise DataFormatError(f"{path}: fewer than two samples")
    a = np.asarray(rows)
    cols = {
        "t": a[:, 0],
        "x": a[:, 1] * 1e-3,
        "v": a[:, 2] * 1e-3,
        "force": a[:, 3],
        "current": np.full(len(a), current),
    }
    _check_arrays(cols, lambda i, col: f"{path}:{int(a[i, 4])}: column {col!r}")
    meta = {
        "amplitude": amplitude * 1e-3,
        "frequency": frequency,
        "nominal_current": current,
        "kind": "measured",
        "source": "data/utfsm-sine-tests",
        "file": str(path),
        "origin": "DanielMaurelE/vRTHS_AMBC_MRdamper (MIT licence), measured on an MTS rig",
    }
    return DamperTest(_utfsm_stem(path), **cols, meta=meta)


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
