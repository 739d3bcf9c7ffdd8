"""Signals: reference forces, disturbances δ(t) and piston excitation, with a common interface."""

from mr_env.signals.disturbances import DISTURBANCES, make_disturbance, register_disturbance
from mr_env.signals.references import REFERENCES, Signal, SignalLike, make_reference, register_reference

__all__ = [
    "DISTURBANCES",
    "REFERENCES",
    "Signal",
    "SignalLike",
    "make_disturbance",
    "make_reference",
    "register_disturbance",
    "register_reference",
]
