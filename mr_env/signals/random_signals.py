"""Signals redrawn at every ``reset(rng)``: a random multisine and random steps and ramps (references and
disturbances for training), and the reachable reference (the plant's own response to a hidden random current)."""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Sequence

import numpy as np

from mr_env.signals.base import Signal, Triple, _check_finite, _check_range, reset_groups
from mr_env.signals.kernels import steps_breakpoints
from mr_env.signals.shapes import Multisine


class RandomMultisine(Multisine):
    """A random multisine redrawn at every ``reset(rng)`` (for training and randomized disturbances).

    ``n_components`` sines with log-uniform frequencies in ``frequency_range`` (Hz), uniform phases and
    Dirichlet-split amplitudes whose sum is uniform in ``amplitude_range``, so ``|y - offset|`` never
    exceeds ``amplitude_range[1]``. The offset is uniform in ``offset_range``.
    """

    def __init__(
        self,
        n_components: int = 3,
        frequency_range: Sequence[float] = (0.5, 10.0),
        amplitude_range: Sequence[float] = (200.0, 2000.0),
        offset_range: Sequence[float] = (0.0, 0.0),
        start_time: float = 0.0,
    ) -> None:
        if int(n_components) != n_components or n_components < 1:
            raise ValueError(f"n_components must be a positive integer, got {n_components!r}")
        self.n_components = int(n_components)
        self.frequency_range = _check_range("frequency_range (Hz)", frequency_range, positive=True)
        self.amplitude_range = _check_range("amplitude_range", amplitude_range)
        if self.amplitude_range[0] < 0:
            raise ValueError(f"amplitude_range must be non-negative, got {amplitude_range!r}")
        self.offset_range = _check_range("offset_range", offset_range)
        super().__init__(offset=self.offset_range[0], start_time=start_time)
        self.reset(np.random.default_rng(0))

    random = True

    def reset(self, rng: np.random.Generator) -> None:
        lo, hi = np.log(self.frequency_range)
        f = np.exp(rng.uniform(lo, hi, self.n_components))
        a = rng.dirichlet(np.ones(self.n_components)) * rng.uniform(*self.amplitude_range)
        # valid by construction (finite, f > 0: the ranges were checked): set without _set_components' checks,
        # a cost per row at every reset of a vector env
        self.amplitudes, self.frequencies = a, f
        self.phases = rng.uniform(0.0, 2.0 * np.pi, self.n_components)
        self.offset = float(rng.uniform(*self.offset_range))

    def _key(self) -> tuple:
        return (self.n_components, self.frequency_range, self.amplitude_range, self.offset_range)

    @staticmethod
    def reset_many(signals: Sequence[RandomMultisine], rngs: Sequence[np.random.Generator]) -> None:
        """``s.reset(rng)`` for every pair, bitwise: each generator gives the same draws in the same order (its
        uniform doubles in two calls, ``uniform(a, b)`` being ``a + (b - a) · random()``), and the arithmetic on
        them runs over all the rows of one parameter set at once, where one row at a time costs a Python call per
        operation. Shared objects or generators reset one by one, in order."""
        # (a subclass that draws otherwise resets on its own)
        groups = reset_groups(signals, rngs, lambda s, _: s._key() if type(s).reset is RandomMultisine.reset else None)
        for members in groups.values():
            first = signals[members[0]]
            n = first.n_components
            u, split, rest = np.empty((len(members), n)), np.empty((len(members), n)), np.empty((len(members), n + 2))
            ones = np.ones(n)
            for i, j in enumerate(members):  # the draws of reset, in its order
                rng = rngs[j]
                u[i] = rng.random(n)
                split[i] = rng.dirichlet(ones)
                rest[i] = rng.random(n + 2)  # the amplitude sum, the phases, the offset
            lo, hi = np.log(first.frequency_range)
            (a0, a1), (o0, o1) = first.amplitude_range, first.offset_range
            f = np.exp(lo + (hi - lo) * u)
            a = split * (a0 + (a1 - a0) * rest[:, :1])
            phases = 0.0 + (2.0 * np.pi - 0.0) * rest[:, 1 : n + 1]
            offsets = (o0 + (o1 - o0) * rest[:, n + 1]).tolist()
            for i, j in enumerate(members):
                sig = signals[j]
                sig.amplitudes, sig.frequencies, sig.phases, sig.offset = a[i], f[i], phases[i], offsets[i]


