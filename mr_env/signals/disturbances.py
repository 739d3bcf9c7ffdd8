"""Lumped disturbances δ(t) (N), entering the linear block beside its input (eq. 3).

Disturbances are :class:`~mr_env.signals.base.Signal` objects (only the value is used), so any
reference shape can serve as a disturbance and users can pass their own instance or a function of t.

Built-in names (``disturbance=`` in the env):

==================  =====================================================================
``none``            δ = 0
``paper``           eq. (22): δ = -(1/(4π)) cos(4π t) kN = -79.58 cos(4π t) N
``random_multisine`` bounded random multisine, redrawn each reset (|δ| ≤ amplitude_range[1])
``random_steps``    bounded random steps/ramps, redrawn each reset (levels in level_range)
==================  =====================================================================
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mr_env.signals.base import SignalLike, SignalRegistry
from mr_env.signals.random_signals import RandomMultisine, RandomSteps
from mr_env.signals.shapes import Constant, Sine

#: Amplitude of the paper's δ(t), eq. (22): 1 kN / (4π) (N).
PAPER_DISTURBANCE_AMPLITUDE = 1000.0 / (4.0 * np.pi)


def no_disturbance() -> Constant:
    """δ = 0."""
    return Constant(0.0)


def paper_disturbance(amplitude: float = PAPER_DISTURBANCE_AMPLITUDE, frequency: float = 2.0) -> Sine:
    """Eq. (22): ``δ(t) = -amplitude cos(2π frequency t)`` (N, Hz); defaults -(1/(4π)) cos(4πt) kN."""
    # -cos(x) = sin(x - π/2)
    return Sine(amplitude=amplitude, frequency=frequency, phase=-np.pi / 2.0)


def random_multisine_disturbance(
    amplitude_range: Sequence[float] = (0.0, 150.0),
    frequency_range: Sequence[float] = (0.2, 10.0),
    n_components: int = 3,
) -> RandomMultisine:
    """A random zero-mean multisine with |δ| ≤ ``amplitude_range[1]`` (N), redrawn each reset."""
    return RandomMultisine(n_components, frequency_range, amplitude_range)


def random_steps_disturbance(
    level_range: Sequence[float] = (-150.0, 150.0),
    hold_range: Sequence[float] = (0.05, 0.5),
    ramp_range: Sequence[float] = (0.01, 0.1),
) -> RandomSteps:
    """Random steps/ramps between levels in ``level_range`` (N), redrawn each reset."""
    return RandomSteps(level_range, hold_range, ramp_range)


DISTURBANCES = SignalRegistry(
    "disturbance",
    {
        "none": no_disturbance,
        "paper": paper_disturbance,
        "random_multisine": random_multisine_disturbance,
        "random_steps": random_steps_disturbance,
    },
)


def make_disturbance(spec: str | SignalLike | Callable[[Any], Any] | None, **kwargs: Any) -> SignalLike:
    """A disturbance from a name in :data:`DISTURBANCES`, an instance, a function of t, or None (= none)."""
    return DISTURBANCES.make("none" if spec is None else spec, **kwargs)


def register_disturbance(name: str, factory: Callable[..., SignalLike]) -> None:
    """Make ``name`` usable as ``disturbance=name`` in the env."""
    DISTURBANCES.register(name, factory)
