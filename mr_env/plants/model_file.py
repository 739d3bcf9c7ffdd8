"""Model files: the format every identified model is stored in, and the shipped models by name.

A model file is one JSON object that starts with the same header for every model family
(:func:`file_header`): ``format`` (the family's format name), ``format_version``, ``kind`` (``"forward"`` or
``"inverse"``), ``ts`` (the sample time in s the model was identified at), ``inputs`` and ``output`` (name and SI
unit of each signal, :class:`SignalSpec`); the family's own fields follow. Each family registers its format
name with a loader (:func:`register_format`) in its own module: :mod:`mr_env.plants.rnn` (``mrdamper-rnn``,
the paper's Elman networks), :mod:`mr_env.plants.gated` (``mrdamper-gated``) and
:mod:`mr_env.plants.gated_inverse` (``mrdamper-gated-inverse``). :func:`load_model` reads a file or a shipped
model by name (:data:`MODELS_DIR`), dispatches on ``format`` and checks the sample time, so a third family adds
a module with its loader and its import in :mod:`mr_env.plants` and touches neither of the others.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mr_env.registry import check_name_free

#: Folder of the shipped model files (package data).
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
#: Relative tolerance when comparing a file's sample time with a requested one.
TS_RTOL = 1e-9

#: a format's loader: (file content, file path) -> model; raises ValueError naming the file
Loader = Callable[[Mapping[str, Any], Path], Any]
_FORMATS: dict[str, Loader] = {}


@dataclass(frozen=True)
class SignalSpec:
    """Name and SI unit of one model input or output."""

    name: str
    unit: str


def file_header(fmt: str, version: int, model: Any) -> dict[str, Any]:
    """The fields every model file starts with: format, version, kind, ts, inputs and output (name, unit)."""
    return {
        "format": fmt,
        "format_version": version,
        "kind": model.kind,
        "ts": model.ts,
        "inputs": [{"name": s.name, "unit": s.unit} for s in model.inputs],
        "output": {"name": model.output.name, "unit": model.output.unit},
    }


def register_format(fmt: str, loader: Loader) -> None:
    """Make :func:`load_model` read files whose ``format`` field is ``fmt`` with ``loader``."""
    check_name_free("model file format", fmt, _FORMATS.get(fmt), loader)
    _FORMATS[fmt] = loader


def formats() -> list[str]:
    """The registered model file formats."""
    return sorted(_FORMATS)


def shipped_models() -> list[str]:
    """Names of the model files shipped in ``mr_env/models`` (e.g. ``"forward"``, ``"inverse"``)."""
    return sorted(p.stem for p in MODELS_DIR.glob("*.json"))


def resolve_model_path(path_or_name: str | Path) -> Path:
    """A shipped model name (``"forward"``) -> its file; any other value is taken as a path."""
    p = Path(path_or_name)
    if isinstance(path_or_name, str) and p.suffix == "" and len(p.parts) == 1:
        shipped = MODELS_DIR / f"{path_or_name}.json"
        if shipped.is_file():
            return shipped
        raise ValueError(
            f"no shipped model named {path_or_name!r} (shipped: {', '.join(shipped_models()) or 'none'}); "
            "give a file path ending in .json for other models"
        )
    return p


def load_model(path_or_name: str | Path, ts: float | None = None) -> Any:
    """Load and check a model file (or a shipped model by name, e.g. ``"forward"``, ``"inverse"``).

    Returns the model its ``format`` names: an :class:`~mr_env.plants.rnn.RNNModel` (``mrdamper-rnn``: the
    paper's Elman networks), a :class:`~mr_env.plants.gated.GatedModel` (``mrdamper-gated``: the default
    forward model) or a :class:`~mr_env.plants.gated_inverse.GatedInverse` (``mrdamper-gated-inverse``). All have
    ``kind``, ``ts``, ``current_range``, ``state_dim`` and ``stepper(n)`` (batched NumPy stepping).

    Args:
        path_or_name: a ``.json`` model file or the name of a shipped model.
        ts: the sample time (s) the caller will run the model at; if given it must equal the file's.

    Raises:
        ValueError: naming the file and what is wrong: unreadable or not JSON, unknown format or version,
            missing field, wrong shape, NaN/inf weights, or a sample time other than ``ts``.
    """
    path = resolve_model_path(path_or_name)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"model file {path}: cannot be read ({exc.strerror or exc})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"model file {path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(d, dict):
        raise ValueError(f"model file {path}: content is not a JSON object")
    loader = _FORMATS.get(d.get("format"))
    if loader is None:
        raise ValueError(
            f"model file {path}: unknown format {d.get('format')!r}; this version reads {', '.join(formats())}"
        )
    model = loader(d, path)
    if ts is not None and not math.isclose(float(ts), model.ts, rel_tol=TS_RTOL, abs_tol=0.0):
        raise ValueError(
            f"model file {path}: identified at ts = {model.ts:g} s but ts = {ts:g} s was requested; a recurrent "
            "model only runs at the sample time it was identified at (identify a model at the requested ts, "
            "or run at its ts)"
        )
    return model


def check_current_range(model: Any, current_max: float, what: str = "model") -> None:
    """``ValueError`` unless ``model`` was identified on currents covering [0, ``current_max``] A."""
    lo, hi = model.current_range
    if current_max > hi * (1 + 1e-9) or lo > 1e-9:
        name = getattr(model, "source", None) or repr(model)
        raise ValueError(
            f"{what} {name} was identified on currents {lo:g}-{hi:g} A, which does not cover the env's "
            f"current range 0-{current_max:g} A (current_max); use a model identified up to {current_max:g} A "
            f"or current_max <= {hi:g}"
        )
