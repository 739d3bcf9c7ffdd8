"""Excitations by name (:data:`EXCITATIONS`, :func:`make_excitation`, :func:`register_excitation`) and those made of
named ones: :class:`MixedExcitation` (one of several drawn per episode) and :class:`RowExcitations` (one per row of a
vector env)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mr_env.signals.base import SignalLike, SignalRegistry
from mr_env.signals.excitation import (
    PAPER_MAX_VELOCITIES,
    CallableExcitation,
    Excitation,
    NoExcitation,
    sine_excitation,
)
from mr_env.signals.road import RoadExcitation

ExcitationSpec = str | Excitation | SignalLike | Callable[[Any], Any] | None


class MixedExcitation(Excitation):
    """Each realisation is one of several excitations, drawn at ``reset``: domain randomisation of the motion,
    e.g. training on the paper's sine tests and on the road at once.

    Args:
        members: excitations, each a name of :data:`EXCITATIONS` (with its defaults), a ``(name, kwargs)``
            pair or an instance; default the paper's four sine tests (0.052 / 0.131 / 0.262 / 0.524 m/s) and
            ``"road"``.
        weights: the probability of each member (normalised; default equal).

    ``reset(rng)`` draws the member from ``rng``, then resets it from the same ``rng``; between resets the
    excitation is the drawn member (:attr:`active`).
    """

    random = True

    def __init__(self, members: Sequence[Any] | None = None, weights: Sequence[float] | None = None) -> None:
        if members is None:
            members = [("sine", {"v_max": v}) for v in PAPER_MAX_VELOCITIES] + ["road"]
        built = []
        for m in members:
            if isinstance(m, tuple) and len(m) == 2 and isinstance(m[0], str) and isinstance(m[1], dict):
                built.append(make_excitation(m[0], **m[1]))
            else:
                built.append(make_excitation(m))
        if not built:
            raise ValueError("MixedExcitation: members must name at least one excitation")
        self.members = built
        if weights is None:
            weights = [1.0] * len(built)
        w = np.asarray(weights, dtype=float)
        if w.shape != (len(built),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(
                f"MixedExcitation: weights must be {len(built)} finite numbers >= 0 with a positive sum, "
                f"got {weights!r}"
            )
        self.weights = w / w.sum()
        self._index = 0

    @property
    def active(self) -> Any:
        """The member drawn at the last ``reset``."""
        return self.members[self._index]

    def reset(self, rng: np.random.Generator | int | None = None) -> None:
        rng = np.random.default_rng(rng)
        self._index = int(rng.choice(len(self.members), p=self.weights))
        reset = getattr(self.active, "reset", None)
        if reset is not None:
            reset(rng)

    def __call__(self, t: float) -> tuple[float, float]:
        return self.active(t)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.active.evaluate(t)

    @property
    def max_velocity(self) -> float:
        """Largest |ẋ| (m/s) of the active member."""
        return float(self.active.max_velocity)

    def __repr__(self) -> str:
        return f"MixedExcitation({self.members!r}, weights={self.weights.tolist()!r})"


class RowExcitations(Excitation):
    """Excitations assigned to the rows of a vector env in order: row i moves with ``members[i]`` (its own copy),
    e.g. several scenarios of an evaluation as the rows of one env. Each row draws from its own generator as
    the member alone would, so a row's episode is the one its member gives in an env of its own.

    Args:
        members: one excitation per row (names as in :data:`EXCITATIONS`, ``(name, kwargs)`` pairs or
            instances); the env's ``num_envs`` must equal their number.
    """

    random = True

    def __init__(self, members: Sequence[Any]) -> None:
        self.members = [
            make_excitation(m[0], **m[1]) if isinstance(m, tuple) and len(m) == 2 else make_excitation(m)
            for m in members
        ]
        if not self.members:
            raise ValueError("RowExcitations: members must name at least one excitation (one per row)")

    def for_rows(self, n: int) -> list[Any]:
        """The rows' excitations (copies of the members) for an env of ``n`` rows."""
        import copy

        if n != len(self.members):
            raise ValueError(
                f"RowExcitations: {len(self.members)} member(s) for an env of {n} row(s); give one per row"
            )
        return [copy.deepcopy(m) for m in self.members]

    def __call__(self, t: float) -> tuple[float, float]:
        raise TypeError("RowExcitations moves the rows of a vector env; use one of its members on its own")

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise TypeError("RowExcitations moves the rows of a vector env; use one of its members on its own")

    def __repr__(self) -> str:
        return f"RowExcitations({self.members!r})"


class ExcitationRegistry(SignalRegistry):
    """:class:`~mr_env.signals.base.SignalRegistry` for excitations: ``None`` means ``"none"`` and a
    plain function ``f(t) -> (x, v)`` is wrapped as :class:`CallableExcitation`."""

    def make(self, spec: ExcitationSpec, **kwargs: Any) -> Excitation | SignalLike:
        """An excitation from a registered name (with ``kwargs``), an instance (any object with ``reset(rng)``
        and ``evaluate(t)``), a function ``f(t) -> (x, v)``, or None (= ``"none"``)."""
        spec = "none" if spec is None else spec
        if callable(spec) and not isinstance(spec, str | SignalLike) and not kwargs:
            return CallableExcitation(spec)
        return super().make(spec, **kwargs)  # names, instances, and the errors for everything else


#: Built-in excitations. Names are accepted by :func:`make_excitation`.
EXCITATIONS = ExcitationRegistry(
    "excitation", {"none": NoExcitation, "sine": sine_excitation, "road": RoadExcitation, "mixed": MixedExcitation}
)


def make_excitation(spec: ExcitationSpec, **kwargs: Any) -> Excitation | SignalLike:
    """An excitation from a name in :data:`EXCITATIONS` (with kwargs), an instance, a function
    ``f(t) -> (x, v)``, or None (= ``"none"``)."""
    return EXCITATIONS.make(spec, **kwargs)


def register_excitation(name: str, factory: Callable[..., Excitation | SignalLike]) -> None:
    """Make ``name`` usable with :func:`make_excitation` (``factory(**kwargs)`` builds the excitation)."""
    EXCITATIONS.register(name, factory)
