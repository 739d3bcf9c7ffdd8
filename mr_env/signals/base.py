"""What every signal is: the interface (:class:`SignalLike`), the base class of signals with analytic first and
second derivatives (:class:`Signal`), a plain function as a signal (:class:`CallableSignal`) and the name registry
every kind of signal fills (:class:`SignalRegistry`: references, disturbances, excitations).

Every signal has the same small interface (:class:`Signal`):

* ``reset(rng)`` — draw random parameters from a :class:`numpy.random.Generator` (the env passes its own
  ``np_random``, so the same seed gives the same signal); deterministic signals ignore it;
* ``evaluate(t)`` — for an array of times ``t`` (s) return ``(y, y', y'')`` as three arrays, in the
  signal's unit (N for forces) per s and per s².

The env evaluates the whole episode's time grid once per reset, so the step itself only indexes arrays.
A signal starts at ``start_time``: before it the value is ``offset`` with zero derivatives.
Disturbances (:mod:`mr_env.signals.disturbances`) reuse these classes: only the value is used there.

Any object with ``reset(rng)`` and ``evaluate(t) -> (y, dy, ddy)`` can be passed to the env.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mr_env.registry import check_name_free

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


@runtime_checkable
class SignalLike(Protocol):
    """What the env needs from a reference or disturbance (duck typing for user classes)."""

    def reset(self, rng: np.random.Generator) -> None: ...

    def evaluate(self, t: np.ndarray) -> Triple: ...


def _check_finite(name: str, value: float, positive: bool = False) -> float:
    value = float(value)
    if not np.isfinite(value) or (positive and value <= 0):
        kind = "a positive finite number" if positive else "a finite number"
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    return value


def _check_range(name: str, bounds: Sequence[float], positive: bool = False) -> tuple[float, float]:
    if len(bounds) != 2:
        raise ValueError(f"{name} must be a (low, high) pair, got {bounds!r}")
    lo = _check_finite(f"{name}[0]", bounds[0], positive)
    hi = _check_finite(f"{name}[1]", bounds[1], positive)
    if hi < lo:
        raise ValueError(f"{name} must satisfy low <= high, got {bounds!r}")
    return lo, hi


def reset_groups(
    components: Sequence[Any], rngs: Sequence[np.random.Generator], key: Callable[[Any, Any], Any]
) -> dict[Any, list[int]]:
    """The indices of the pairs (component, generator) a ``reset_many`` may draw together, grouped by ``key(c,
    rng)``; every pair whose key is None is reset here, one by one (``c.reset(rng)``). Where an object or a
    generator is given twice the order of the draws matters: every pair is reset here, in order, and no group is
    left."""
    if len({id(c) for c in components}) < len(components) or len({id(g) for g in rngs}) < len(rngs):
        for c, rng in zip(components, rngs, strict=True):
            c.reset(rng)
        return {}
    groups: dict[Any, list[int]] = {}
    for j, (c, rng) in enumerate(zip(components, rngs, strict=True)):
        k = key(c, rng)
        if k is None:
            c.reset(rng)
        else:
            groups.setdefault(k, []).append(j)
    return groups


class Signal:
    """Base class: a time signal with analytic derivatives, starting at ``start_time``.

    Subclasses implement :meth:`_shape` on the shifted time ``tau = t - start_time >= 0``.

    Args:
        offset: value before the start and the additive offset of the shape (signal unit).
        start_time: when the shape begins (s, >= 0).
    """

    #: False: ``reset`` draws nothing, every episode is the same signal (a vector env evaluates it once).
    #: Components without this attribute are treated as random.
    random = False

    def __init__(self, offset: float = 0.0, start_time: float = 0.0) -> None:
        self.offset = _check_finite("offset", offset)
        self.start_time = _check_finite("start_time", start_time)
        if self.start_time < 0:
            raise ValueError(f"start_time must be >= 0 s, got {start_time!r}")

    def reset(self, rng: np.random.Generator) -> None:
        """Deterministic signals have nothing to draw."""

    def evaluate(self, t: np.ndarray | float) -> Triple:
        """``(y, y', y'')`` at times ``t`` (s), each an array shaped like ``t``."""
        tau, active = self._shifted(np.asarray(t, dtype=float))
        return self._started(self._shape(tau), active, self.offset)

    def _shifted(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The shape's time τ = t - start_time (0 before the start) and where the signal has started."""
        tau = t - self.start_time
        active = tau >= 0.0
        return np.where(active, tau, 0.0), active

    @staticmethod
    def _started(shape: Triple, active: np.ndarray, offset: Any) -> Triple:
        """``(y, y', y'')`` from the shape's values: ``offset`` (and zero derivatives) before the start."""
        y, dy, ddy = shape
        return np.where(active, offset + y, offset), np.where(active, dy, 0.0), np.where(active, ddy, 0.0)

    def __call__(self, t: float) -> tuple[float, float, float]:
        """Scalar convenience: ``(y, y', y'')`` at one time ``t`` (s) as floats."""
        y, dy, ddy = self.evaluate(np.array([t]))
        return float(y[0]), float(dy[0]), float(ddy[0])

    def _shape(self, tau: np.ndarray) -> Triple:  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({fields})"


class CallableSignal(Signal):
    """Wrap a user function ``fn(t) -> value`` (t in s). Derivatives are taken as 0 unless ``derivative``
    functions are given. ``fn`` may be vectorised (it is tried on the whole array first)."""

    def __init__(
        self,
        fn: Callable[[Any], Any],
        derivative: Callable[[Any], Any] | None = None,
        second_derivative: Callable[[Any], Any] | None = None,
    ) -> None:
        super().__init__(0.0, 0.0)
        for name, f in (("fn", fn), ("derivative", derivative), ("second_derivative", second_derivative)):
            if f is not None and not callable(f):
                raise TypeError(f"{name} must be callable as f(t) with t in seconds, got {type(f).__name__}")
        self.fn, self.derivative, self.second_derivative = fn, derivative, second_derivative

    @staticmethod
    def _apply(f: Callable[[Any], Any] | None, tau: np.ndarray) -> np.ndarray:
        if f is None:
            return np.zeros_like(tau)
        try:
            out = np.asarray(f(tau), dtype=float)
            if out.shape != tau.shape:
                raise ValueError
        except Exception:  # not vectorised: fall back to one call per time
            out = np.array([float(f(float(x))) for x in tau.ravel()]).reshape(tau.shape)
        if not np.all(np.isfinite(out)):
            raise ValueError("user signal function returned NaN or inf; it must return finite values")
        return out

    def _shape(self, tau: np.ndarray) -> Triple:
        return self._apply(self.fn, tau), self._apply(self.derivative, tau), self._apply(self.second_derivative, tau)


class SignalRegistry:
    """Name → factory map, so users can register their own signals next to the built-ins."""

    def __init__(self, kind: str, entries: dict[str, Callable[..., SignalLike]]) -> None:
        self.kind = kind
        self._entries = dict(entries)

    def register(self, name: str, factory: Callable[..., SignalLike]) -> None:
        """Register ``factory(**kwargs) -> signal`` under ``name``; a name taken by another factory is a
        ``ValueError`` (:func:`mr_env.registry.check_name_free`)."""
        if not callable(factory):
            raise TypeError(f"{self.kind} factory for {name!r} must be callable")
        check_name_free(self.kind, name, self._entries.get(name), factory)
        self._entries[name] = factory

    def names(self) -> list[str]:
        return sorted(self._entries)

    def make(self, spec: str | SignalLike | Callable[[Any], Any], **kwargs: Any) -> SignalLike:
        """A signal from a registered name (with ``kwargs``), an instance, or a plain function of t."""
        if isinstance(spec, str):
            if spec not in self._entries:
                raise ValueError(f"unknown {self.kind} {spec!r}; accepted names: {', '.join(self.names())}")
            return self._entries[spec](**kwargs)
        if kwargs:
            raise ValueError(f"{self.kind} kwargs are only accepted with a {self.kind} name, not an instance")
        if isinstance(spec, SignalLike):
            return spec
        if callable(spec):
            return CallableSignal(spec)
        raise TypeError(
            f"{self.kind} must be one of {self.names()}, an object with reset(rng) and evaluate(t), "
            f"or a function of t; got {type(spec).__name__}"
        )
