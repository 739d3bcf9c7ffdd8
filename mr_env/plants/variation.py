"""Plant variation: the damper effects the paper names besides δ — temperature and fluid degradation.

An MR damper's force has a field-dependent (yield) part and a viscous part, and both drift in service:
as the fluid warms, its carrier viscosity falls strongly and the yield stress slightly; as it ages
(in-use thickening, particle wear) the off-state viscosity rises and the yield stress falls. The env models
this with two dimensionless scales, drawn per episode when randomisation is on:

* ``yield_scale`` multiplies the field-induced force,
* ``viscosity_scale`` multiplies the zero-field (viscous) force.

How a plant applies them:

* ``plant="rig"`` (Bouc–Wen): α(u) × yield_scale; c0(u), c1(u) × viscosity_scale
  (:meth:`~mr_env.plants.rig.BoucWenParams.scaled`).
* ``plant="hammerstein"``: the nonlinear block's output is split into its zero-current part and the rest,
  ``w' = viscosity_scale · w(0 A, x, ẋ) + yield_scale · (w(i, x, ẋ) − w(0 A, x, ẋ))`` (an extra 0-A copy
  of the network runs beside the plant while variation is on). This is an approximation of the rig's
  effect, documented as such: the network does not separate the physics.

Presets (ranges drawn uniformly per episode; plausible magnitudes from the MR-fluid literature, not
identified on a damper): see :data:`VARIATIONS`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

Scale = float | tuple[float, float]


def _check_scale(name: str, value: Any) -> Scale:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        v = float(value)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"PlantVariation.{name} must be a positive number or a (low, high) range, got {value!r}")
        return v
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"PlantVariation.{name} must be a positive number or a (low, high) range, got {value!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise ValueError(f"PlantVariation.{name} range must satisfy 0 < low <= high, got {value!r}")
    return (lo, hi)


@dataclass(frozen=True)
class PlantVariation:
    """Yield-force and viscosity scales (dimensionless), each a fixed value or a (low, high) range drawn
    uniformly at every reset.

    Attributes:
        yield_scale: factor on the field-induced (current-dependent) force.
        viscosity_scale: factor on the zero-current (viscous) force.
    """

    yield_scale: Scale = 1.0
    viscosity_scale: Scale = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "yield_scale", _check_scale("yield_scale", self.yield_scale))
        object.__setattr__(self, "viscosity_scale", _check_scale("viscosity_scale", self.viscosity_scale))

    @property
    def is_identity(self) -> bool:
        """True when both scales are exactly 1 (the nominal plant)."""
        return self.yield_scale == 1.0 and self.viscosity_scale == 1.0

    @property
    def is_random(self) -> bool:
        """True when a scale is a range (drawn per episode)."""
        return isinstance(self.yield_scale, tuple) or isinstance(self.viscosity_scale, tuple)

    def draw(self, rng: np.random.Generator) -> tuple[float, float]:
        """``(yield_scale, viscosity_scale)`` for one episode; ranges consume one uniform draw each."""
        out = []
        for s in (self.yield_scale, self.viscosity_scale):
            out.append(float(rng.uniform(*s)) if isinstance(s, tuple) else s)
        return out[0], out[1]


#: Named presets for the env's ``plant_variation`` argument.
VARIATIONS: dict[str, PlantVariation] = {
    "none": PlantVariation(),
    # warm-up from ~25 °C to ~70 °C: carrier viscosity down to ~60 %, yield stress down ~10 %
    "temperature": PlantVariation(yield_scale=(0.9, 1.0), viscosity_scale=(0.6, 1.0)),
    # aged fluid: yield stress down to ~75 %, off-state viscosity up ~30 % (in-use thickening)
    "degradation": PlantVariation(yield_scale=(0.75, 1.0), viscosity_scale=(1.0, 1.3)),
    # both effects at once, for domain randomisation in training
    "random": PlantVariation(yield_scale=(0.75, 1.1), viscosity_scale=(0.6, 1.3)),
}


def make_variation(spec: str | PlantVariation | Mapping[str, Any] | None) -> PlantVariation:
    """A :class:`PlantVariation` from a preset name, an instance, a dict of its fields, or None (= none)."""
    if spec is None:
        return VARIATIONS["none"]
    if isinstance(spec, PlantVariation):
        return spec
    if isinstance(spec, str):
        if spec not in VARIATIONS:
            raise ValueError(
                f"unknown plant_variation {spec!r}; accepted: {', '.join(VARIATIONS)}, or a PlantVariation"
            )
        return VARIATIONS[spec]
    if isinstance(spec, Mapping):
        unknown = set(spec) - {"yield_scale", "viscosity_scale"}
        if unknown:
            raise ValueError(f"plant_variation dict accepts yield_scale, viscosity_scale; got {sorted(unknown)}")
        return PlantVariation(**spec)
    raise TypeError(f"plant_variation must be a preset name, a PlantVariation or a dict, got {type(spec).__name__}")
