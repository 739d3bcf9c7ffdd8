"""Test-wide settings: files the libraries write to the system temp directory stay inside pytest's own."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest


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
