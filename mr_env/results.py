"""Results files: the JSON every benchmark (and ``--json`` option) writes, in one place."""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import sys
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


def simd() -> dict[str, list[str]]:
    """NumPy's SIMD extensions on this machine (``numpy.show_runtime()``'s: its compiled baseline and the dispatch
    targets this CPU has); empty where NumPy does not say (before 2.0). Two CPUs of one model name can differ here,
    and NumPy picks its kernels, so its rounding, by them."""
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    except ImportError:
        return {}
    return {"baseline": list(__cpu_baseline__), "found": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]}


def machine() -> str:
    """The machine a measurement ran on, in words (CPU model, cores, OS, Python, NumPy and the widest SIMD
    extension it dispatches to here, :func:`simd`): no host name."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    found = simd().get("found") or []
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}, "
        f"Python {platform.python_version()}, NumPy {np.__version__}" + (f" (SIMD {found[-1]})" if found else "")
    )


def _command_line() -> str:
    """``sys.argv`` as the user typed it: ``mrdamper ...``, ``python -m pkg ...``, ``python path/to/x.py ...``."""
    prog = Path(sys.argv[0])
    if prog.name == "__main__.py":
        head = f"python -m {prog.parent.name}"
    elif prog.suffix == ".py":
        try:
            head = f"python {prog.resolve().relative_to(Path.cwd())}"
        except ValueError:
            head = f"python {prog}"
    else:
        head = prog.name
    return " ".join([head, *(shlex.quote(a) for a in sys.argv[1:])])


def provenance(command: str | None = None, env_id: str | None = None) -> dict[str, str]:
    """``{"command", "date", "machine", "version", "env_id"}`` of a measurement: the command line (default
    ``sys.argv``), the UTC date and time (ISO 8601), :func:`machine`, the package's version with the version of its
    episodes' numbers (``mr_env.SIGNALS_VERSION``), and the env id measured (default the newest,
    ``mr_env.ENV_ID``); the stamp under every table generated from the results."""
    from mr_env import ENV_ID, SIGNALS_VERSION, __version__
    from mr_env.safety import mask_credentials

    return {
        "command": mask_credentials(command or _command_line()),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine(),
        "version": f"mrdamper-gym {__version__}, signals version {SIGNALS_VERSION}",
        "env_id": env_id or ENV_ID,
    }


def write_json(path: str | Path, data: Any, indent: int = 2, note: str = "", env_id: str | None = None) -> Path:
    """Write ``data`` as JSON to ``path`` (parent folders made; NumPy values as numbers, other values JSON
    cannot hold as text) and print ``wrote PATH`` (with ``note`` after it, e.g. a duration). A dict gets a
    ``provenance`` entry (:func:`provenance`, with ``env_id``) unless it has one."""
    if isinstance(data, dict) and "provenance" not in data:
        data = {**data, "provenance": provenance(env_id=env_id)}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=indent, default=_plain) + "\n")
    print(f"wrote {path}{note}")
    return path
