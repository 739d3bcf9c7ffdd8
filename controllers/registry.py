"""The registry of policies by name: what ``mrdamper evaluate --policies``, residual bases and benchmarks build.

Each policy family registers its policies from its own layer, in its own module: the model-based policies
in :mod:`controllers` (``cascade``, ``cascade-paper``, the baselines), the shipped RL agents in
:mod:`agents.shipped`. A new family adds one call (or decorator) next to its policy and the import of its
module in its package's ``__init__`` (so that importing the package registers it)::

    from controllers.registry import register_policy

    @register_policy("mpc", family="controllers", default=False, description="model-predictive control")
    class MpcPolicy(ObservationPolicy):
        @classmethod
        def from_env(cls, env): ...

A registered builder takes the env (single or vector env) the policy will run in and returns an object with
Stable-Baselines3's ``predict(obs, state, episode_start, deterministic)``; a class is registered by its
``from_env``. ``default=True`` puts the policy in ``mrdamper evaluate``'s default set.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from mr_env.registry import check_name_free

Builder = Callable[[Any], Any]
T = TypeVar("T")


@dataclass(frozen=True)
class PolicyEntry:
    """One registered policy: its name, builder (env -> policy), family, whether it is in the default set."""

    name: str
    build: Builder
    family: str
    default: bool
    description: str = ""
    #: env arguments the policy needs beyond the scenario's (e.g. ``{"preview": 200}``): the harness runs it in
    #: an env made with them
    env_kwargs: dict[str, Any] | None = None
    #: a non-causal bound (reported beside the controllers, never ranked as one)
    bound: bool = False
    #: rough compute per step relative to a stateless law (1): what ``mrdamper evaluate --jobs`` balances its
    #: processes by (a scheduling hint, not a measurement)
    cost: float = 1.0
    #: the controller pool the policy joins in a batch beside its class's own (:class:`mrdamper.pooling.PolicyPool`),
    #: or None: a residual agent's base (``"cascade"``); ``mrdamper evaluate --jobs`` keeps the policies of one pool
    #: in one process (a scheduling hint, as given)
    pool: str | None = None


_REGISTRY: dict[str, PolicyEntry] = {}


def register_policy(
    name: str,
    build: Builder | None = None,
    *,
    family: str,
    default: bool = True,
    description: str = "",
    env_kwargs: dict[str, Any] | None = None,
    bound: bool = False,
    cost: float = 1.0,
    pool: str | None = None,
) -> Any:
    """Register ``build`` (env -> policy, or a class with ``from_env``) under ``name``.

    Called with ``build`` it registers and returns the entry; without, it is a decorator that registers the
    decorated function or class and returns it unchanged. Registering a taken name with another builder is
    a ``ValueError`` (registering the same builder again, e.g. on a module reload, is allowed).
    """
    if not isinstance(name, str) or not name or any(c in name for c in ", ="):
        raise ValueError(f"a policy name must be a non-empty string without ',', ' ' or '=', got {name!r}")

    def add(obj: T) -> T:
        builder = getattr(obj, "from_env", obj) if isinstance(obj, type) else obj
        if not callable(builder):
            raise TypeError(f"policy {name!r}: the builder must be callable (env -> policy), got {obj!r}")
        old = _REGISTRY.get(name)
        check_name_free("policy", name, None if old is None else old.build, builder)
        if not (cost > 0):
            raise ValueError(f"policy {name!r}: cost must be a positive number, got {cost!r}")
        _REGISTRY[name] = PolicyEntry(
            name,
            builder,
            family,
            bool(default),
            description,
            dict(env_kwargs) if env_kwargs else None,
            bool(bound),
            float(cost),
            pool,
        )
        return obj

    if build is None:
        return add
    add(build)
    return _REGISTRY[name]


def policy_names(*, default: bool | None = None, family: str | None = None) -> list[str]:
    """Registered names in registration order; ``default``/``family`` select (None: all)."""
    return [
        e.name
        for e in _REGISTRY.values()
        if (default is None or e.default == default) and (family is None or e.family == family)
    ]


def policy_entry(name: str) -> PolicyEntry:
    """The entry of ``name``; ``ValueError`` listing the accepted names if there is none."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown policy {name!r}; accepted: {', '.join(policy_names())}") from None


def make_policy(name: str, env: Any) -> Any:
    """The registered policy ``name`` built for ``env`` (a single or vector env of the damper)."""
    return policy_entry(name).build(env)