class RandomSteps(Signal):
    """Random piecewise-constant levels joined by steps or ramps, redrawn at every ``reset(rng)``.

    Levels are uniform in ``level_range``; each level holds for a time uniform in ``hold_range`` (s); the
    transition into it is a ramp (duration uniform in ``ramp_range``, s) with probability
    ``ramp_probability``, else a step. y' is the ramp slope (0 on holds and steps), y'' = 0.
    Breakpoints are drawn up to ``horizon`` s and the last level holds after it.
    """

    def __init__(
        self,
        level_range: Sequence[float] = (-2000.0, 2000.0),
        hold_range: Sequence[float] = (0.05, 0.3),
        ramp_range: Sequence[float] = (0.02, 0.2),
        ramp_probability: float = 0.5,
        horizon: float = 10.0,
        start_time: float = 0.0,
    ) -> None:
        super().__init__(0.0, start_time)
        self.level_range = _check_range("level_range", level_range)
        self.hold_range = _check_range("hold_range (s)", hold_range, positive=True)
        self.ramp_range = _check_range("ramp_range (s)", ramp_range, positive=True)
        self.ramp_probability = _check_finite("ramp_probability", ramp_probability)
        if not 0.0 <= self.ramp_probability <= 1.0:
            raise ValueError(f"ramp_probability must lie in [0, 1], got {ramp_probability!r}")
        self.horizon = _check_finite("horizon (s)", horizon, positive=True)
        self.reset(np.random.default_rng(0))

    random = True

    #: The most doubles :meth:`reset` draws in bulk (else it draws them one by one).
    _BULK = 4096
    #: Rows :meth:`reset_many` draws side by side at once.
    _ROWS = 128

    def reset(self, rng: np.random.Generator) -> None:
        # An episode's breakpoints take a data-dependent count of draws, which one by one cost a Python call each.
        # With PCG64 (a double is one 64-bit step of the generator) the bound on the count is drawn in bulk and
        # the generator is then set to where the draws one by one leave it: the same breakpoints and the same
        # generator state, bitwise (tested).
        bound = self._bound()
        bits = rng.bit_generator
        if type(bits) is not np.random.PCG64 or bound > self._BULK:
            self._draw(rng.random)
            return
        saved = bits.state
        doubles = iter(rng.random(bound).tolist())
        self._draw(doubles.__next__)
        bits.state = saved
        bits.advance(bound - operator.length_hint(doubles))

    def _key(self) -> tuple:
        return (self.level_range, self.hold_range, self.ramp_range, self.ramp_probability, self.horizon)

    @classmethod
    def reset_many(cls, steps: Sequence[RandomSteps], rngs: Sequence[np.random.Generator]) -> None:
        """``s.reset(rng)`` for every pair, bitwise: the breakpoints of all of them drawn in one pass.

        Where several share their parameters and draw from PCG64 generators, each generator's bound on the count
        of doubles is drawn in bulk (as :meth:`reset` does) and the breakpoints of all of them are made by one
        compiled loop over the rows with the same arithmetic as :meth:`_draw` (IEEE doubles: the same numbers);
        each generator is then set to where its own draws leave it. The rest (other
        generators, an object given twice) reset one by one."""
        groups = reset_groups(
            steps,
            rngs,
            lambda s, g: s._key() if type(g.bit_generator) is np.random.PCG64 and s._bound() <= cls._BULK else None,
        )
        for members in groups.values():
            if len(members) == 1:
                steps[members[0]].reset(rngs[members[0]])
                continue
            for a in range(0, len(members), cls._ROWS):  # a bounded allocation: (rows, bound) doubles per chunk
                chunk = members[a : a + cls._ROWS]
                cls._draw_many([steps[j] for j in chunk], [rngs[j] for j in chunk])

    def _bound(self) -> int:
        """The most doubles one episode's breakpoints take: each pass holds at least ``hold_range[0]``."""
        return 2 + 4 * (math.ceil(self.horizon / self.hold_range[0]) + 1)

    @staticmethod
    def _draw_many(steps: list[RandomSteps], rngs: list[np.random.Generator]) -> None:
        """:meth:`_draw` of several of one parameter set from PCG64 generators: each row's bound of doubles drawn
        in bulk, its breakpoints made from them by a compiled loop (:func:`mr_env.signals.kernels.steps_breakpoints`,
        bitwise :meth:`_draw`), its generator then set to where its own draws leave it."""
        first = steps[0]
        m, bound = len(steps), first._bound()
        saved = [rng.bit_generator.state for rng in rngs]
        doubles = np.empty((m, bound))
        for j, rng in enumerate(rngs):
            doubles[j] = rng.random(bound)
        (l0, l1), (h0, h1), (r0, r1) = first.level_range, first.hold_range, first.ramp_range
        starts, y0, slopes, durations = (np.zeros((m, bound)) for _ in range(4))
        count, used = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
        steps_breakpoints(
            doubles, l0, l1 - l0, h0, h1 - h0, r0, r1 - r0, first.ramp_probability, first.horizon,
            starts, y0, slopes, durations, count, used,
        )  # fmt: skip
        for j, (step, rng) in enumerate(zip(steps, rngs, strict=True)):
            c = count[j]
            step._starts, step._y0 = starts[j, :c].copy(), y0[j, :c].copy()
            step._slopes, step._durations = slopes[j, :c].copy(), durations[j, :c].copy()
            rng.bit_generator.state = saved[j]
            rng.bit_generator.advance(int(used[j]))

    def _draw(self, next_double: Callable[[], float]) -> None:
        """The breakpoints from the doubles ``next_double()`` gives in order, as ``Generator.uniform`` and
        ``Generator.random`` draw them (``uniform(a, b)`` is ``a + (b - a) · random()``)."""

        def uniform(bounds: tuple[float, float]) -> float:
            return bounds[0] + (bounds[1] - bounds[0]) * next_double()

        starts, y0, slopes, durations = [0.0], [uniform(self.level_range)], [0.0], [0.0]
        t = uniform(self.hold_range)
        while t < self.horizon:
            target = uniform(self.level_range)
            prev_end = y0[-1] + slopes[-1] * durations[-1]
            if next_double() < self.ramp_probability:
                d = uniform(self.ramp_range)
                starts.append(t)
                y0.append(prev_end)
                slopes.append((target - prev_end) / d)
                durations.append(d)
                t += d
            else:
                starts.append(t)
                y0.append(target)
                slopes.append(0.0)
                durations.append(0.0)
            t += uniform(self.hold_range)
        self._starts = np.array(starts)
        self._y0 = np.array(y0)
        self._slopes = np.array(slopes)
        self._durations = np.array(durations)

    def _shape(self, tau: np.ndarray) -> Triple:
        i = np.searchsorted(self._starts, tau, side="right") - 1
        dt = tau - self._starts[i]
        ramping = dt < self._durations[i]
        y = self._y0[i] + self._slopes[i] * np.minimum(dt, self._durations[i])
        dy = np.where(ramping, self._slopes[i], 0.0)
        return y, dy, np.zeros_like(tau)

    @staticmethod
    def evaluate_rows(steps: Sequence[RandomSteps], t: np.ndarray) -> Triple:
        """``(y, y', y'')`` (m, w) of the signals ``steps`` (m) at the increasing times ``t`` (w,): row j is bitwise
        ``steps[j].evaluate(t)`` (the env evaluates its rows' windows this way, and the reachable reference's hidden
        currents). One search over every row's breakpoints at once, where one row at a time costs a Python call
        each; the values are the same elementwise arithmetic."""
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or len({s.start_time for s in steps}) > 1 or np.any(t[1:] < t[:-1]):
            return tuple(np.stack(q) for q in zip(*(s.evaluate(t) for s in steps), strict=True))
        tau, active = steps[0]._shifted(t)
        shape = tuple(np.empty((len(steps), t.size)) for _ in range(3))
        for a in range(0, len(steps), RandomSteps._ROWS):  # a bounded allocation: (rows, w) per chunk
            chunk = steps[a : a + RandomSteps._ROWS]
            for out, q in zip(shape, RandomSteps._shape_rows(chunk, tau), strict=True):
                out[a : a + len(chunk)] = q
        return Signal._started(shape, active, np.array([s.offset for s in steps])[:, None])

    @staticmethod
    def _shape_rows(steps: Sequence[RandomSteps], tau: np.ndarray) -> Triple:
        """:meth:`_shape` of every signal of ``steps`` at the non-decreasing times ``tau`` (w,): (m, w) each."""
        m, w = len(steps), tau.size
        counts = np.array([s._starts.size for s in steps])
        first = np.concatenate(([0], np.cumsum(counts)[:-1]))  # each row's first breakpoint in the flat arrays
        starts, y0, slopes, durations = (
            np.concatenate([getattr(s, k) for s in steps]) for k in ("_starts", "_y0", "_slopes", "_durations")
        )
        # starts[c] <= tau[k] exactly where k >= searchsorted(tau, starts[c], "left"): the count of a row's
        # breakpoints at or before each sample (searchsorted(starts, tau, "right") row by row) is a cumulative sum
        at = np.searchsorted(tau, starts, side="left") + (w + 1) * np.repeat(np.arange(m), counts)
        seen = np.cumsum(np.bincount(at, minlength=m * (w + 1)).reshape(m, w + 1)[:, :w], axis=1)
        i = np.where(seen > 0, seen - 1, counts[:, None] - 1) + first[:, None]  # (index -1: the row's last, as alone)
        dt = tau - starts[i]
        ramping = dt < durations[i]
        y = y0[i] + slopes[i] * np.minimum(dt, durations[i])
        dy = np.where(ramping, slopes[i], 0.0)
        return y, dy, np.zeros_like(dt)


