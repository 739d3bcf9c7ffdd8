"""Damper test data: the in-memory record shared by the rig, the readers and identification.

One :class:`DamperTest` is one test (one file, or one test id in a multi-test file). All arrays are 1-D,
the same length, SI units: time in s, commanded coil current in A, piston displacement in m, piston
velocity in m/s, damper force in N. ``meta`` holds free-form metadata (source file, amplitude,
frequency, nominal current, noise level...).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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

    @property
    def ts(self) -> float:
        """Sample period in s (median spacing of ``t``)."""
        return float(np.median(np.diff(self.t)))

    def __len__(self) -> int:
        return int(self.t.shape[0])
