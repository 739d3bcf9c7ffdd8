"""Test-wide settings: files the libraries write to the system temp directory stay inside pytest's own; the
benchmark scripts load as modules (:func:`load_benchmark`)."""

from __future__ import annotations

import importlib.util
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="session")
def load_benchmark() -> Callable[[str], ModuleType]:
    """``load_benchmark(name)``: ``benchmarks/<name>.py`` as a module (the scripts are not a package)."""

    def load(name: str) -> ModuleType:
        if str(BENCHMARKS) not in sys.path:  # a script imports its siblings (``from limits import ...``), as when run
            sys.path.insert(0, str(BENCHMARKS))
        spec = importlib.util.spec_from_file_location(f"benchmark_{name}", BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load


@pytest.fixture(scope="session", autouse=True)
def system_temp_inside_pytest(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Point the system temp directory (``tempfile``, ``TMPDIR`` for subprocesses) and Stable-Baselines3's
    logger folder (``SB3_LOGDIR``, otherwise ``SB3-<date>`` folders in /tmp) into pytest's base temp."""
    tmp = tmp_path_factory.mktemp("system-tmp")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TMPDIR", str(tmp))
        mp.setenv("SB3_LOGDIR", str(tmp / "sb3-logs"))
        mp.setattr(tempfile, "tempdir", str(tmp))
        yield tmp
