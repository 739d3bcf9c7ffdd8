"""Results files: the JSON every benchmark (and ``--json`` option) writes, in one place."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def _plain(value: Any) -> Any:
    """NumPy scalars and arrays as Python numbers and lists; anything else JSON cannot hold as its ``str``."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def write_json(path: str | Path, data: Any, indent: int = 2, note: str = "") -> Path:
    """Write ``data`` as JSON to ``path`` (parent folders made; NumPy values as numbers, other values JSON
    cannot hold as text) and print ``wrote PATH`` (with ``note`` after it, e.g. a duration)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=indent, default=_plain) + "\n")
    print(f"wrote {path}{note}")
    return path
