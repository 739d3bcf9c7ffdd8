"""The reference forces by name (:data:`REFERENCES`, the env's ``reference=``): the shapes of
:mod:`mr_env.signals.shapes`, the random signals and the reachable reference of :mod:`mr_env.signals.random_signals`;
the interface every signal has is :mod:`mr_env.signals.base`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mr_env.signals.base import SignalLike, SignalRegistry
from mr_env.signals.random_signals import RandomMultisine, RandomSteps, ReachableReference
from mr_env.signals.shapes import CompositeSine, Constant, Multisine, Sine, Step, Triangle

#: Built-in reference generators (N). Names are accepted by the env's ``reference=`` argument.
REFERENCES = SignalRegistry(
    "reference",
    {
        "step": Step,
        "sine": Sine,
        "composite": CompositeSine,
        "triangle": Triangle,
        "constant": Constant,
        "multisine": Multisine,
        "random_multisine": RandomMultisine,
        "random_steps": RandomSteps,
        "reachable": ReachableReference,
    },
)


def make_reference(spec: str | SignalLike | Callable[[Any], Any], **kwargs: Any) -> SignalLike:
    """A reference from a name in :data:`REFERENCES` (with kwargs), an instance, or a function of t."""
    return REFERENCES.make(spec, **kwargs)


def register_reference(name: str, factory: Callable[..., SignalLike]) -> None:
    """Make ``name`` usable as ``reference=name`` in the env."""
    REFERENCES.register(name, factory)
