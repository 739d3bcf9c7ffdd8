"""Piston excitation: the displacement x (m) and velocity ẋ (m/s) imposed on the damper.

Every excitation is a small component with one interface, so the rig, the data generator and (later)
the environment can swap them freely:

- ``reset(rng=None)`` — start a new realisation. Deterministic signals ignore ``rng``; random ones
  (:class:`mr_env.signals.road.RoadExcitation`) draw their realisation from the given :class:`numpy.random.Generator`
  (or seed) here, never in ``__call__``, so evaluation is a pure function of time afterwards.
- ``__call__(t) -> (x, v)`` — Python floats at one time ``t`` (s); the cheap scalar path for a
  step-by-step loop.
- ``evaluate(t) -> (x, v)`` — NumPy arrays of ``t``'s shape; the vectorised path for offline work.

Velocities are analytic (never differentiated numerically): the rig's Bouc–Wen ż equation is driven by
ẋ and a differenced noisy displacement would corrupt it (RIG.md, "Numerics").

The damper's usable stroke is ±37 mm (RD-8041-1, 74 mm); excitations check their amplitude against it,
and :func:`check_motion` checks an evaluated (e.g. user-supplied) motion against it.

This module holds the interface (:class:`Excitation`), the stroke check, the piston at rest, the paper's sine
tests and a user function as an excitation; the road is :mod:`mr_env.signals.road`.
:data:`mr_env.signals.excitation_registry.EXCITATIONS` names the built-ins (``"none"``, ``"sine"``, ``"road"``,
``"mixed"``: one of several drawn per episode) for :func:`~mr_env.signals.excitation_registry.make_excitation`,
which also accepts an instance or a plain function ``f(t) -> (x, v)``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

#: Half of the RD-8041-1 stroke (74 mm): the largest displacement magnitude an excitation may reach (m).
STROKE_HALF = 0.037
#: The paper's displacement amplitude for the identification tests (m).
PAPER_AMPLITUDE = 0.02085
#: The paper's test frequencies (Hz) and their maximum piston velocities as the paper rounds them (m/s).
PAPER_FREQUENCIES = (0.4, 1.0, 2.0, 4.0)
PAPER_MAX_VELOCITIES = (0.052, 0.131, 0.262, 0.524)


def check_stroke(peak_displacement: float, what: str = "excitation") -> None:
    """Raise ``ValueError`` unless ``|peak_displacement|`` (m) lies within the ±37 mm stroke."""
    if not math.isfinite(peak_displacement):
        raise ValueError(f"{what}: displacement must be finite, got {peak_displacement!r}")
    if abs(peak_displacement) > STROKE_HALF:
        raise ValueError(
            f"{what}: peak displacement {abs(peak_displacement) * 1e3:.2f} mm exceeds the damper's "
            f"±{STROKE_HALF * 1e3:.0f} mm stroke (give the amplitude in metres)"
        )


class Excitation(ABC):
    """Base class of piston excitations (see the module docstring for the interface)."""

    #: True when ``reset`` draws a new realisation (a vector env then keeps one copy per row).
    random = False

    def reset(self, rng: np.random.Generator | int | None = None) -> None:  # noqa: B027 (optional hook)
        """Start a new realisation; deterministic excitations have nothing to do."""

    @abstractmethod
    def __call__(self, t: float) -> tuple[float, float]:
        """Displacement (m) and velocity (m/s) at time ``t`` (s), as floats."""

    @abstractmethod
    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Displacement (m) and velocity (m/s) at the times ``t`` (s), arrays of ``t``'s shape."""

    @property
    def max_velocity(self) -> float:
        """Largest |ẋ| the excitation reaches (m/s)."""
        raise NotImplementedError


class NoExcitation(Excitation):
    """A piston at rest: x = ẋ = 0 (the linear-block plant needs no piston motion)."""

    def __call__(self, t: float) -> tuple[float, float]:
        return 0.0, 0.0

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        return np.zeros_like(t), np.zeros_like(t)

    @property
    def max_velocity(self) -> float:
        return 0.0

    def __repr__(self) -> str:
        return "NoExcitation()"


