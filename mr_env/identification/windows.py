"""Training windows: how identification cuts tests into equal-length windows (:class:`WindowConfig`,
:func:`make_windows`), each starting from the zero state with its washout left out of the loss (:class:`Windows`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mr_env.identification.data import DamperTest
from mr_env.identification.properties import is_constant_current, model_io, test_frequency


@dataclass
class WindowConfig:
    """How tests are cut into training windows (see the module docstring); times in s.

    Constant-current tests contribute their last ``cycles`` periods (at most ``max_windows`` windows),
    time-varying-current tests ``varying_windows`` windows spread over the whole test.
    """

    cycles: float | None = 1.0
    window: float = 0.12
    washout: float = 0.02
    stride: int = 10
    max_windows: int | None = None
    #: windows per time-varying-current test (evenly spread over the whole test; None: all)
    varying_windows: int | None = 12

    def __post_init__(self) -> None:
        if self.window <= self.washout or self.washout < 0:
            raise ValueError(f"need 0 <= washout < window, got washout={self.washout}, window={self.window}")
        if self.stride < 1:
            raise ValueError(f"stride must be >= 1, got {self.stride}")
        if self.cycles is not None and self.cycles <= 0:
            raise ValueError(f"cycles must be positive or None, got {self.cycles}")


@dataclass
class Windows:
    """Equal-length windows of several tests: inputs (T, n, k), target (T, n) in SI; loss rows ``keep``."""

    inputs: np.ndarray
    target: np.ndarray
    keep: np.ndarray
    test_index: np.ndarray
    start: np.ndarray

    @property
    def n_loss_samples(self) -> int:
        """Number of residuals (kept samples times windows)."""
        return int(self.keep.size * self.inputs.shape[1])


def segment(test: DamperTest, cycles: float | None) -> slice:
    """The last ``cycles`` periods of a test (whole test without a known frequency or for None)."""
    f = test_frequency(test)
    n = len(test)
    if cycles is None or f is None:
        return slice(0, n)
    length = int(round(cycles / f / test.ts))
    return slice(max(0, n - length), n)


def make_windows(tests: Sequence[DamperTest], kind: str, config: WindowConfig) -> Windows:
    """Cut the tests into equal-length windows (a shorter test gives one window if long enough)."""
    if not tests:
        raise ValueError("no tests to make training windows from")
    ts = tests[0].ts
    for t in tests:
        if not math.isclose(t.ts, ts, rel_tol=1e-6):
            raise ValueError(
                f"tests have different sample times ({t.name}: {t.ts:g} s, {tests[0].name}: {ts:g} s); resample them"
            )
    length = int(round(config.window / ts))
    wash = int(round(config.washout / ts))
    ins, tgts, idx, starts = [], [], [], []
    for i, test in enumerate(tests):
        constant = is_constant_current(test)
        seg = segment(test, config.cycles if constant else None)
        n_seg = seg.stop - seg.start
        if n_seg < length:
            if len(test) < length:
                continue  # too short for a window
            seg = slice(len(test) - length, len(test))
            n_seg = length
        count = n_seg // length
        offsets = seg.start + (n_seg - count * length) + length * np.arange(count)  # end-aligned
        cap = config.max_windows if constant else config.varying_windows
        if cap is not None and count > cap:
            pick = np.round(np.linspace(0, count - 1, cap)).astype(int)
            offsets = offsets[np.unique(pick)]
        x, y = model_io(test, kind)
        for o in offsets:
            ins.append(x[o : o + length])
            tgts.append(y[o : o + length])
            idx.append(i)
            starts.append(int(o))
    if not ins:
        raise ValueError(f"every test is shorter than one window of {config.window} s")
    return Windows(
        inputs=np.stack(ins, axis=1),
        target=np.stack(tgts, axis=1),
        keep=np.arange(wash, length, config.stride),
        test_index=np.asarray(idx),
        start=np.asarray(starts),
    )