class ReachableReference:
    """A reference force reachable by construction: the plant's own response to a hidden random current.

    At every reset a random current profile is drawn (levels uniform in ``level_range`` × I_max, held for
    ``hold_range`` s, joined by steps or ramps, see :class:`RandomSteps`); the env then simulates *its own
    plant* (same piston motion, δ and plant variation) under that current and uses the force as F*. A
    perfect controller could track it exactly, so the tracking error measures the controller alone.
    F*' and F*'' are the response's numerical derivatives (central differences).

    Only usable inside the env (``reference="reachable"``), which owns the plant; ``evaluate`` raises.

    Args:
        level_range: current levels as fractions of I_max, within [0, 1].
        hold_range, ramp_range: durations in s; ramp_probability in [0, 1]; horizon in s.
    """

    random = True
    needs_plant = True

    def __init__(
        self,
        level_range: Sequence[float] = (0.0, 1.0),
        hold_range: Sequence[float] = (0.05, 0.3),
        ramp_range: Sequence[float] = (0.01, 0.1),
        ramp_probability: float = 0.5,
        horizon: float = 10.0,
    ) -> None:
        lo, hi = _check_range("level_range (fraction of I_max)", level_range)
        if lo < 0.0 or hi > 1.0:
            raise ValueError(f"level_range must lie within [0, 1] (fractions of I_max), got {level_range!r}")
        self.profile = RandomSteps((lo, hi), hold_range, ramp_range, ramp_probability, horizon)

    def reset(self, rng: np.random.Generator) -> None:
        self.profile.reset(rng)

    @staticmethod
    def reset_many(refs: Sequence[ReachableReference], rngs: Sequence[np.random.Generator]) -> None:
        """``r.reset(rng)`` for every pair (:meth:`RandomSteps.reset_many`, bitwise)."""
        RandomSteps.reset_many([r.profile for r in refs], rngs)

    def current(self, t: np.ndarray, current_max: float) -> np.ndarray:
        """The hidden current profile (A) at times ``t`` (s)."""
        return np.clip(self.profile.evaluate(t)[0], 0.0, 1.0) * current_max

    @staticmethod
    def current_rows(refs: Sequence[ReachableReference], t: np.ndarray, current_max: float) -> np.ndarray:
        """The hidden currents (A) of ``refs`` (m) at the times ``t`` (w,): (m, w), row j bitwise
        ``refs[j].current(t, current_max)`` (:meth:`RandomSteps.evaluate_rows`)."""
        return np.clip(RandomSteps.evaluate_rows([r.profile for r in refs], t)[0], 0.0, 1.0) * current_max

    def evaluate(self, t: np.ndarray | float) -> Triple:
        raise TypeError(
            "ReachableReference is the plant's own response and needs the env's plant; use it as "
            "reference='reachable' (or pass the instance) in MRDamperForceTracking-v1"
        )

    def __repr__(self) -> str:
        p = self.profile
        return f"ReachableReference(level_range={p.level_range}, hold_range={p.hold_range}, ramp_range={p.ramp_range})"
