"""What a damper test is, read from its samples and metadata (constant current or not, excitation frequency,
peak velocity, the constant current), and a model's inputs and target from a test (:func:`model_io`).
"""

from __future__ import annotations

import math

import numpy as np

from mr_env.identification.data import DamperTest

KINDS = ("forward", "inverse")


def is_constant_current(test: DamperTest, tol: float = 1e-9) -> bool:
    """True when the commanded current never changes during the test."""
    return bool(np.ptp(test.current) <= tol)


def test_frequency(test: DamperTest) -> float | None:
    """Excitation frequency in Hz from the test's metadata, if it records one."""
    for key in ("frequency", "frequency_hz", "f"):
        value = test.meta.get(key)
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    return None


def test_max_velocity(test: DamperTest) -> float:
    """Peak piston velocity (m/s): the metadata's nominal value if any, else max |v| rounded to 1 mm/s."""
    for key in ("v_max", "max_velocity", "velocity_max"):
        value = test.meta.get(key)
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    f, amp = test_frequency(test), test.meta.get("amplitude")
    if f is not None and isinstance(amp, (int, float)) and amp > 0:
        return round(2 * math.pi * f * float(amp), 3)
    return round(float(np.max(np.abs(test.v))), 3)


def test_current(test: DamperTest) -> float | None:
    """The constant commanded current (A) of a constant-current test, else None."""
    return round(float(test.current[0]), 3) if is_constant_current(test) else None


def model_io(test: DamperTest, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Model inputs (T, 3) and target (T,) of a test: forward (i, x, v) -> F, inverse (F, x, v) -> i."""
    if kind == "forward":
        return np.stack([test.current, test.x, test.v], axis=1), np.asarray(test.force, float)
    if kind == "inverse":
        return np.stack([test.force, test.x, test.v], axis=1), np.asarray(test.current, float)
    raise ValueError(f"model kind must be one of {KINDS}, got {kind!r}")
