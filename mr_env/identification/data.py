"""Damper test data: the in-memory record shared by the rig, the readers and identification.

One :class:`DamperTest` is one test (one file, or one test id in a multi-test file). All arrays are 1-D,
the same length, SI units: time in s, commanded coil current in A, piston displacement in m, piston
velocity in m/s, damper force in N. ``meta`` holds free-form metadata (source file, amplitude,
frequency, nominal current, noise level...).

Data set files (CSV, NPZ) are :mod:`mr_env.identification.dataset_format`, the measured UTFSM tests
:mod:`mr_env.identification.utfsm`. Every reader error is a :class:`DataFormatError` (a ``ValueError``) whose
message starts with ``path:line:`` (CSV, measured text files) or ``path: test 'name', sample i:`` (NPZ), and
names the column.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from fractions import Fraction

import numpy as np

#: The data columns of a test, in file order, with their SI units.
COLUMNS = ("t", "current", "x", "v", "force")
SI_UNITS = {"t": "s", "current": "A", "x": "m", "v": "m/s", "force": "N"}


class DataFormatError(ValueError):
    """A data file that cannot be read; the message names the file and the line/sample and column."""


@dataclass
class DamperTest:
    """One damper test, SI units (see module docstring)."""

    name: str
    t: np.ndarray
    current: np.ndarray
    x: np.ndarray
    v: np.ndarray
    force: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Normalise to 1-D float arrays of one length: everything downstream relies on it.
        for col in COLUMNS:
            setattr(self, col, np.asarray(getattr(self, col), dtype=float))
        shapes = {col: getattr(self, col).shape for col in COLUMNS}
        if any(len(s) != 1 for s in shapes.values()) or len({s[0] for s in shapes.values()}) != 1:
            raise ValueError(
                f"DamperTest {self.name!r}: t, current, x, v, force must be 1-D of one length, got {shapes}"
            )

    @property
    def ts(self) -> float:
        """Sample period in s (median spacing of ``t``)."""
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """t[-1] - t[0] in s."""
        return float(self.t[-1] - self.t[0]) if len(self) else 0.0

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def segment(self, start: int | None = None, stop: int | None = None, **meta) -> DamperTest:
        """Samples ``start:stop`` as a new test (copies), with ``meta`` added to a copy of the metadata."""
        sl = slice(start, stop)
        return DamperTest(self.name, *(getattr(self, c)[sl].copy() for c in COLUMNS), meta={**self.meta, **meta})


# --------------------------------------------------------------------------------------------------------
# Validation shared by the readers


def _first(mask: np.ndarray) -> int:
    return int(np.argmax(mask))


def _check_arrays(cols: dict[str, np.ndarray], where) -> None:
    """Finite values and strictly increasing time; ``where(i, col)`` formats the location of sample i."""
    for col in COLUMNS:
        bad = ~np.isfinite(cols[col])
        if bad.any():
            i = _first(bad)
            raise DataFormatError(f"{where(i, col)}: value {float(cols[col][i])!r} is not a finite number")
    dt = np.diff(cols["t"])
    if (dt <= 0).any():
        i = _first(dt <= 0) + 1
        raise DataFormatError(
            f"{where(i, 't')}: time must increase strictly (t = {float(cols['t'][i])!r} after "
            f"{float(cols['t'][i - 1])!r})"
        )


# --------------------------------------------------------------------------------------------------------
# Resampling and splitting


def resample(test: DamperTest, ts: float) -> DamperTest:
    """The test on a new uniform grid of sample time ``ts`` (s), starting at ``test.t[0]``.

    Method:
    - Downsampling (``ts`` > the test's): x, v and force by anti-aliased polyphase resampling
      (``scipy.signal.resample_poly``, Kaiser-windowed FIR, zero phase, ``padtype="line"`` against edge
      transients); an integer ratio is plain anti-aliased decimation. The ratio must be rational
      (denominator ≤ 1000).
    - Upsampling: x, v and force by cubic-spline interpolation (not-a-knot).
    - The commanded current is never filtered: it is a held command, so each new sample takes the value
      in force at its time (zero-order hold), which keeps steps sharp and the range unchanged.
    The input must be uniformly sampled. The new grid stops at the last original time.
    """
    from scipy.interpolate import CubicSpline
    from scipy.signal import resample_poly

    if not (math.isfinite(ts) and ts > 0):
        raise ValueError(f"resample: ts must be a positive number of seconds, got {ts!r}")
    if len(test) < 2:
        raise ValueError(f"resample: test {test.name!r} has fewer than two samples")
    old = test.ts
    if np.any(np.abs(np.diff(test.t) - old) > 1e-3 * old):
        raise ValueError(f"resample: test {test.name!r} is not uniformly sampled")
    n_new = int(math.floor(test.duration / ts + 1e-9)) + 1
    t_new = test.t[0] + ts * np.arange(n_new)
    idx = np.minimum(np.floor((t_new - test.t[0]) / old + 1e-6).astype(int), len(test) - 1)
    current = test.current[idx]
    ratio = Fraction(ts / old).limit_denominator(1000)
    if abs(float(ratio) - ts / old) > 1e-9 * ts / old:
        raise ValueError(f"resample: ratio {ts / old!r} of the sample times is not a simple fraction")
    if ratio == 1:
        return test.segment()
    if ratio > 1:  # downsampling: anti-aliased
        down, up = ratio.numerator, ratio.denominator
        sig = {c: resample_poly(getattr(test, c), up, down, padtype="line")[:n_new] for c in ("x", "v", "force")}
        how = f"resample_poly up={up} down={down}"
    else:
        sig = {c: CubicSpline(test.t, getattr(test, c))(t_new) for c in ("x", "v", "force")}
        how = "cubic spline"
    meta = {**test.meta, "resampled_from_ts": old, "resample_method": how}
    return DamperTest(test.name, t_new, current, sig["x"], sig["v"], sig["force"], meta=meta)


def split_train_validation(
    tests: Sequence[DamperTest], fraction: float = 0.7, by: str = "test", seed: int | None = None
) -> tuple[list[DamperTest], list[DamperTest]]:
    """Split tests into training and validation sets (the paper: 70 % trains, 30 % validates).

    ``by="test"`` (default): whole tests, so no sample, and no stretch of a periodic steady state, of a
    validation test is ever seen in training; validation then measures generalisation to unseen
    conditions. With ``seed=None`` the validation tests are spread evenly through the given order
    (test j validates when ``floor((j+1) q) > floor(j q)``, q = 1 - fraction): for the paper's
    velocity-major, current-minor order that is e.g. 0.3, 0.6, 0.9 A at 0.052 m/s, 0.2, 0.5, 0.8 A at
    0.131 m/s, ..., so every velocity and the whole current range stay in training. With a ``seed`` a
    random permutation chooses instead. ``floor(n q)`` tests validate (at least one, at most n - 1).
    Test names must be unique, so the same test cannot land on both sides.

    ``by="time"``: each test is cut at sample ``round(fraction * len)``; the first part trains, the rest
    validates (always *after* its training part). No sample is shared, but a periodic test's validation
    part repeats cycles seen in training, so this only checks the fit; a recurrent model run on a
    validation part starts cold, so score it after a warm-up.

    ``meta`` of every returned test gets ``split`` ("train"/"validation"); ``by="time"`` also records
    ``split_start`` (index of the part's first sample in the original test).
    """
    tests = list(tests)
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must lie strictly between 0 and 1, got {fraction!r}")
    if not tests:
        raise ValueError("split_train_validation: no tests")
    if by == "time":
        train, val = [], []
        for t in tests:
            k = int(round(fraction * len(t)))
            if k < 2 or len(t) - k < 2:
                raise ValueError(f"test {t.name!r} ({len(t)} samples) is too short to split at {fraction}")
            train.append(t.segment(0, k, split="train", split_start=0))
            val.append(t.segment(k, None, split="validation", split_start=k))
        return train, val
    if by != "test":
        raise ValueError(f"by must be 'test' or 'time', got {by!r}")
    names = [t.name for t in tests]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"split by test needs unique test names (a duplicate could leak into validation): {dup}")
    n = len(tests)
    if n < 2:
        raise ValueError("split by test needs at least two tests")
    q = 1.0 - fraction
    if seed is None:
        is_val = [math.floor((j + 1) * q + 1e-9) > math.floor(j * q + 1e-9) for j in range(n)]
        if not any(is_val):
            is_val[-1] = True
    else:
        n_val = min(max(math.floor(n * q + 1e-9), 1), n - 1)
        chosen = set(np.random.default_rng(seed).permutation(n)[:n_val].tolist())
        is_val = [j in chosen for j in range(n)]
    if all(is_val):
        is_val[0] = False
    train = [replace(t, meta={**t.meta, "split": "train"}) for t, v in zip(tests, is_val, strict=True) if not v]
    val = [replace(t, meta={**t.meta, "split": "validation"}) for t, v in zip(tests, is_val, strict=True) if v]
    return train, val
