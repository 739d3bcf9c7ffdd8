"""The plant interface the env composes, and the registry of plant names.

A plant turns one held action (in physical units), the lumped disturbance δ (N) and the piston motion
into the damper force at the end of the sample. The env normalises actions over
``[action_low, action_high]`` and never looks inside the plant.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mr_env.plants.linear_block import LinearBlockParams


@runtime_checkable
class Plant(Protocol):
    """What the env needs from a plant (single, unbatched)."""

    #: physical bounds of the action (e.g. N for a force command, A for a current)
    action_low: float
    action_high: float
    #: unit and name of the physical action, for docs and ``info``
    action_unit: str
    action_name: str
    #: the linear block a model-based controller may assume (eq. 1)
    linear_params: LinearBlockParams

    def reset(self, rng: np.random.Generator) -> float:
        """Reset to rest; return the initial force (N)."""
        ...

    def step(self, action: float, delta: float, x: float, v: float) -> float:
        """Hold ``action`` and δ (N) for one sample with piston at ``x`` (m), ``v`` (m/s); return F (N)."""
        ...


PlantFactory = Callable[..., Plant]
_PLANTS: dict[str, PlantFactory] = {}


def register_plant(name: str, factory: PlantFactory) -> None:
    """Register ``factory(ts=..., **kwargs) -> Plant`` under ``name`` (usable as ``plant=name``)."""
    if not callable(factory):
        raise TypeError(f"plant factory for {name!r} must be callable as factory(ts=..., **kwargs)")
    _PLANTS[name] = factory


def plant_names() -> list[str]:
    return sorted(_PLANTS)


def make_plant(spec: str | Plant, ts: float, **kwargs: Any) -> Plant:
    """A plant from a registered name (built for sample time ``ts`` s) or a user's instance."""
    if isinstance(spec, str):
        if spec not in _PLANTS:
            raise ValueError(f"unknown plant {spec!r}; accepted names: {', '.join(plant_names())}")
        return _PLANTS[spec](ts=ts, **kwargs)
    if kwargs:
        raise ValueError("plant_kwargs are only accepted with a plant name, not a plant instance")
    if isinstance(spec, Plant):
        return spec
    raise TypeError(
        f"plant must be one of {plant_names()} or an object implementing mr_env.plants.base.Plant; "
        f"got {type(spec).__name__}"
    )
