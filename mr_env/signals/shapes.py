"""Deterministic signal shapes with analytic first and second derivatives (:class:`~mr_env.signals.base.Signal`):
a constant, a step, the paper's sine and composite sine (eqs. 23, 24), a triangle and a multisine."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mr_env.signals.base import Signal, Triple, _check_finite
from mr_env.signals.sinusoids import sinusoid_sums


class Constant(Signal):
    """A constant ``offset`` (signal unit)."""

    def _shape(self, tau: np.ndarray) -> Triple:
        z = np.zeros_like(tau)
        return z, z, z


class Step(Signal):
    """``offset + amplitude`` from ``start_time`` on (``offset`` before). Derivatives are 0 (the impulse
    at the jump is not representable and is left out, as the paper's analytic derivatives do).

    Defaults: the project's Table I step, 0 → 1 kN at t = 0 (ERRATA.md).
    """

    def __init__(self, amplitude: float = 1000.0, offset: float = 0.0, start_time: float = 0.0) -> None:
        super().__init__(offset, start_time)
        self.amplitude = _check_finite("amplitude", amplitude)

    def _shape(self, tau: np.ndarray) -> Triple:
        z = np.zeros_like(tau)
        return z + self.amplitude, z, z


class Sine(Signal):
    """``offset + amplitude * sin(2π f τ + phase)``, eq. (23). Defaults: 2.5 kN at 8 Hz (Table I)."""

    def __init__(
        self,
        amplitude: float = 2500.0,
        frequency: float = 8.0,
        offset: float = 0.0,
        phase: float = 0.0,
        start_time: float = 0.0,
    ) -> None:
        super().__init__(offset, start_time)
        self.amplitude = _check_finite("amplitude", amplitude)
        self.frequency = _check_finite("frequency (Hz)", frequency, positive=True)
        self.phase = _check_finite("phase (rad)", phase)

    def _shape(self, tau: np.ndarray) -> Triple:
        w = 2.0 * np.pi * self.frequency
        arg = w * tau + self.phase
        s, c = np.sin(arg), np.cos(arg)
        a = self.amplitude
        return a * s, a * w * c, -a * w * w * s


class CompositeSine(Signal):
    """Eq. (24): ``offset - amplitude * sin(bias - Σ cos(2π f_i τ))``.

    Defaults give the paper's ``1 - 1.5 sin(2 - cos(2π5t) - cos(2π8t) - cos(2π12t))`` kN in newtons.
    """

    def __init__(
        self,
        amplitude: float = 1500.0,
        frequencies: Sequence[float] = (5.0, 8.0, 12.0),
        offset: float = 1000.0,
        bias: float = 2.0,
        start_time: float = 0.0,
    ) -> None:
        super().__init__(offset, start_time)
        self.amplitude = _check_finite("amplitude", amplitude)
        self.bias = _check_finite("bias", bias)
        freqs = tuple(_check_finite("frequencies (Hz)", f, positive=True) for f in frequencies)
        if not freqs:
            raise ValueError("frequencies must hold at least one positive frequency (Hz)")
        self.frequencies = freqs

    def _shape(self, tau: np.ndarray) -> Triple:
        g = np.full_like(tau, self.bias)
        dg = np.zeros_like(tau)
        ddg = np.zeros_like(tau)
        for f in self.frequencies:
            w = 2.0 * np.pi * f
            c, s = np.cos(w * tau), np.sin(w * tau)
            g -= c
            dg += w * s
            ddg += w * w * c
        a = self.amplitude
        sg, cg = np.sin(g), np.cos(g)
        return -a * sg, -a * cg * dg, a * (sg * dg * dg - cg * ddg)


class Triangle(Signal):
    """Symmetric triangle wave ``offset + amplitude * tri(f τ)``, 0 at τ = 0 and rising.

    The slope is ±4·amplitude·f and the second derivative is 0 between corners. Defaults: 1 kN, 2 Hz,
    zero mean (the project's Table I triangle, ERRATA.md).
    """

    def __init__(
        self, amplitude: float = 1000.0, frequency: float = 2.0, offset: float = 0.0, start_time: float = 0.0
    ) -> None:
        super().__init__(offset, start_time)
        self.amplitude = _check_finite("amplitude", amplitude)
        self.frequency = _check_finite("frequency (Hz)", frequency, positive=True)

    def _shape(self, tau: np.ndarray) -> Triple:
        phase = self.frequency * tau + 0.25
        y = self.amplitude * (1.0 - 4.0 * np.abs(np.mod(phase, 1.0) - 0.5))
        # At a corner the slope is that of the coming sample interval (right derivative, as a zero-order
        # hold sees it); the tiny phase shift puts exact corners on that side despite rounding.
        rising = np.mod(phase + 1e-9, 1.0) < 0.5
        dy = np.where(rising, 4.0, -4.0) * (self.amplitude * self.frequency)
        return y, dy, np.zeros_like(tau)


class Multisine(Signal):
    """``offset + Σ a_i sin(2π f_i τ + φ_i)`` with given components (signal unit, Hz, rad)."""

    def __init__(
        self,
        amplitudes: Sequence[float] = (1000.0,),
        frequencies: Sequence[float] = (1.0,),
        phases: Sequence[float] | None = None,
        offset: float = 0.0,
        start_time: float = 0.0,
    ) -> None:
        super().__init__(offset, start_time)
        self._set_components(amplitudes, frequencies, phases)

    def _set_components(
        self, amplitudes: Sequence[float], frequencies: Sequence[float], phases: Sequence[float] | None
    ) -> None:
        a = np.asarray(amplitudes, dtype=float).ravel()
        f = np.asarray(frequencies, dtype=float).ravel()
        p = np.zeros_like(a) if phases is None else np.asarray(phases, dtype=float).ravel()
        if not (a.shape == f.shape == p.shape) or a.size == 0:
            raise ValueError(
                "amplitudes, frequencies and phases must be non-empty and of equal length, got "
                f"{a.size}, {f.size}, {p.size}"
            )
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(p)) and np.all(np.isfinite(f)) and np.all(f > 0)):
            raise ValueError("multisine amplitudes/phases must be finite and frequencies positive (Hz)")
        self.amplitudes, self.frequencies, self.phases = a, f, p

    def _shape(self, tau: np.ndarray) -> Triple:
        y = sinusoid_sums(
            self.amplitudes[None], 2.0 * np.pi * self.frequencies[None], self.phases[None], tau.ravel(), 3
        )
        return tuple(q[0].reshape(tau.shape) for q in y)

    @staticmethod
    def evaluate_rows(signals: Sequence[Multisine], t: np.ndarray) -> Triple:
        """``(y, y', y'')`` (m, w) of the multisines ``signals`` (m, of one component count) at the times ``t`` (w,):
        row j is bitwise ``signals[j].evaluate(t)`` (the env evaluates its rows' windows this way)."""
        t = np.asarray(t, dtype=float)
        if len({s.amplitudes.size for s in signals}) > 1 or len({s.start_time for s in signals}) > 1:
            return tuple(np.stack(q) for q in zip(*(s.evaluate(t) for s in signals), strict=True))
        tau, active = signals[0]._shifted(t)
        shape = sinusoid_sums(
            np.stack([s.amplitudes for s in signals]), 2.0 * np.pi * np.stack([s.frequencies for s in signals]),
            np.stack([s.phases for s in signals]), tau, 3,
        )  # fmt: skip
        return Signal._started(tuple(shape), active, np.array([s.offset for s in signals])[:, None])