class SineExcitation(Excitation):
    """Sinusoidal displacement x(t) = X sin(2π f t + φ), ẋ(t) = 2π f X cos(2π f t + φ).

    Args:
        amplitude: X in m, ``0 < X ≤ 0.037`` (the stroke); defaults to the paper's 20.85 mm.
        frequency: f in Hz (> 0).
        phase: φ in rad (default 0: the test starts at mid-stroke, moving out at full speed).
    """

    def __init__(self, amplitude: float = PAPER_AMPLITUDE, frequency: float = 1.0, phase: float = 0.0) -> None:
        amplitude, frequency, phase = float(amplitude), float(frequency), float(phase)
        if not amplitude > 0:
            raise ValueError(f"SineExcitation: amplitude must be positive (m), got {amplitude!r}")
        check_stroke(amplitude, "SineExcitation")
        if not (math.isfinite(frequency) and frequency > 0):
            raise ValueError(f"SineExcitation: frequency must be a positive finite number (Hz), got {frequency!r}")
        if not math.isfinite(phase):
            raise ValueError(f"SineExcitation: phase must be finite (rad), got {phase!r}")
        self.amplitude = amplitude
        self.frequency = frequency
        self.phase = phase
        self._omega = 2.0 * math.pi * frequency

    @classmethod
    def from_max_velocity(cls, v_max: float, amplitude: float = PAPER_AMPLITUDE, phase: float = 0.0) -> SineExcitation:
        """The sine of amplitude ``amplitude`` (m) whose peak velocity is exactly ``v_max`` (m/s).

        f = v_max / (2π X). Note the paper's velocities are rounded: ``from_max_velocity(0.052)`` gives
        0.397 Hz, whereas the paper's test is 0.4 Hz (0.0524 m/s); use :meth:`paper_preset` for those.
        """
        v_max = float(v_max)
        if not (math.isfinite(v_max) and v_max > 0):
            raise ValueError(f"SineExcitation: v_max must be a positive finite number (m/s), got {v_max!r}")
        check_stroke(amplitude, "SineExcitation")
        return cls(amplitude, v_max / (2.0 * math.pi * float(amplitude)), phase)

    @classmethod
    def paper_preset(cls, v_max: float, phase: float = 0.0) -> SineExcitation:
        """One of the paper's four tests, named by its (rounded) maximum velocity in m/s.

        ``v_max`` ∈ {0.052, 0.131, 0.262, 0.524} → X = 20.85 mm and f = 0.4, 1, 2, 4 Hz respectively.
        """
        for f, v in zip(PAPER_FREQUENCIES, PAPER_MAX_VELOCITIES, strict=True):
            if abs(float(v_max) - v) < 5e-4:
                return cls(PAPER_AMPLITUDE, f, phase)
        raise ValueError(f"no paper preset for v_max={v_max!r} m/s; presets are {PAPER_MAX_VELOCITIES}")

    @property
    def max_velocity(self) -> float:
        return self._omega * self.amplitude

    @property
    def period(self) -> float:
        """1/f in s."""
        return 1.0 / self.frequency

    def __call__(self, t: float) -> tuple[float, float]:
        ph = self._omega * t + self.phase
        return self.amplitude * math.sin(ph), self._omega * self.amplitude * math.cos(ph)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ph = self._omega * np.asarray(t, dtype=float) + self.phase
        return self.amplitude * np.sin(ph), (self._omega * self.amplitude) * np.cos(ph)

    def __repr__(self) -> str:
        return f"SineExcitation(amplitude={self.amplitude!r}, frequency={self.frequency!r}, phase={self.phase!r})"


def check_motion(x: np.ndarray, v: np.ndarray, what: str = "excitation") -> None:
    """Raise ``ValueError`` unless an evaluated motion is usable: ``x`` (m) and ``v`` (m/s) of one shape,
    all finite, and ``max |x|`` within the ±37 mm stroke (see :func:`check_stroke`).

    For an env to check a user's excitation once it has evaluated it on the episode's time grid.
    """
    x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
    if x.shape != v.shape:
        raise ValueError(f"{what}: displacement and velocity must have the same shape, got {x.shape} and {v.shape}")
    for name, a in (("displacement", x), ("velocity", v)):
        bad = np.count_nonzero(~np.isfinite(a))
        if bad:
            raise ValueError(f"{what}: {name} must be finite, got {bad} NaN/inf value(s) of {a.size}")
    if x.size:
        check_stroke(float(np.max(np.abs(x))), what)


class CallableExcitation(Excitation):
    """Wrap a user function ``fn(t) -> (x, v)``: displacement (m) and velocity (m/s) at time t (s).

    ``fn`` may be vectorised: :meth:`evaluate` first calls it on the whole array and falls back to one call
    per time when that fails or returns arrays of another shape. Its values are not checked here; an env
    checks them with :func:`check_motion` after evaluating. ``reset`` has nothing to draw.
    """

    def __init__(self, fn: Callable[[Any], Any]) -> None:
        if not callable(fn):
            raise TypeError(f"CallableExcitation: fn must be callable as fn(t) -> (x, v), got {type(fn).__name__}")
        self.fn = fn

    def __call__(self, t: float) -> tuple[float, float]:
        x, v = self.evaluate(np.asarray(float(t)))
        return float(x), float(v)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        try:
            x, v = (np.asarray(a, dtype=float) for a in self.fn(t))
            if x.shape != t.shape or v.shape != t.shape:
                raise ValueError
        except Exception:  # not vectorised: fall back to one call per time
            xv = [self._pair(self.fn(float(s))) for s in t.ravel()]
            xv = np.array(xv, dtype=float).reshape(*t.shape, 2)
            x, v = xv[..., 0], xv[..., 1]
        return x, v

    @staticmethod
    def _pair(out: Any) -> tuple[float, float]:
        try:
            x, v = out
            return float(x), float(v)
        except (TypeError, ValueError):
            raise ValueError(
                f"user excitation function must return a pair (x in m, v in m/s) of numbers, got {out!r}"
            ) from None

    @property
    def max_velocity(self) -> float:
        raise NotImplementedError("CallableExcitation: max |ẋ| of a user function is unknown; evaluate it")

    def __repr__(self) -> str:
        return f"CallableExcitation({self.fn!r})"


def sine_excitation(
    v_max: float = 0.131, amplitude: float = PAPER_AMPLITUDE, frequency: float | None = None, phase: float = 0.0
) -> SineExcitation:
    """The ``"sine"`` excitation: X sin(2π f t + φ) with X = ``amplitude`` (m) and φ = ``phase`` (rad).

    With ``frequency`` (Hz) given it is used and ``v_max`` is ignored. Otherwise f follows from the peak
    velocity ``v_max`` (m/s): the paper's test (:meth:`SineExcitation.paper_preset`, e.g. 0.131 → 1 Hz) when
    ``v_max`` is one of :data:`PAPER_MAX_VELOCITIES` and ``amplitude`` is the paper's 20.85 mm, else
    f = v_max / (2π X) (:meth:`SineExcitation.from_max_velocity`).
    """
    if frequency is not None:
        return SineExcitation(amplitude, frequency, phase)
    if float(amplitude) == PAPER_AMPLITUDE:
        try:
            return SineExcitation.paper_preset(v_max, phase)
        except ValueError:  # not one of the paper's velocities
            pass
    return SineExcitation.from_max_velocity(v_max, amplitude, phase)
