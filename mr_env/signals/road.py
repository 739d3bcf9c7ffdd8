"""The road-like piston motion (:class:`RoadExcitation`): a random band-limited sum of sinusoids on an ISO 8608-like
spectrum, scaled to an RMS velocity and kept within the stroke, with the closed-form grid mean square and the peak
search that scaling needs."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from mr_env.signals.base import reset_groups
from mr_env.signals.excitation import Excitation, check_stroke
from mr_env.signals.sinusoids import ROW_CHUNK, grid_step, sinusoid_sums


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

    @staticmethod
    def reset_many(roads: Sequence[RoadExcitation], rngs: Sequence[np.random.Generator]) -> None:
        """``r.reset(rng)`` for every pair, bitwise: each generator's jitters and phases in one draw of as many
        doubles (``uniform(a, b)`` is ``a + (b - a) · random()``), the arithmetic on them over all the rows of one
        configuration at once, where one row at a time costs a Python call per operation. Shared objects or
        generators, or a subclass that draws otherwise, reset one by one, in order."""

        def key(road: RoadExcitation, rng: Any) -> tuple | None:
            ours = type(road).reset is RoadExcitation.reset and isinstance(rng, np.random.Generator)
            return (road.n_components, road.band) if ours else None

        groups = reset_groups(roads, rngs, key)
        for (n, band), members in groups.items():
            u = np.empty((len(members), 2 * n))
            for i, j in enumerate(members):  # the draws of reset: n jitters, then n phases
                u[i] = rngs[j].random(2 * n)
            lo, hi = np.log(band)
            width = (hi - lo) / n
            frequencies = np.exp(lo + width * (np.arange(n) + 0.5 + (-0.25 + (0.25 - -0.25) * u[:, :n])))
            phases = 0.0 + (2.0 * math.pi - 0.0) * u[:, n:]
            omega, shape = 2.0 * math.pi * frequencies, frequencies**-0.5
            for i, j in enumerate(members):
                road = roads[j]
                road.frequencies, road.phases, road._omega, road._shape = frequencies[i], phases[i], omega[i], shape[i]
                road._amplitudes, road._max_velocity = None, None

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


#: The screen of :func:`_continuous_peak` leaves a row as a candidate within this fraction of its Σ|a_i| of its limit:
#: far above the screen's error (a few units in the last place of Σ|a_i|), far below the curvature margin (about 1 %).
SCREEN_RTOL = 1e-9


def _continuous_peak(
    a: np.ndarray,
    omega: np.ndarray,
    phases: np.ndarray,
    horizon: float,
    top: float,
    per_period: int,
    steps: int,
    limit: np.ndarray | None = None,
    screen: bool = True,
) -> np.ndarray:
    """max over [0, horizon] of |Σ_i a_i sin(ω_i t + φ_i)| for (m, K) components, (m,): the maximum on a grid of
    ``per_period`` samples a period of the frequency ``top`` (Hz), refined by Newton's method on ẋ = 0 from every
    grid point that the curvature bound ½ max|ẍ| Δt² leaves as a candidate (within one step of it). With
    ``limit`` (m,), a row whose grid maximum plus that bound stays below its limit is NaN (not refined): its
    maximum is below the limit. A row's value depends on its own components only.

    With ``limit``, a screen comes first: the grid's maximum to a few units in the last place
    (``sinusoid_sums(..., exact_starts=False)``, a fifth of the sines and cosines), and a row below its limit by
    more than :data:`SCREEN_RTOL` of its Σ|a_i| is NaN without the exact numbers; the others get this very
    computation, so every row's value is the one it has without the screen, bitwise."""
    n = max(math.ceil(horizon * top * per_period - 1e-9), 1)
    grid = np.linspace(0.0, horizon, n + 1)
    dt = float(grid[1] - grid[0])
    accel = a * omega * omega  # |ẍ| ≤ Σ a_i ω_i²
    margin = 0.5 * accel.sum(axis=1) * dt * dt
    if limit is not None and screen:
        rough = np.abs(sinusoid_sums(a, omega, phases, grid, 1, exact_starts=False)[0]).max(axis=1)
        sure = rough + SCREEN_RTOL * np.abs(a).sum(axis=1) + margin < limit
        if sure.any():
            out = np.full(a.shape[0], np.nan)
            keep = ~sure
            if keep.any():
                out[keep] = _continuous_peak(
                    a[keep], omega[keep], phases[keep], horizon, top, per_period, steps, limit[keep], screen=False
                )
            return out
    ax = np.abs(sinusoid_sums(a, omega, phases, grid, 1)[0])
    best = ax.max(axis=1)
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
