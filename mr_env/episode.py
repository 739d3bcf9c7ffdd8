"""Per-episode signals of a batch of envs: reference (raw and feasible), δ, piston motion, plant scales.

Everything an episode needs that does not depend on the controller is drawn at reset, on the whole time
grid, so a step only indexes arrays. The single env (a batch of one) and the vector env (a batch of
``num_envs``) share this code, which is what makes row ``i`` of a vector env seeded ``s + i`` identical
to a single env seeded ``s + i``: each row draws from its own generator in the same order —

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
the episode here, with the band that needs it anyway, and kept as the coefficients of w = a0 + a1 c + a2 c²
(:data:`MEMORY`), so a step is the coil lag, a quadratic and G(s) (bitwise the full model's step). A series
a deterministic component gives (the paper's sine reference, δ or motion), and a band from deterministic
motion and δ, is the same for every row and episode: it is stored once, exposed as a read-only broadcast
view (:attr:`EpisodeSignals.shared_series`) and computed at the first reset only.
"""

from __future__ import annotations

import copy
import os
import warnings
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


def _derivatives(y: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference first and second derivatives along the last axis (one-sided at the ends)."""
    dy = np.gradient(y, ts, axis=-1)
    return dy, np.gradient(dy, ts, axis=-1)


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


class EpisodeSignals:
    """The episode signals of ``n`` rows on the grid ``t`` (s): arrays ``(n, T + 1)`` named in :data:`SERIES`
    (N, N/s, N/s², m, m/s), plus ``scales`` (n, 2) and ``infeasible`` (n,), the fraction of samples where
    the raw reference lay outside the band.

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
        #: the plant's memory is run ahead over the episode at reset: a step reads a0, a1, a2
        self.has_memory = self.has_band and bool(getattr(plant, "has_memory", False))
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
        self._base: dict[str, np.ndarray] = {}
        for name in SERIES + (MEMORY if self.has_memory else ()):
            # Stored time-major, exposed as (n, T + 1) views: a vector-env step reads one contiguous row
            # of n values per signal instead of n values a whole episode apart (cache misses).
            base = np.zeros((t.size, 1 if name in shared else n))
            self._base[name] = base
            setattr(self, name, np.broadcast_to(base.T, (n, t.size)) if name in shared else base.T)
        self._fixed_done = False  # the shared band and reference have been computed
        self._fixed_infeasible = 0.0
        self.scales = np.ones((n, 2))
        self.infeasible = np.zeros(n)
        self.hidden_current = np.zeros((n, t.size - 1)) if self.reachable else None

    def _put(self, name: str, sel: Any, value: Any, stop: int | None = None) -> None:
        """Write ``value`` — (m, T + 1), or one (T + 1,) row (or a scalar) for every row — into the series
        ``name`` for the rows ``sel``, samples ``:stop``; a shared series keeps its one row."""
        base = self._base[name]
        if name in self.shared_series:
            v = np.asarray(value)
            base[:stop, 0] = v if v.ndim < 2 else v[0]
        else:
            base.T[sel, :stop] = value

    def _get(self, name: str, sel: Any) -> np.ndarray:
        """The series ``name`` for the rows ``sel``: its one row (T + 1,) if shared, else (m, T + 1); writable,
        and a view except for rows given by index (then write it back with :meth:`_put`)."""
        base = self._base[name]
        return base[:, 0] if name in self.shared_series else base.T[sel]

    def _per_row(self, component: Any) -> list[Any]:
        if getattr(component, "random", True):
            return [component] + [copy.deepcopy(component) for _ in range(self.n - 1)]
        return [component] * self.n

    def _evaluate(self, component: Any, what: str) -> tuple[np.ndarray, ...]:
        """Evaluate a component on the grid (once for a deterministic shared one) and check the result."""
        key = id(component)
        if not getattr(component, "random", True) and key in self._shared:
            return self._shared[key]
        out = tuple(np.asarray(a, dtype=float) for a in component.evaluate(self.t))
        for i, arr in enumerate(out):
            if arr.shape != self.t.shape or not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"{what} signal (output {i}) must give finite values shaped like t {self.t.shape}; "
                    f"got shape {arr.shape}{' with NaN/inf' if arr.shape == self.t.shape else ''}"
                )
        if what == "excitation":
            check_motion(out[0], out[1], f"excitation {component!r}")
        if not getattr(component, "random", True):
            self._shared[key] = out
        return out

    def draw(self, rows: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Draw new episodes for ``rows`` (int indices), row ``r`` from ``rngs[r]``."""
        rows = np.asarray(rows, dtype=int)
        # every row (a full reset): a slice keeps the time-major layout, where fancy indexing would copy
        # whole episodes across it
        sel: Any = slice(None) if rows.size == self.n and np.array_equal(rows, np.arange(self.n)) else rows
        refs, dists, excs = self.components
        m = rows.size
        noise = np.zeros((m, self.t.size)) if self.force_noise_std else None
        for j, r in enumerate(rows):
            rng = rngs[r]
            for comp in (refs[r], dists[r], excs[r]):
                comp.reset(rng)
            if self.variation.is_random or not self.variation.is_identity:
                self.scales[r] = self.variation.draw(rng)
            if noise is not None:
                noise[j] = self.force_noise_std * rng.standard_normal(self.t.size)
            if self.n_factors:
                self.param_factors[r] = self.plant.draw_param_factors(rng)
        if noise is not None:
            self._put("noise", sel, noise)
        if self.reachable:
            self.hidden_current[rows] = np.stack([refs[r].current(self.t[:-1], self.current_max) for r in rows])
        elif not (self._fixed_done and "reference" in self.shared_series):  # (else computed, and projected, once)
            ref = self._rows_of(refs, rows, "reference")
            for name, value in zip(("reference_raw", "reference_rate", "reference_acc"), ref, strict=True):
                self._put(name, sel, value)
            self._put("reference", sel, ref[0])
        self._put("delta", sel, self._rows_of(dists, rows, "disturbance")[0])
        motion = self._rows_of(excs, rows, "excitation")[:2]
        self._put("x", sel, motion[0])
        self._put("v", sel, motion[1])
        warn_motion_range(self.plant, motion[1])
        self.infeasible[rows] = 0.0
        if self.has_band:
            self._bound(rows, sel)
        else:
            self._put("band_low", sel, -np.inf)
            self._put("band_high", sel, np.inf)

    def _rows_of(self, comps: list[Any], rows: np.ndarray, what: str) -> list[np.ndarray]:
        """The component outputs for ``rows``: (m, T + 1) arrays (time-major views), or (T + 1,) for a shared
        deterministic one."""
        if not getattr(comps[rows[0]], "random", True):
            return list(self._evaluate(comps[rows[0]], what))
        outs = [self._evaluate(comps[r], what) for r in rows]
        return [np.stack([o[i] for o in outs], axis=1).T for i in range(len(outs[0]))]

    @property
    def plant_scales(self) -> np.ndarray | None:
        """Scales to hand the plant at reset (n, 2) — with the parameter factors appended, (n, 2 + n_factors)
        — or None for the nominal plant."""
        if self.n_factors:
            return np.concatenate([self.scales, self.param_factors], axis=1)
        return None if self.variation.is_identity else self.scales

    def _bound(self, rows: np.ndarray, sel: Any) -> None:
        """The band (and the reachable reference) for ``rows`` (``sel`` indexes them: ``rows`` or a slice), and
        the reference projected onto it. What is shared by every row and episode is computed once."""
        shared_ref = "reference" in self.shared_series
        if self.band_shared and self._fixed_done and shared_ref:
            self.infeasible[rows] = self._fixed_infeasible
            return
        currents: list[Any] = [0.0, self.current_max]
        if self.reachable:
            currents.append(self.hidden_current[rows].T)
        if self.band_shared:
            if not self._fixed_done:
                force = self._responses(rows[:1], 1, sel, currents)
                self._put("band_low", sel, np.minimum(force[0], force[1]))
                self._put("band_high", sel, np.maximum(force[0], force[1]))
            lo, hi = self._get("band_low", sel), self._get("band_high", sel)
        else:
            force = self._responses(sel, rows.size, sel, currents)
            lo, hi = np.minimum(force[0], force[1]), np.maximum(force[0], force[1])
            self._put("band_low", sel, lo)
            self._put("band_high", sel, hi)
            if self.reachable:
                ref = force[2]
                for name in ("reference_raw", "reference"):
                    self._put(name, sel, ref)
                rate, acc = _derivatives(ref, self.ts)
                self._put("reference_rate", sel, rate)
                self._put("reference_acc", sel, acc)
        raw = self._get("reference_raw", sel)
        outside_lo, outside_hi = raw < lo, raw > hi
        infeasible = np.mean(outside_lo | outside_hi, axis=-1)
        self.infeasible[rows] = infeasible
        if self.feasible:
            self._put("reference", sel, np.clip(raw, lo, hi))
            dref, ddref = self._get("reference_rate", sel), self._get("reference_acc", sel)
            for mask, edge in zip((outside_lo, outside_hi), (lo, hi), strict=True):
                d1, d2 = _derivatives(edge, self.ts)  # where the reference is clipped, its rates are the edge's
                np.copyto(dref, np.broadcast_to(d1, mask.shape), where=mask)
                np.copyto(ddref, np.broadcast_to(d2, mask.shape), where=mask)
            if not (shared_ref or isinstance(sel, slice)):  # copies of indexed rows: write them back
                self._put("reference_rate", sel, dref)
                self._put("reference_acc", sel, ddref)
        if self.band_shared:
            self._fixed_done = True
            self._fixed_infeasible = float(np.mean(infeasible))

    def _responses(self, idx: Any, m: int, sel: Any, currents: list[Any]) -> list[np.ndarray]:
        """The plant's forces (m, T + 1) from rest for the ``m`` rows ``idx`` under each of ``currents`` (a
        constant in A, or (T, m)), with the rows' motion, δ and variation. With a memory plant the memory is
        run once (one column for a shared motion) and kept for the steps of the rows ``sel``; otherwise one
        offline response over all currents' columns."""
        T = self.t.size - 1
        # time-major (T + 1, m); a shared series' one row serves every column
        x, v, delta = (self._get(k, idx) for k in ("x", "v", "delta"))
        x, v, delta = (np.broadcast_to(a[:, None] if a.ndim == 1 else a.T, (self.t.size, m)) for a in (x, v, delta))
        delta = delta[:T]
        plant_scales = self.plant_scales
        scales = None if plant_scales is None else plant_scales[idx]
        if self.has_memory:
            # rows that share a deterministic motion share the memory: one column, broadcast
            coef = (
                self.plant.memory(x[1:, :1], v[1:, :1])
                if "x" in self.shared_series
                else self.plant.memory(x[1:], v[1:])
            )
            for j, name in enumerate(MEMORY):
                self._put(name, sel, coef[:, :, j].T, stop=T)
            return [self.plant.response_from_memory(coef, c, delta, scales).T for c in currents]
        k = len(currents)
        current = np.concatenate([np.full((T, m), c) if np.ndim(c) == 0 else c for c in currents], axis=1)
        tile = lambda a: np.tile(a, (1, k))  # noqa: E731 (time-major, one block per current)
        scales = None if scales is None else np.tile(scales, (k, 1))
        force = self.plant.response(current, tile(x), tile(v), tile(delta), scales).T
        return [force[j * m : (j + 1) * m] for j in range(k)]
