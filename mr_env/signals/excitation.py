"""Piston excitation: the displacement x (m) and velocity ẋ (m/s) imposed on the damper.

Every excitation is a small component with one interface, so the rig, the data generator and (later)
the environment can swap them freely:

- ``reset(rng=None)`` — start a new realisation. Deterministic signals ignore ``rng``; random ones
  (:class:`RoadExcitation`) draw their realisation from the given :class:`numpy.random.Generator`
  (or seed) here, never in ``__call__``, so evaluation is a pure function of time afterwards.
- ``__call__(t) -> (x, v)`` — Python floats at one time ``t`` (s); the cheap scalar path for a
  step-by-step loop.
- ``evaluate(t) -> (x, v)`` — NumPy arrays of ``t``'s shape; the vectorised path for offline work.

Velocities are analytic (never differentiated numerically): the rig's Bouc–Wen ż equation is driven by
ẋ and a differenced noisy displacement would corrupt it (RIG.md, "Numerics").

The damper's usable stroke is ±37 mm (RD-8041-1, 74 mm); excitations check their amplitude against it,
and :func:`check_motion` checks an evaluated (e.g. user-supplied) motion against it.

:data:`EXCITATIONS` names the built-ins (``"none"``, ``"sine"``, ``"road"``, ``"mixed"``: one of several drawn
per episode) for :func:`make_excitation`,
which also accepts an instance or a plain function ``f(t) -> (x, v)``.
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mr_env.signals.base import SignalLike, SignalRegistry
from mr_env.signals.sinusoids import ROW_CHUNK, grid_step, sinusoid_sums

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


def _positive(owner: str, name: str, value: float, unit: str) -> float:
    """``value`` as a float, or ``ValueError`` unless it is a positive finite number (in ``unit``)."""
    try:
        number = float(value)
        ok = math.isfinite(number) and number > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{owner}: {name} must be a positive finite number ({unit}), got {value!r}")
    return number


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


class RoadExcitation(Excitation):
    """A random, band-limited, road-like displacement within the stroke: x(t) = Σ A_i sin(2π f_i t + φ_i).

    The ``n_components`` frequencies f_i are log-spaced over ``band``: f_i lies in the i-th of ``n_components``
    equal bins of log f, at the bin centre jittered by up to ±1/4 bin (so every f_i lies inside ``band``).
    The amplitudes follow an ISO 8608-like displacement spectrum S_x(f) ∝ f⁻² (a flat velocity spectrum):
    A_i ∝ √(S_x(f_i) Δf_i) with Δf_i ∝ f_i on the log grid, i.e. A_i ∝ f_i^(-1/2). The phases φ_i are
    uniform in [0, 2π). The velocity is analytic, ẋ(t) = Σ 2π f_i A_i cos(2π f_i t + φ_i).

    The realisation is scaled so that the RMS of ẋ over the horizon grid (``horizon`` s at 1 ms, both ends
    included) is ``rms_velocity``. If the realisation's max |x| over the horizon then exceeds
    ``peak_displacement``, the whole realisation (x and ẋ alike) is scaled down so max |x| equals
    ``peak_displacement`` (less a 1e-12 relative margin against rounding): its velocity RMS is then below
    ``rms_velocity`` (see :attr:`realised_rms_velocity` and :attr:`peak_limited`). max |x| is taken over
    the continuous span [0, ``horizon``], so any time grid inside the horizon stays within the limit.

    Neither needs the horizon evaluated sample by sample: the grid's mean of ẋ² is a double sum of
    Dirichlet kernels over the component pairs (closed form), and the peak is searched on a coarse grid
    (:data:`PEAK_SAMPLES_PER_PERIOD` samples a period of the band's top frequency), refined by Newton's method
    on ẋ = 0 from every coarse sample that the curvature bound ½ max|ẍ| Δt² leaves as a candidate. The scale is
    computed when the realisation is first used, for every row of an env at once (:meth:`evaluate_rows`).
    Evaluation on a uniform grid is :func:`mr_env.signals.sinusoids.sinusoid_sums`' block path.

    After ``horizon`` (and before 0) the quasi-periodic sum is not bounded by ``peak_displacement``: use a
    ``horizon`` at least as long as the motion is evaluated for.

    The realisation is drawn at :meth:`reset` and fixed afterwards; the constructor draws a default one
    from ``np.random.default_rng(0)``.

    Args:
        rms_velocity: target RMS of ẋ over the horizon, m/s (> 0).
        band: (low, high) frequency band in Hz, ``0 < low < high ≤ 250`` (the 1 ms grid then has at least
            4 samples a period of every component).
        n_components: number of sinusoids (integer ≥ 1).
        peak_displacement: the largest |x| allowed, m, ``0 < peak ≤ 0.037`` (the stroke).
        horizon: the span, s (> 0), starting at t = 0, over which the RMS and the peak are computed.
    """

    random = True

    #: Spacing of the horizon grid the RMS is defined on (s).
    GRID_STEP = 1e-3
    #: The highest band edge accepted (Hz): 4 samples a period on the 1 ms grid.
    MAX_FREQUENCY = 250.0
    #: Samples a period of the band's top frequency on the coarse grid the peak search starts from.
    PEAK_SAMPLES_PER_PERIOD = 16
    #: Newton iterations of the peak search (quadratic convergence from within one coarse step).
    PEAK_NEWTON_STEPS = 8
    _CHUNK = 1 << 16  # samples of an irregular time array evaluated at once (bounds the (T, K) phase matrix)

    def __init__(
        self,
        rms_velocity: float = 0.1,
        band: Sequence[float] = (0.5, 8.0),
        n_components: int = 24,
        peak_displacement: float = 0.03,
        horizon: float = 10.0,
    ) -> None:
        self.rms_velocity = _positive("RoadExcitation", "rms_velocity", rms_velocity, "m/s")
        self.band = self._check_band(band)
        if isinstance(n_components, bool) or not isinstance(n_components, numbers.Integral) or n_components < 1:
            raise ValueError(f"RoadExcitation: n_components must be an integer >= 1, got {n_components!r}")
        self.n_components = int(n_components)
        self.peak_displacement = _positive("RoadExcitation", "peak_displacement", peak_displacement, "m")
        check_stroke(self.peak_displacement, "RoadExcitation")
        self.horizon = _positive("RoadExcitation", "horizon", horizon, "s")
        self.reset(np.random.default_rng(0))

    def _check_band(self, band: Sequence[float]) -> tuple[float, float]:
        try:
            lo, hi = (float(f) for f in band)
        except (TypeError, ValueError):
            raise ValueError(f"RoadExcitation: band must be a (low, high) pair in Hz, got {band!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi <= self.MAX_FREQUENCY):
            raise ValueError(
                f"RoadExcitation: band must satisfy 0 < low < high <= {self.MAX_FREQUENCY:g} Hz (finite), got {band!r}"
            )
        return lo, hi

    def horizon_grid(self) -> np.ndarray:
        """The times (s) on which the RMS velocity is defined: 0 … ``horizon``, step ≤ 1 ms."""
        n = math.ceil(self.horizon / self.GRID_STEP - 1e-9)
        return np.linspace(0.0, self.horizon, n + 1)

    def reset(self, rng: np.random.Generator | int | None = None) -> None:
        """Draw a new realisation from ``rng`` (a Generator, used as is; an int seed; or None: fresh entropy).

        Draws only from ``rng`` (jitters, then phases), never from NumPy's global state. The scale is computed
        at the realisation's first use."""
        rng = np.random.default_rng(rng)
        n = self.n_components
        lo, hi = np.log(self.band)
        width = (hi - lo) / n
        self.frequencies = np.exp(lo + width * (np.arange(n) + 0.5 + rng.uniform(-0.25, 0.25, n)))
        self.phases = rng.uniform(0.0, 2.0 * math.pi, n)
        self._omega = 2.0 * math.pi * self.frequencies
        self._shape = self.frequencies**-0.5  # the spectrum's shape, before the scale
        self._amplitudes: np.ndarray | None = None  # the scale is pending
        self._max_velocity: float | None = None

    # ---- the scale, for many realisations at once --------------------------------------------------------
    @staticmethod
    def _scale_pending(roads: Sequence[RoadExcitation]) -> None:
        """Compute the scale of every realisation in ``roads`` still without one, vectorised over those of one
        configuration."""
        groups: dict[tuple, list[RoadExcitation]] = {}
        for road in roads:
            if road._amplitudes is None:
                groups.setdefault((road.n_components, road.horizon, road.band), []).append(road)
        # in chunks of rows: the pairs' arrays of a whole env would dominate a reset's memory
        chunks = [g[i : i + ROW_CHUNK] for g in groups.values() for i in range(0, len(g), ROW_CHUNK)]
        for group in chunks:
            unit = np.stack([r._shape for r in group])
            omega = np.stack([r._omega for r in group])
            phases = np.stack([r.phases for r in group])
            first = group[0]
            grid = first.horizon_grid()
            mean_square = _grid_mean_square(unit * omega, omega, phases, grid.size, float(grid[1] - grid[0]))
            rms = np.sqrt(mean_square)
            scale0 = np.array([r.rms_velocity for r in group]) / rms
            # the peak of the unscaled realisation matters only above peak_displacement / scale
            limit = np.array([r.peak_displacement for r in group]) / scale0
            peak = first._peak_of(unit, omega, phases, limit)
            for j, road in enumerate(group):
                scale = road.rms_velocity / float(rms[j])
                if scale * float(peak[j]) > road.peak_displacement:  # (NaN: below the limit, not refined)
                    scale *= road.peak_displacement / (scale * float(peak[j])) * (1.0 - 1e-12)
                road._amplitudes = scale * road._shape
                road._velocity_amplitudes = road._omega * road._amplitudes
                road._scale = scale
                road._peak = None if math.isnan(peak[j]) else scale * float(peak[j])
                road._rms_velocity = scale * float(rms[j])

    def _peak_of(
        self, unit: np.ndarray, omega: np.ndarray, phases: np.ndarray, limit: np.ndarray | None = None
    ) -> np.ndarray:
        """:func:`_continuous_peak` of (m, K) unscaled components of this configuration."""
        return _continuous_peak(unit, omega, phases, self.horizon, self.band[1], self.PEAK_SAMPLES_PER_PERIOD,
                                self.PEAK_NEWTON_STEPS, limit)  # fmt: skip

    def _scaled(self) -> RoadExcitation:
        if self._amplitudes is None:
            RoadExcitation._scale_pending([self])
        return self

    @property
    def amplitudes(self) -> np.ndarray:
        """A_i (m) of the scaled realisation."""
        return self._scaled()._amplitudes

    @property
    def max_velocity(self) -> float:
        """Largest |ẋ| on the horizon grid (m/s) (evaluated on the grid when first asked for)."""
        if self._max_velocity is None:
            self._max_velocity = float(np.max(np.abs(self.evaluate(self.horizon_grid())[1])))
        return self._max_velocity

    @property
    def peak(self) -> float:
        """Largest |x| over [0, ``horizon``] (m); ≤ ``peak_displacement`` (refined when first asked for where the
        scale did not need it)."""
        road = self._scaled()
        if road._peak is None:
            peak = self._peak_of(self._shape[None], self._omega[None], self.phases[None])
            road._peak = road._scale * float(peak[0])
        return road._peak

    @property
    def realised_rms_velocity(self) -> float:
        """RMS of ẋ on the horizon grid (m/s): ``rms_velocity``, or less where the peak limit applied."""
        return self._scaled()._rms_velocity

    @property
    def peak_limited(self) -> bool:
        """Whether the realisation was scaled down to ``peak_displacement`` (its RMS velocity is then lower)."""
        return self.realised_rms_velocity < self.rms_velocity * (1.0 - 1e-9)

    # ---- evaluation --------------------------------------------------------------------------------------
    def __call__(self, t: float) -> tuple[float, float]:
        ph = self._omega * float(t) + self.phases
        return float(self.amplitudes @ np.sin(ph)), float(self._velocity_amplitudes @ np.cos(ph))

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        flat = t.ravel()
        a = self.amplitudes[None]
        if grid_step(flat) is not None or flat.size <= self._CHUNK:
            x, v = sinusoid_sums(a, self._omega[None], self.phases[None], flat, 2)[:, 0]
        else:  # an irregular long array: the direct evaluation a chunk at a time
            x, v = np.concatenate(
                [sinusoid_sums(a, self._omega[None], self.phases[None], flat[i : i + self._CHUNK], 2)[:, 0]
                 for i in range(0, flat.size, self._CHUNK)], axis=1,
            )  # fmt: skip
        return x.reshape(t.shape), v.reshape(t.shape)

    @staticmethod
    def evaluate_rows(roads: Sequence[RoadExcitation], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x, v (m, w) of the realisations ``roads`` (m) at the times ``t`` (w,): row j is bitwise
        ``roads[j].evaluate(t)`` (the env evaluates its rows' windows this way)."""
        RoadExcitation._scale_pending(roads)
        x, v = sinusoid_sums(
            np.stack([r._amplitudes for r in roads]), np.stack([r._omega for r in roads]),
            np.stack([r.phases for r in roads]), np.asarray(t, dtype=float), 2,
        )  # fmt: skip
        return x, v

    def __repr__(self) -> str:
        return (
            f"RoadExcitation(rms_velocity={self.rms_velocity!r}, band={self.band!r}, "
            f"n_components={self.n_components!r}, peak_displacement={self.peak_displacement!r}, "
            f"horizon={self.horizon!r})"
        )


def _grid_mean_square(c: np.ndarray, omega: np.ndarray, phases: np.ndarray, n_points: int, dt: float) -> np.ndarray:
    """The mean over the grid t_k = k dt, k = 0 … n - 1 (n = ``n_points``), of (Σ_i c_i cos(ω_i t_k + φ_i))², for
    (m, K) components: (m,). Closed form: cos a cos b = ½ [cos(a - b) + cos(a + b)], and

        Σ_k cos(α k + β) = cos(β + (n - 1) α/2) sin(n α/2) / sin(α/2)     (n cos β where α = 0).

    For the pair (i, j), α = (ω_i ∓ ω_j) dt and β = φ_i ∓ φ_j: the large angles come from per-component phasors
    (P_i = e^{i(φ_i + (n - 1) ω_i dt/2)}, R_i = e^{i n ω_i dt/2}), and sin(α/2) is taken of the small angle
    itself, so close frequencies keep their accuracy."""
    P = np.exp(1j * (phases + (0.5 * (n_points - 1) * dt) * omega))
    R = np.exp(1j * ((0.5 * n_points * dt) * omega))
    i, j = np.triu_indices(c.shape[1])  # the pairs i <= j; i < j counts twice
    total = np.zeros((c.shape[0], i.size))
    for sign in (-1.0, 1.0):
        pair = np.conj if sign < 0 else (lambda z: z)  # noqa: E731
        s = np.sin((0.5 * dt) * (omega[:, i] + sign * omega[:, j]))
        zero = s == 0.0
        cos_term = (P[:, i] * pair(P[:, j])).real
        ratio = (R[:, i] * pair(R[:, j])).imag / np.where(zero, 1.0, s)
        total += np.where(zero, n_points * cos_term, ratio * cos_term)
    weight = np.where(i == j, 1.0, 2.0) * c[:, i] * c[:, j]
    return 0.5 * (weight * total).sum(axis=1) / n_points  # row by row: the same sum at any count of rows


def _continuous_peak(
    a: np.ndarray,
    omega: np.ndarray,
    phases: np.ndarray,
    horizon: float,
    top: float,
    per_period: int,
    steps: int,
    limit: np.ndarray | None = None,
) -> np.ndarray:
    """max over [0, horizon] of |Σ_i a_i sin(ω_i t + φ_i)| for (m, K) components, (m,): the maximum on a grid of
    ``per_period`` samples a period of the frequency ``top`` (Hz), refined by Newton's method on ẋ = 0 from every
    grid point that the curvature bound ½ max|ẍ| Δt² leaves as a candidate (within one step of it). With
    ``limit`` (m,), a row whose grid maximum plus that bound stays below its limit is NaN (not refined): its
    maximum is below the limit. A row's value depends on its own components only."""
    n = max(math.ceil(horizon * top * per_period - 1e-9), 1)
    grid = np.linspace(0.0, horizon, n + 1)
    dt = float(grid[1] - grid[0])
    ax = np.abs(sinusoid_sums(a, omega, phases, grid, 1)[0])
    best = ax.max(axis=1)
    accel = a * omega * omega  # |ẍ| ≤ Σ a_i ω_i²
    margin = 0.5 * accel.sum(axis=1) * dt * dt
    below = np.zeros(best.shape, dtype=bool) if limit is None else best + margin < limit
    rows, index = np.nonzero((ax >= (best - margin)[:, None]) & ~below[:, None])
    t = grid[index]
    lo, hi = np.maximum(t - dt, 0.0), np.minimum(t + dt, horizon)
    amp, om, ph0, acc = a[rows], omega[rows], phases[rows], accel[rows]
    vel = amp * om
    for _ in range(steps):
        ph = t[:, None] * om + ph0
        s = np.sin(ph)
        np.fmax.at(best, rows, np.abs((s * amp).sum(axis=1)))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip(t + (np.cos(ph) * vel).sum(axis=1) / (s * acc).sum(axis=1), lo, hi)  # t - ẋ/ẍ
    best[below] = np.nan
    return best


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


ExcitationSpec = str | Excitation | SignalLike | Callable[[Any], Any] | None


class MixedExcitation(Excitation):
    """Each realisation is one of several excitations, drawn at ``reset``: domain randomisation of the motion,
    e.g. training on the paper's sine tests and on the road at once.

    Args:
        members: excitations, each a name of :data:`EXCITATIONS` (with its defaults), a ``(name, kwargs)``
            pair or an instance; default the paper's four sine tests (0.052 / 0.131 / 0.262 / 0.524 m/s) and
            ``"road"``.
        weights: the probability of each member (normalised; default equal).

    ``reset(rng)`` draws the member from ``rng``, then resets it from the same ``rng``; between resets the
    excitation is the drawn member (:attr:`active`).
    """

    random = True

    def __init__(self, members: Sequence[Any] | None = None, weights: Sequence[float] | None = None) -> None:
        if members is None:
            members = [("sine", {"v_max": v}) for v in PAPER_MAX_VELOCITIES] + ["road"]
        built = []
        for m in members:
            if isinstance(m, tuple) and len(m) == 2 and isinstance(m[0], str) and isinstance(m[1], dict):
                built.append(make_excitation(m[0], **m[1]))
            else:
                built.append(make_excitation(m))
        if not built:
            raise ValueError("MixedExcitation: members must name at least one excitation")
        self.members = built
        if weights is None:
            weights = [1.0] * len(built)
        w = np.asarray(weights, dtype=float)
        if w.shape != (len(built),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(
                f"MixedExcitation: weights must be {len(built)} finite numbers >= 0 with a positive sum, "
                f"got {weights!r}"
            )
        self.weights = w / w.sum()
        self._index = 0

    @property
    def active(self) -> Any:
        """The member drawn at the last ``reset``."""
        return self.members[self._index]

    def reset(self, rng: np.random.Generator | int | None = None) -> None:
        rng = np.random.default_rng(rng)
        self._index = int(rng.choice(len(self.members), p=self.weights))
        reset = getattr(self.active, "reset", None)
        if reset is not None:
            reset(rng)

    def __call__(self, t: float) -> tuple[float, float]:
        return self.active(t)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.active.evaluate(t)

    @property
    def max_velocity(self) -> float:
        """Largest |ẋ| (m/s) of the active member."""
        return float(self.active.max_velocity)

    def __repr__(self) -> str:
        return f"MixedExcitation({self.members!r}, weights={self.weights.tolist()!r})"


class RowExcitations(Excitation):
    """Excitations assigned to the rows of a vector env in order: row i moves with ``members[i]`` (its own copy),
    e.g. several scenarios of an evaluation as the rows of one env. Each row draws from its own generator as
    the member alone would, so a row's episode is the one its member gives in an env of its own.

    Args:
        members: one excitation per row (names as in :data:`EXCITATIONS`, ``(name, kwargs)`` pairs or
            instances); the env's ``num_envs`` must equal their number.
    """

    random = True

    def __init__(self, members: Sequence[Any]) -> None:
        self.members = [
            make_excitation(m[0], **m[1]) if isinstance(m, tuple) and len(m) == 2 else make_excitation(m)
            for m in members
        ]
        if not self.members:
            raise ValueError("RowExcitations: members must name at least one excitation (one per row)")

    def for_rows(self, n: int) -> list[Any]:
        """The rows' excitations (copies of the members) for an env of ``n`` rows."""
        import copy

        if n != len(self.members):
            raise ValueError(
                f"RowExcitations: {len(self.members)} member(s) for an env of {n} row(s); give one per row"
            )
        return [copy.deepcopy(m) for m in self.members]

    def __call__(self, t: float) -> tuple[float, float]:
        raise TypeError("RowExcitations moves the rows of a vector env; use one of its members on its own")

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise TypeError("RowExcitations moves the rows of a vector env; use one of its members on its own")

    def __repr__(self) -> str:
        return f"RowExcitations({self.members!r})"


class ExcitationRegistry(SignalRegistry):
    """:class:`~mr_env.signals.base.SignalRegistry` for excitations: ``None`` means ``"none"`` and a
    plain function ``f(t) -> (x, v)`` is wrapped as :class:`CallableExcitation`."""

    def make(self, spec: ExcitationSpec, **kwargs: Any) -> Excitation | SignalLike:
        """An excitation from a registered name (with ``kwargs``), an instance (any object with ``reset(rng)``
        and ``evaluate(t)``), a function ``f(t) -> (x, v)``, or None (= ``"none"``)."""
        spec = "none" if spec is None else spec
        if callable(spec) and not isinstance(spec, str | SignalLike) and not kwargs:
            return CallableExcitation(spec)
        return super().make(spec, **kwargs)  # names, instances, and the errors for everything else


#: Built-in excitations. Names are accepted by :func:`make_excitation`.
EXCITATIONS = ExcitationRegistry(
    "excitation", {"none": NoExcitation, "sine": sine_excitation, "road": RoadExcitation, "mixed": MixedExcitation}
)


def make_excitation(spec: ExcitationSpec, **kwargs: Any) -> Excitation | SignalLike:
    """An excitation from a name in :data:`EXCITATIONS` (with kwargs), an instance, a function
    ``f(t) -> (x, v)``, or None (= ``"none"``)."""
    return EXCITATIONS.make(spec, **kwargs)


def register_excitation(name: str, factory: Callable[..., Excitation | SignalLike]) -> None:
    """Make ``name`` usable with :func:`make_excitation` (``factory(**kwargs)`` builds the excitation)."""
    EXCITATIONS.register(name, factory)
