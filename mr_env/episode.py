"""Per-episode signals of a batch of envs: reference (raw and feasible), δ, piston motion, plant scales.

Everything an episode needs that does not depend on the controller is drawn at reset from the row's
generator; its series are then evaluated a *window* at a time on the time grid, ahead of the steps
(:meth:`EpisodeSignals.advance`), so a reset costs the first window, not the whole episode, and a step only
indexes arrays. The windows give bitwise the numbers of one evaluation over the whole grid (window starts
are multiples of :data:`WINDOW_ALIGN` samples, where a BLAS product's blocking is the whole grid's; the
recurrences — the plant's memory, the coil lag, G(s) — carry their states from window to window; the
central differences of the band and the reachable reference look :data:`LOOKAHEAD` samples ahead). Reading
a series from outside (``episode.reference``, ``episode.infeasible``, …) first evaluates the rest of the
episode, so those arrays always hold the whole episode. A plant whose band is an offline response that
cannot be split (``"rig"``, the Elman model) evaluates its episodes in one window at reset.

The single env (a batch of one) and the vector env (a batch of ``num_envs``) share this code, which is
what makes row ``i`` of a vector env seeded ``s + i`` identical to a single env seeded ``s + i``: each row
draws from its own generator in the same order —

    reference.reset(rng), disturbance.reset(rng), excitation.reset(rng), plant variation, load-cell noise,
    the plant's parameter factors (a plant with ``n_param_factors`` > 0: ``plant="rig"`` with a perturbation).

A plant that sets ``n_param_factors`` > 0 and offers ``draw_param_factors(rng)`` gets its factors drawn per
row and episode, appended to the plant scales (``(n, 2 + n_param_factors)``) that both its ``reset`` and its
``response`` (the band, reachable references) receive: the band is the band of the plant actually stepped.

Feasible references
-------------------
A semi-active damper only dissipates: at each instant the force it can produce lies between its response
at 0 A and at I_max for the present piston motion (and δ, and the episode's plant variation). With a plant
that offers ``response`` (``"hammerstein"``, ``"rig"``) the env computes that band from the plant itself and
projects the raw reference onto it: ``F*_f = clip(F*, band_low, band_high)``; where the reference is
clipped, F*' and F*'' are the band edge's (central differences). The reward and the metrics use F*_f.
``reference="reachable"`` is feasible by construction (the plant's response to a hidden current) and is
not projected.

The plant's memory and shared series
------------------------------------
The gated Hammerstein plant's memory (its hysteresis units) does not depend on the current: it is run over
the episode here, a window ahead of the steps, with the band that needs it anyway (two constant-current
outputs and two G(s) states per row), and kept as the coefficients of w = a0 + a1 c + a2 c² (:data:`MEMORY`),
so a step is the coil lag, a quadratic and G(s) (bitwise the full model's step). A series
a deterministic component gives (the paper's sine reference, δ or motion), and a band from deterministic
motion and δ, is the same for every row and episode: it is stored once, exposed as a read-only broadcast
view (:attr:`EpisodeSignals.shared_series`) and computed at the first reset only.
"""

from __future__ import annotations

import copy
import os
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from mr_env.plants.variation import PlantVariation
from mr_env.signals.excitation import check_motion

#: rows of the per-episode arrays, all shaped (n, T + 1)
SERIES = (
    "reference_raw",
    "reference",
    "reference_rate",
    "reference_acc",
    "band_low",
    "band_high",
    "delta",
    "x",
    "v",
    "noise",
)


#: The plant's memory along the episode (gated Hammerstein plant, :meth:`HammersteinPlant.memory`): the
#: coefficients of w = a0 + a1 c + a2 c² for each step, (n, T + 1) each (the last sample unused).
MEMORY = ("a0", "a1", "a2")

#: Bytes per sample and row of an episode (the SERIES and MEMORY arrays, the hidden current, the band's
#: offline responses with their motion and δ copies): a bound for the check below.
_BYTES_PER_SAMPLE_ROW = 8 * (len(SERIES) + len(MEMORY) + 16)


