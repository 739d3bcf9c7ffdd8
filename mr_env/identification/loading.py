"""The tests a command identifies on: read from a data set file, a folder of UTFSM tests or the shipped UTFSM
tests, optionally resampled (:func:`load_tests`), and chosen by name (:func:`select_tests`).
"""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from pathlib import Path

from mr_env.identification.data import DamperTest


def load_tests(path: str | Path, ts: float | None = None) -> tuple[list[DamperTest], str]:
    """Tests from a data set file (``dataset_format.read_dataset``), a folder of UTFSM tests (``utfsm.read_utfsm``) or
    ``"utfsm"`` (the 30 measured tests shipped with the package, where no such file exists), optionally
    resampled to ``ts`` (s); returns them and a one-line description."""
    from mr_env.identification import data, utfsm
    from mr_env.identification.dataset_format import read_dataset

    path = utfsm.UTFSM_DIR if str(path) == "utfsm" and not Path(path).exists() else Path(path)
    if path.is_dir():
        where = "mr_env/data/utfsm-sine-tests (shipped)" if path.resolve() == utfsm.UTFSM_DIR else path
        tests, what = list(utfsm.read_utfsm(path)), f"UTFSM measured tests in {where}"
    else:
        tests, what = list(read_dataset(path)), f"data set {path}"
    if not tests:
        raise ValueError(f"{path}: no tests")
    if ts is not None:
        tests = [data.resample(t, ts) for t in tests]
        what += f", resampled to ts = {ts:g} s"
    seeds = {t.meta.get("seed") for t in tests}
    if len(seeds) == 1 and None not in seeds:
        what += f", generated with seed {seeds.pop()}"
    sample_times = sorted({round(t.ts, 12) for t in tests})
    if len(sample_times) > 1:
        raise ValueError(f"{path}: tests have sample times {sample_times} s; pass --ts to resample them to one")
    return tests, what + f" ({len(tests)} tests, ts = {tests[0].ts:g} s)"


def select_tests(tests: Sequence[DamperTest], patterns: Sequence[str] | None) -> list[DamperTest]:
    """Tests whose name matches any of the shell-style ``patterns`` (all for None)."""
    if not patterns:
        return list(tests)
    chosen = [t for t in tests if any(fnmatch.fnmatchcase(t.name, p) for p in patterns)]
    if not chosen:
        raise ValueError(f"no test matches {list(patterns)} (names look like {tests[0].name!r})")
    return chosen
