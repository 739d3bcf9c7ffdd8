"""The policy registry: every family registers from its own layer; names, defaults and errors."""

from __future__ import annotations

import gymnasium as gym
import pytest

import agents  # noqa: F401  (registers the shipped agents)
from controllers import CascadePolicy, ConstantCurrentPolicy
from controllers.registry import _REGISTRY, make_policy, policy_entry, policy_names, register_policy
from mr_env import ENV_ID


@pytest.fixture
def scratch():
    """Registrations made by a test are removed after it."""
    before = dict(_REGISTRY)
    yield
    _REGISTRY.clear()
    _REGISTRY.update(before)


def test_families_register_their_policies():
    assert policy_names(family="controllers", default=True) == [
        "cascade", "clipped-optimal", "inverse", "pid", "passive-off", "passive-on",
    ]  # fmt: skip
    extra = ["cascade-adaptive", "cascade-paper", "mpc", "mpc-causal"]
    assert policy_names(default=False, family="controllers") == extra
    assert policy_names(family="limits") == ["oracle"] and policy_entry("oracle").bound
    shipped = policy_names(family="agents")
    assert {"dagger", "residual-td3"} <= set(shipped)
    assert policy_entry("dagger").family == "agents"
    env = gym.make(ENV_ID, duration=0.005)
    assert isinstance(make_policy("cascade", env), CascadePolicy)
    on = make_policy("passive-on", env)
    assert isinstance(on, ConstantCurrentPolicy)


def test_register_by_call_and_decorator(scratch):
    register_policy("test-off", lambda env: ConstantCurrentPolicy.from_env(env, 0.0), family="tests", default=False)

    @register_policy("test-cascade", family="tests", default=False)
    class Mine(CascadePolicy):
        pass

    assert Mine.__name__ == "Mine"  # the decorator returns the class unchanged
    env = gym.make(ENV_ID, duration=0.005)
    assert isinstance(make_policy("test-cascade", env), Mine)  # a class is built by its from_env
    assert policy_names(family="tests") == ["test-off", "test-cascade"]
    assert "test-off" not in policy_names(default=True)


def test_registry_errors(scratch):
    accepted = "accepted: cascade, cascade-adaptive, cascade-paper, clipped-optimal"
    with pytest.raises(ValueError, match=rf"unknown policy 'nope'; {accepted}"):
        make_policy("nope", None)
    with pytest.raises(ValueError, match="'cascade' is already registered"):
        register_policy("cascade", lambda env: None, family="tests")
    with pytest.raises(ValueError, match="without ','"):
        register_policy("a,b", lambda env: None, family="tests")
    with pytest.raises(TypeError, match="must be callable"):
        register_policy("x", 3, family="tests")  # type: ignore[arg-type]
    register_policy("cascade", CascadePolicy.from_env, family="controllers")  # the same builder again: a reload


def _factory_a(**kwargs):
    return None


def _factory_b(**kwargs):
    return None


def _registries():
    """Every registry of the project by (its kind in the error, register(name, obj), remove(name))."""
    from mr_env.plants import base as plants
    from mr_env.plants import model_file
    from mr_env.signals.disturbances import DISTURBANCES
    from mr_env.signals.excitation_registry import EXCITATIONS
    from mr_env.signals.references import REFERENCES
    from mrdamper import table_catalogue

    def signal(registry):
        return registry.register, lambda name: registry._entries.pop(name)

    return {
        "policy": (lambda n, f: register_policy(n, f, family="tests", default=False), _REGISTRY.pop),
        "plant": (plants.register_plant, plants._PLANTS.pop),
        "reference": signal(REFERENCES),
        "disturbance": signal(DISTURBANCES),
        "excitation": signal(EXCITATIONS),
        "model file format": (model_file.register_format, model_file._FORMATS.pop),
        "table": (lambda n, f: table_catalogue.register_table(n, "docs/results/x.json")(f), table_catalogue.TABLES.pop),
    }


@pytest.mark.parametrize("kind", list(_registries()))
def test_every_registry_refuses_a_taken_name_and_takes_the_same_object_again(kind):
    register, remove = _registries()[kind]
    name = "test-taken-name"
    register(name, _factory_a)
    try:
        register(name, _factory_a)  # the same object again (a module reloaded): allowed
        with pytest.raises(ValueError, match=rf"{kind} '{name}' is already registered \(.*_factory_a\)"):
            register(name, _factory_b)
        with pytest.raises(ValueError, match="already registered"):
            register(name, lambda **kw: None)
    finally:
        remove(name)


def test_two_lambdas_are_two_objects():
    from mr_env.registry import check_name_free

    first, second = (lambda: 1), (lambda: 2)
    check_name_free("thing", "x", first, first)
    with pytest.raises(ValueError, match="thing 'x' is already registered"):
        check_name_free("thing", "x", first, second)  # one place in one module, yet not the same
    check_name_free("thing", "x", None, second)  # a free name
