"""Signals: reference forces, disturbances δ(t) and piston excitation, with a common interface."""

from mr_env.signals.base import Signal, SignalLike
from mr_env.signals.disturbances import DISTURBANCES, make_disturbance, register_disturbance
from mr_env.signals.excitation import CallableExcitation, check_motion, sine_excitation
from mr_env.signals.excitation_registry import (
    EXCITATIONS,
    ExcitationRegistry,
    MixedExcitation,
    RowExcitations,
    make_excitation,
    register_excitation,
)
from mr_env.signals.references import REFERENCES, make_reference, register_reference
from mr_env.signals.road import RoadExcitation

__all__ = [
    "DISTURBANCES",
    "EXCITATIONS",
    "REFERENCES",
    "CallableExcitation",
    "ExcitationRegistry",
    "MixedExcitation",
    "RoadExcitation",
    "RowExcitations",
    "Signal",
    "SignalLike",
    "check_motion",
    "make_disturbance",
    "make_excitation",
    "make_reference",
    "register_disturbance",
    "register_excitation",
    "register_reference",
    "sine_excitation",
]