def machine_memory() -> int | None:
    """Physical memory of this machine in bytes (None where the OS does not say)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def check_episode_memory(n_samples: int, n_rows: int, what: str = "") -> None:
    """``ValueError`` if an episode of ``n_samples`` samples and ``n_rows`` rows needs more memory than the
    machine has, naming the size needed (checked before anything is allocated)."""
    need = float(n_samples) * float(n_rows) * _BYTES_PER_SAMPLE_ROW
    have = machine_memory()
    if have is not None and need > have:
        raise ValueError(
            f"{what}the episode arrays would need about {need / 2**30:.3g} GiB ({n_rows} row(s) × {n_samples} "
            f"samples × {_BYTES_PER_SAMPLE_ROW} B) but this machine has {have / 2**30:.3g} GiB: shorten duration, "
            "raise ts or use fewer envs"
        )


_WARNED_RANGES: set[tuple] = set()


def warn_motion_range(plant: Any, v: np.ndarray) -> None:
    """Warn once per (model, range) when the piston velocity leaves the range the plant's model was
    identified on (``plant.velocity_range``, m/s; plants without one are not checked)."""
    limit = getattr(plant, "velocity_range", None)
    if limit is None or not v.size:
        return
    peak = float(np.max(np.abs(v)))
    if peak <= 1.05 * limit:
        return
    key = (getattr(plant, "model_name", type(plant).__name__), round(limit, 4))
    if key in _WARNED_RANGES:
        return
    _WARNED_RANGES.add(key)
    warnings.warn(
        f"the piston velocity reaches {peak:.3g} m/s, outside the 0-{limit:.3g} m/s range the plant's model "
        f"{key[0]} was identified on: its forces there are an extrapolation (warned once)",
        RuntimeWarning,
        stacklevel=3,
    )


#: Raw samples a reset evaluates per row (its first window), and the most a later window evaluates: windows
#: grow from the first to the largest (an episode of 15 000 samples takes 10).
WINDOW_FIRST = 64
WINDOW_MAX = 4096
#: Window starts are multiples of this (samples): the road's sum of sines is a BLAS product whose rounding
#: depends on a sample's place in the kernel's blocks, which aligned starts keep the whole grid's.
WINDOW_ALIGN = 64
#: Samples the evaluated series run ahead of the final ones: the central differences of the band and the
#: reachable reference (F*'' at t_k needs F* at t_{k+2}).
LOOKAHEAD = 2


def reset_components(components: Sequence[Any], rngs: Sequence[np.random.Generator]) -> None:
    """``c.reset(rng)`` for every pair, in order; components of one type with a ``reset_many(components, rngs)``
    (the same numbers and generator states, in one pass: :meth:`mr_env.signals.random_signals.RandomSteps.reset_many`)
    are reset together."""
    if len({id(g) for g in rngs}) < len(rngs) or len({id(c) for c in components}) < len(components):
        for c, rng in zip(components, rngs, strict=True):  # shared objects: the order of the draws matters
            c.reset(rng)
        return
    kinds: dict[type, list[int]] = {}
    for j, c in enumerate(components):
        kinds.setdefault(type(c), []).append(j)
    for kind, members in kinds.items():
        many = getattr(kind, "reset_many", None)
        if many is not None and len(members) > 1:
            many([components[j] for j in members], [rngs[j] for j in members])
        else:
            for j in members:
                components[j].reset(rngs[j])


def _central(f: np.ndarray, a: int, b: int, ts: float, T: int, off: int = 0) -> np.ndarray:
    """Central differences of ``f`` along its last axis at the samples a … b - 1 of a grid of T + 1 samples
    ``ts`` apart, one-sided at the grid's ends: ``np.gradient``'s numbers, bitwise. ``f[..., j - off]``
    holds sample j for j in [a - 1, b] ∩ [0, T]. Computed time-major (the episode's series are (n, T + 1)
    views of time-major arrays: time first is the contiguous order) and returned as a view, time last."""
    f = np.moveaxis(f, -1, 0)
    out = np.empty((b - a, *f.shape[1:]))
    i0, i1 = max(a, 1), min(b, T)
    if i1 > i0:
        np.subtract(f[i0 + 1 - off : i1 + 1 - off], f[i0 - 1 - off : i1 - 1 - off], out=out[i0 - a : i1 - a])
        out[i0 - a : i1 - a] /= 2.0 * ts
    if a == 0:
        out[0] = (f[1 - off] - f[-off]) / ts
    if b == T + 1:
        out[-1] = (f[T - off] - f[T - 1 - off]) / ts
    return np.moveaxis(out, 0, -1)


def _rates(f: np.ndarray, a: int, b: int, ts: float, T: int, off: int) -> tuple[np.ndarray, np.ndarray]:
    """First and second central differences (:func:`_central`, twice) at samples a … b - 1 from ``f`` holding
    the samples [a - 2, b + 2) ∩ [0, T] (``f[..., j - off]`` is sample j)."""
    a1, b1 = max(a - 1, 0), min(b + 1, T + 1)
    d1 = _central(f, a1, b1, ts, T, off)
    return d1[..., a - a1 : b - a1], _central(d1, a, b, ts, T, a1)


def _completing(name: str) -> property:
    def get(self: EpisodeSignals) -> np.ndarray:
        if name not in self.views:
            raise AttributeError(f"this episode has no series {name!r} (series: {', '.join(self.views)})")
        self.complete()
        return self.views[name]

    return property(get, doc=f"The series {name!r} of the whole episode, (n, T + 1) (evaluates what is left).")


class EpisodeSignals:
    """The episode signals of ``n`` rows on the grid ``t`` (s): arrays ``(n, T + 1)`` named in :data:`SERIES`
    (N, N/s, N/s², m, m/s), plus ``scales`` (n, 2) and ``infeasible`` (n,), the fraction of samples where
    the raw reference lay outside the band.

    The series are evaluated a window at a time (see the module docstring): :attr:`views` holds them as
    they are, valid for row r on the samples ``[0, valid[r])``; :meth:`advance` evaluates the next windows
    of the rows whose steps need them; the attributes named after the series (``reference``, ``x``, …,
    ``infeasible``, ``hidden_current``) evaluate the rest of the episode first.

    Args:
        t: the time grid (T + 1,), s.
        reference, disturbance, excitation: components (deep-copied per row unless ``random`` is False).
        variation: the plant variation drawn per episode.
        plant: the batched plant (its ``response`` bounds the feasible force, if it has one).
        current_max: I_max (A) for a current-driven plant, else None.
        force_noise_std: load-cell noise (N); drawn up front per episode.
        feasible: project the reference onto the band (when the plant can compute it).
        n: number of rows.
    """

    def __init__(
        self,
        t: np.ndarray,
        reference: Any,
        disturbance: Any,
        excitation: Any,
        variation: PlantVariation,
        plant: Any,
        current_max: float | None,
        force_noise_std: float,
        feasible: bool,
        n: int,
    ) -> None:
        self.t = t
        self.ts = float(t[1] - t[0]) if t.size > 1 else 1.0
        self.n = n
        self.plant = plant
        self.current_max = current_max
        self.variation = variation
        self.force_noise_std = force_noise_std
        self.has_band = hasattr(plant, "response") and current_max is not None
        self.reachable = bool(getattr(reference, "needs_plant", False))
        if self.reachable and not self.has_band:
            raise ValueError(
                "reference='reachable' needs a current-driven plant with an offline response "
                "('hammerstein' or 'rig'); this plant has none"
            )
        self.feasible = bool(feasible) and self.has_band and not self.reachable
        #: the plant's memory is run ahead of the steps: a step reads a0, a1, a2
        self.has_memory = self.has_band and bool(getattr(plant, "has_memory", False))
        #: series evaluated a window at a time (else an episode is one window: an offline response from rest)
        self.windowed = not self.has_band or self.has_memory
        if self.has_band:  # the band's filters (G(s), the coil lag): import them here, not at the first reset
            import scipy.signal  # noqa: F401
        check_episode_memory(t.size, n)
        self.components = [self._per_row(c) for c in (reference, disturbance, excitation)]
        self._shared: dict[int, tuple[np.ndarray, ...]] = {}
        fixed = [not getattr(c, "random", True) for c in (reference, disturbance, excitation)]
        ref_fixed, delta_fixed, motion_fixed = fixed[0] and not self.reachable, fixed[1], fixed[2]
        #: plant parameter factors drawn per row and episode (``plant.draw_param_factors``), (n, n_factors)
        self.n_factors = int(getattr(plant, "n_param_factors", 0) or 0)
        self.param_factors = np.ones((n, self.n_factors))
        #: the band is the same for every row and episode: deterministic motion and δ, no random variation
        self.band_shared = (
            self.has_band
            and motion_fixed
            and delta_fixed
            and not variation.is_random
            and not self.n_factors
            and not self.reachable
        )
        shared = set() if force_noise_std else {"noise"}
        if motion_fixed:
            shared |= {"x", "v", *MEMORY}
        if delta_fixed:
            shared.add("delta")
        if ref_fixed:
            shared.add("reference_raw")
        if self.band_shared or not self.has_band:
            shared |= {"band_low", "band_high"}
        if ref_fixed and (self.band_shared or not self.feasible):
            shared |= {"reference", "reference_rate", "reference_acc"}
        #: series the same for every row and every episode: one row, exposed as a read-only broadcast view
        #: (computed once; a reset does not copy it to every row)
        self.shared_series = frozenset(shared)
        names = SERIES + (MEMORY if self.has_memory else ())
        #: the series a window evaluates per row (the rest are shared, or drawn whole at reset: the noise)
        self.per_row = tuple(k for k in names if k not in shared and k != "noise")
        self._base: dict[str, np.ndarray] = {}
        #: the series as (n, T + 1) views, valid for row r on [0, valid[r]) (see the class docstring)
        self.views: dict[str, np.ndarray] = {}
        for name in names:
            # Stored time-major, exposed as (n, T + 1) views: a vector-env step reads one contiguous row
            # of n values per signal instead of n values a whole episode apart (cache misses).
            base = np.zeros((t.size, 1 if name in shared else n))
            self._base[name] = base
            self.views[name] = np.broadcast_to(base.T, (n, t.size)) if name in shared else base.T
        if self.reachable:
            self._base["hidden_current"] = np.zeros((t.size - 1, n))
            self.views["hidden_current"] = self._base["hidden_current"].T
        self._shared_done = False  # the shared series have been computed
        self._fixed_infeasible = 0.0
        self.scales = np.ones((n, 2))
        #: per row: samples [0, valid) final, [0, raw) evaluated, and the raw reference's samples outside the
        #: band among the final ones
        self.valid = np.zeros(n, dtype=int)
        #: per row: the row whose episode it is (itself, or the source of a replica: :meth:`draw`)
        self.source = np.arange(n)
        self._raw = np.zeros(n, dtype=int)
        self._outside = np.zeros(n, dtype=int)
        #: the fraction of the final samples where the raw reference lay outside the band (the episode's
        #: once it is evaluated to its end: :attr:`infeasible`)
        self.infeasible_so_far = np.zeros(n)
        # states carried from window to window: the memory's units, the hidden current's coil lag, and G(s)
        # under 0 A, I_max and the hidden current
        run_memory = self.has_memory and "a0" not in shared
        self._memory_state = np.zeros((n, int(plant.memory_size))) if run_memory else None
        self._lag = np.zeros((1, n))
        self._block = np.zeros((3, 2, n))

    # ---- storage --------------------------------------------------------------------------------------
    def _put(self, name: str, sel: Any, value: Any, start: int, stop: int) -> None:
        """Write ``value`` — (m, w), or one (w,) row (or a scalar) for every row — into the series ``name``
        for the rows ``sel`` (a slice or int indices), samples [start, stop); a shared series keeps its one
        row."""
        base = self._base[name]
        v = np.asarray(value)
        if name in self.shared_series:
            base[start:stop, 0] = v if v.ndim < 2 else v[0]
        else:
            base[start:stop, sel] = v.T if v.ndim == 2 else (v[:, None] if v.ndim == 1 else v)

    def _get(self, name: str, sel: Any, start: int, stop: int) -> np.ndarray:
        """The series ``name`` for the rows ``sel``, samples [start, stop): its one row (w,) if shared, else
        (m, w) (a view for a slice of rows, a copy for int indices)."""
        base = self._base[name]
        return base[start:stop, 0] if name in self.shared_series else base[start:stop, sel].T

    def _per_row(self, component: Any) -> list[Any]:
        if hasattr(component, "for_rows"):  # one component per row (RowExcitations)
            return component.for_rows(self.n)
        if getattr(component, "random", True):
            return [component] + [copy.deepcopy(component) for _ in range(self.n - 1)]
        return [component] * self.n

    def _evaluate(self, component: Any, what: str, start: int = 0, stop: int | None = None) -> tuple[np.ndarray, ...]:
        """Evaluate a component on the grid's samples [start, stop) (on the whole grid once for a deterministic
        shared one) and check the result."""
        key = id(component)
        deterministic = not getattr(component, "random", True)
        if deterministic:
            if key not in self._shared:
                self._shared[key] = self._evaluate_checked(component, what, self.t)
            return tuple(a[start:stop] for a in self._shared[key])
        return self._evaluate_checked(component, what, self.t[start:stop])

    @staticmethod
    def _evaluate_checked(component: Any, what: str, t: np.ndarray) -> tuple[np.ndarray, ...]:
        out = tuple(np.asarray(a, dtype=float) for a in component.evaluate(t))
        EpisodeSignals._check(out, t.shape, what, repr(component))
        return out

    @staticmethod
    def _check(out: Sequence[np.ndarray], shape: tuple[int, ...], what: str, source: str) -> None:
        """``ValueError`` unless every output of a component is finite and shaped ``shape`` (and a motion is
        within the stroke)."""
        for i, arr in enumerate(out):
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"{what} signal (output {i}) must give finite values shaped like t {shape}; "
                    f"got shape {arr.shape}{' with NaN/inf' if arr.shape == shape else ''}"
                )
        if what == "excitation":
            check_motion(out[0], out[1], f"excitation {source}")

    def _window_of(self, comps: list[Any], rows: np.ndarray, what: str, start: int, stop: int) -> list[np.ndarray]:
        """The component outputs for ``rows`` on the samples [start, stop): (m, w) arrays, or (w,) for a shared
        deterministic one."""
        if comps[0] is comps[-1] and not getattr(comps[0], "random", True):  # one deterministic component for all
            return list(self._evaluate(comps[0], what, start, stop))
        kind = type(comps[rows[0]])
        batched = getattr(kind, "evaluate_rows", None)
        if batched is not None and getattr(kind, "random", True) and all(type(comps[r]) is kind for r in rows):
            # the rows' components of one class evaluated together (bitwise each row's own evaluate)
            t = self.t[start:stop]
            out = [np.asarray(a, dtype=float) for a in batched([comps[r] for r in rows], t)]
            self._check(out, (rows.size, t.size), what, f"{kind.__name__} rows")
            return out
        outs = [self._evaluate(comps[r], what, start, stop) for r in rows]
        return [np.stack([o[i] for o in outs]) for i in range(len(outs[0]))]

    # ---- episodes -------------------------------------------------------------------------------------
    def draw(self, rows: np.ndarray, rngs: list[np.random.Generator], sources: Any = None) -> None:
        """Draw new episodes for ``rows`` (int indices), row ``r`` from ``rngs[r]``, and evaluate their first
        window.

        ``sources`` (n,) ints, optional: row r's episode is row ``sources[r]``'s (a replica: several
        controllers on one episode, e.g. ``mrdamper evaluate``). A source is its own source and is drawn in the
        same call; a replica draws nothing (its generator is not used) and its series are copies of its
        source's, window by window."""
        rows = np.asarray(rows, dtype=int)
        self._set_sources(rows, sources)
        own = rows[self.source[rows] == rows]
        self._draw_own(own, rngs)
        replicas = rows[self.source[rows] != rows]
        if replicas.size:
            src = self.source[replicas]
            self.scales[replicas] = self.scales[src]
            self.param_factors[replicas] = self.param_factors[src]
            self._copy_to_replicas(replicas, 0, int(self._raw[src].max()))  # the first window (later: by _fill)
            noise = self._base["noise"]
            if noise.shape[1] == self.n:  # drawn whole at reset
                noise[:, replicas] = noise[:, src]

    def _set_sources(self, rows: np.ndarray, sources: Any) -> None:
        """Check and record the rows' sources (their own row where ``sources`` is None)."""
        # a row outside ``rows`` whose episode is one of theirs would lose it
        keep = np.setdiff1d(np.arange(self.n), rows)
        orphans = keep[np.isin(self.source[keep], rows)]
        if orphans.size:
            raise ValueError(
                f"rows {orphans.tolist()} share the episodes of rows being reset ({self.source[orphans].tolist()}); "
                "reset them together"
            )
        if sources is None:
            self.source[rows] = rows
            return
        src = np.asarray(sources)
        if src.shape != (self.n,) or not np.issubdtype(src.dtype, np.integer) or src.min() < 0 or src.max() >= self.n:
            raise ValueError(f"episode sources must be {self.n} row indices in [0, {self.n}), got {sources!r}")
        src = src.astype(int)
        bad = rows[~np.isin(src[rows], rows) | (src[src[rows]] != src[rows])]
        if bad.size:
            raise ValueError(
                f"episode sources: rows {bad.tolist()} name a source that is not reset with them or is itself a "
                "replica (a source must be its own source)"
            )
        self.source[rows] = src[rows]

    def _copy_to_replicas(self, replicas: np.ndarray, start: int, stop: int) -> None:
        """The samples [start, stop) of every per-row series, and the rows' progress, from the replicas' sources."""
        src = self.source[replicas]
        for name in (*self.per_row, "hidden_current"):
            base = self._base.get(name)
            if base is not None and base.shape[1] == self.n:
                base[start:stop, replicas] = base[start:stop, src]
        for a in (self.valid, self._raw, self._outside, self.infeasible_so_far):
            a[replicas] = a[src]

    def _draw_own(self, rows: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """:meth:`draw` for the rows that are their own sources."""
        if not rows.size:
            return
        sel = self._selector(rows)
        refs, dists, excs = self.components
        noise = np.zeros((rows.size, self.t.size)) if self.force_noise_std else None
        # every row draws from its own generator: the reference, δ and excitation in that order, then the rest
        for comps in (refs, dists, excs):
            reset_components([comps[r] for r in rows], [rngs[r] for r in rows])
        for j, r in enumerate(rows):
            rng = rngs[r]
            if self.variation.is_random or not self.variation.is_identity:
                self.scales[r] = self.variation.draw(rng)
            if noise is not None:
                noise[j] = self.force_noise_std * rng.standard_normal(self.t.size)
            if self.n_factors:
                self.param_factors[r] = self.plant.draw_param_factors(rng)
        if noise is not None:
            self._put("noise", sel, noise, 0, self.t.size)
        self._fill_shared()
        self._outside[rows] = 0
        if not self.per_row:  # every series is shared (or the noise, drawn whole)
            self.valid[rows] = self._raw[rows] = self.t.size
            self.infeasible_so_far[rows] = self._fixed_infeasible
            return
        self.valid[rows] = self._raw[rows] = 0
        self.infeasible_so_far[rows] = 0.0
        if self._memory_state is not None:
            self._memory_state[rows] = 0.0
        self._lag[:, rows] = 0.0
        self._block[:, :, rows] = 0.0
        self._generate(rows, sel, 0, self._window_end(0))

    def _selector(self, rows: np.ndarray) -> Any:
        """Every row as a slice (keeps the time-major layout, where fancy indexing would copy), else ``rows``."""
        return slice(None) if rows.size == self.n and np.array_equal(rows, np.arange(self.n)) else rows

    def _window_end(self, start: int) -> int:
        """The end of the window of raw samples that starts at ``start``."""
        if not self.windowed:
            return self.t.size
        return min(start + min(max(WINDOW_FIRST, start), WINDOW_MAX), self.t.size)

    def advance(self, k: np.ndarray, ahead: int = 0) -> None:
        """Evaluate the windows the rows at steps ``k`` (n,) need for their next step: every row r valid on at
        least the samples [0, k[r] + 2 + ahead) (or the whole episode); ``ahead`` for an observation that
        previews samples ahead."""
        self._fill(np.minimum(np.asarray(k) + (LOOKAHEAD + ahead), self.t.size), self._window_end)

    def complete(self) -> None:
        """Evaluate every row's episode to its end."""
        self._fill(np.full(self.n, self.t.size), lambda start: self.t.size)

    def _fill(self, need: np.ndarray, end: Any) -> None:
        """Evaluate windows (the one from raw sample s ends at ``end(s)``) until row r is valid on [0, need[r])."""
        source = self.source
        replicas = np.flatnonzero(source != np.arange(self.n))
        if replicas.size:  # replicas are copies: their sources evaluate what they need
            need = np.array(need)
            np.maximum.at(need, source[replicas], need[replicas])
            need[replicas] = 0
        todo = self.valid < need
        while todo.any():
            for start in np.unique(self._raw[todo]):
                rows = np.flatnonzero(todo & (self._raw == start))
                self._generate(rows, self._selector(rows), int(start), end(int(start)))
                if replicas.size:
                    copies = replicas[np.isin(source[replicas], rows)]
                    if copies.size:
                        self._copy_to_replicas(copies, max(int(start) - 2 * LOOKAHEAD, 0), end(int(start)))
            todo = self.valid < need

    def _generate(self, rows: np.ndarray, sel: Any, ra: int, r: int) -> None:
        """Evaluate the rows ``rows`` (``sel`` indexes them) on the raw samples [ra, r); their final samples
        go from [0, ra - 2) to [0, r - 2) ([0, T + 1) at the end)."""
        T = self.t.size - 1
        a = 0 if ra == 0 else ra - LOOKAHEAD
        b = T + 1 if r == T + 1 else r - LOOKAHEAD
        refs, dists, excs = self.components
        shared = self.shared_series
        if not self.reachable and "reference" not in shared:
            y = self._window_of(refs, rows, "reference", ra, r)
            for name, value in zip(("reference_raw", "reference_rate", "reference_acc"), y, strict=True):
                self._put(name, sel, value, ra, r)
            self._put("reference", sel, y[0], ra, r)
        if "delta" not in shared:
            self._put("delta", sel, self._window_of(dists, rows, "disturbance", ra, r)[0], ra, r)
        if "x" not in shared:
            x, v = self._window_of(excs, rows, "excitation", ra, r)[:2]
            self._put("x", sel, x, ra, r)
            self._put("v", sel, v, ra, r)
            warn_motion_range(self.plant, v)
        if self.has_band:
            if ra == 0:  # the plant at rest at t_0
                for name in ("band_low", "band_high") + (("reference_raw", "reference") if self.reachable else ()):
                    self._put(name, sel, 0.0, 0, 1)
            ka, kb = max(ra - 1, 0), r - 1  # the samples k whose forces F_{k+1} this window gives
            if kb > ka:
                force = self._forces(rows, sel, ka, kb)
                if "band_low" not in shared:
                    self._put("band_low", sel, np.minimum(force[0], force[1]), ka + 1, r)
                    self._put("band_high", sel, np.maximum(force[0], force[1]), ka + 1, r)
                if self.reachable:
                    for name in ("reference_raw", "reference"):
                        self._put(name, sel, force[2], ka + 1, r)
            outside = self._finish(sel, a, b, project="reference" not in shared)
            self._outside[rows] += outside
            self.infeasible_so_far[rows] = self._outside[rows] / b
        self.valid[rows] = b
        self._raw[rows] = r

    def _forces(self, rows: np.ndarray, sel: Any, ka: int, kb: int) -> list[np.ndarray]:
        """The plant's forces F_{k+1} (m, kb - ka) for the samples k in [ka, kb) of the rows ``rows`` under 0 A,
        I_max (and the hidden current), from the states the previous window left (from rest at ka = 0)."""
        m = rows.size
        w = kb - ka
        currents: list[Any] = [0.0, self.current_max]
        if self.reachable:
            refs = self.components[0]
            kind = type(refs[rows[0]])
            if hasattr(kind, "current_rows") and all(type(refs[r]) is kind for r in rows):
                hidden = kind.current_rows([refs[r] for r in rows], self.t[ka:kb], self.current_max)
                hidden = np.ascontiguousarray(hidden.T)
            else:
                hidden = np.stack([refs[r].current(self.t[ka:kb], self.current_max) for r in rows], axis=1)
            self._base["hidden_current"][ka:kb, sel] = hidden
            currents.append(hidden)
        # time-major (w, m); a shared series' one row serves every column
        delta = self._get("delta", sel, ka, kb)
        delta = np.broadcast_to(delta[:, None] if delta.ndim == 1 else delta.T, (w, m))
        plant_scales = self.plant_scales
        scales = None if plant_scales is None else plant_scales[rows]
        if not self.has_memory:  # an offline response from rest over the whole episode (ka = 0, kb = T)
            x, v = (self._get(k, sel, 0, kb + 1) for k in ("x", "v"))
            x, v = (np.broadcast_to(q[:, None] if q.ndim == 1 else q.T, (kb + 1, m)) for q in (x, v))
            n_cur = len(currents)
            current = np.concatenate([np.full((w, m), c) if np.ndim(c) == 0 else c for c in currents], axis=1)
            tile = lambda q: np.tile(q, (1, n_cur))  # noqa: E731 (time-major, one block per current)
            scales = None if scales is None else np.tile(scales, (n_cur, 1))
            force = self.plant.response(current, tile(x), tile(v), tile(delta), scales)[1:].T
            return [force[j * m : (j + 1) * m] for j in range(n_cur)]
        if self._memory_state is None:  # the rows share the motion, and its memory (computed once)
            coef = np.stack([self._base[k][ka:kb] for k in MEMORY], axis=-1)
        else:
            state = self._memory_state[sel]
            x1, v1 = (self._get(k, sel, ka + 1, kb + 1).T for k in ("x", "v"))
            coef = self.plant.memory(x1, v1, state=state)
            if not isinstance(sel, slice):
                self._memory_state[sel] = state
            for j, name in enumerate(MEMORY):
                self._put(name, sel, coef[:, :, j].T, ka, kb)
        out = []
        for j, current in enumerate(currents):
            block = self._block[j][:, sel]
            lag = self._lag[:, sel] if j == 2 else None
            force = self.plant.forced_from_memory(coef, current, delta, scales, ka, lag, block)
            if not isinstance(sel, slice):
                self._block[j][:, sel] = block
                if lag is not None:
                    self._lag[:, sel] = lag
            out.append(force.T)
        return out

    def _finish(self, sel: Any, a: int, b: int, project: bool) -> np.ndarray:
        """Make the samples [a, b) of the rows ``sel`` final: the reachable reference's rates, the reference
        projected onto the band (``project``: where it is clipped, its rates are the band edge's); returns the
        count of samples where the raw reference lay outside the band, per row."""
        T, ts = self.t.size - 1, self.ts
        lo2, hi2 = max(a - LOOKAHEAD, 0), min(b + LOOKAHEAD, T + 1)  # what the central differences read
        if self.reachable:
            rate, acc = _rates(self._get("reference", sel, lo2, hi2), a, b, ts, T, lo2)
            self._put("reference_rate", sel, rate, a, b)
            self._put("reference_acc", sel, acc, a, b)
        raw = self._get("reference_raw", sel, a, b)
        lo, hi = self._get("band_low", sel, a, b), self._get("band_high", sel, a, b)
        outside_lo, outside_hi = raw < lo, raw > hi
        if self.feasible and project:
            self._put("reference", sel, np.clip(raw, lo, hi), a, b)
            dref, ddref = self._get("reference_rate", sel, a, b), self._get("reference_acc", sel, a, b)
            shape = np.broadcast_shapes(dref.shape, outside_lo.shape)
            dref, ddref = np.array(np.broadcast_to(dref, shape)), np.array(np.broadcast_to(ddref, shape))
            for mask, edge in zip((outside_lo, outside_hi), ("band_low", "band_high"), strict=True):
                if mask.any():  # where the reference is clipped, its rates are the edge's
                    d1, d2 = _rates(self._get(edge, sel, lo2, hi2), a, b, ts, T, lo2)
                    np.copyto(dref, np.broadcast_to(d1, mask.shape), where=mask)
                    np.copyto(ddref, np.broadcast_to(d2, mask.shape), where=mask)
            self._put("reference_rate", sel, dref, a, b)
            self._put("reference_acc", sel, ddref, a, b)
        return np.count_nonzero(outside_lo | outside_hi, axis=-1)

    def _fill_shared(self) -> None:
        """Compute the series every row and episode shares, over the whole grid, once."""
        if self._shared_done:
            return
        T = self.t.size - 1
        shared = self.shared_series
        refs, dists, excs = (c[0] for c in self.components)
        full = slice(None)
        if "reference_raw" in shared:
            y = self._evaluate(refs, "reference")
            self._put("reference_raw", full, y[0], 0, T + 1)
            if "reference" in shared:
                for name, value in zip(("reference", "reference_rate", "reference_acc"), y, strict=True):
                    self._put(name, full, value, 0, T + 1)
        if "delta" in shared:
            self._put("delta", full, self._evaluate(dists, "disturbance")[0], 0, T + 1)
        if "x" in shared:
            x, v = self._evaluate(excs, "excitation")[:2]
            self._put("x", full, x, 0, T + 1)
            self._put("v", full, v, 0, T + 1)
            warn_motion_range(self.plant, v)
            if self.has_memory:
                coef = self.plant.memory(x[1:, None], v[1:, None])
                for j, name in enumerate(MEMORY):
                    self._put(name, full, coef[:, 0, j], 0, T)
        if not self.has_band:
            self._put("band_low", full, -np.inf, 0, T + 1)
            self._put("band_high", full, np.inf, 0, T + 1)
        elif self.band_shared:
            saved = self._block.copy()  # (the rows' states are left alone)
            self._block[:] = 0.0
            one = np.zeros(1, dtype=int)
            force = self._forces(one, slice(0, 1), 0, T)
            self._block[:] = saved
            self._put("band_low", full, 0.0, 0, 1)
            self._put("band_high", full, 0.0, 0, 1)
            self._put("band_low", full, np.minimum(force[0], force[1]), 1, T + 1)
            self._put("band_high", full, np.maximum(force[0], force[1]), 1, T + 1)
            if "reference" in shared:
                self._fixed_infeasible = float(self._finish(full, 0, T + 1, project=True)) / (T + 1)
        self._shared_done = True

    @property
    def infeasible(self) -> np.ndarray:
        """The fraction of the episode's samples where the raw reference lay outside the band, (n,) (evaluates
        what is left of the episode)."""
        self.complete()
        return self.infeasible_so_far

    @property
    def plant_scales(self) -> np.ndarray | None:
        """Scales to hand the plant at reset (n, 2) — with the parameter factors appended, (n, 2 + n_factors)
        — or None for the nominal plant."""
        if self.n_factors:
            return np.concatenate([self.scales, self.param_factors], axis=1)
        return None if self.variation.is_identity else self.scales


for _name in SERIES + MEMORY + ("hidden_current",):
    setattr(EpisodeSignals, _name, _completing(_name))
