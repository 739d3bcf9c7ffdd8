"""The agents shipped with the package (``agents/trained/``): their folders per env version, and their registration
as policies by name (``mrdamper evaluate --policies NAME``), done when this module is imported (importing
:mod:`agents` imports it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.folders import META_FILE, _is_agent_folder, _meta, agent_cost, residual_base, trained_env_id
from agents.policy import AgentPolicy, agent_env_kwargs
from controllers.registry import register_policy
from mr_env import ENV_VERSION, ENV_VERSIONS, env_id, env_version

#: the agents shipped with the package, one folder each (``mrdamper evaluate --policies NAME``), trained on the env's
#: newest version; those trained on an earlier version N under ``trained/vN/`` (:func:`shipped_folder`)
TRAINED = Path(__file__).resolve().parent / "trained"


def _trained_dir(version: int) -> Path:
    return TRAINED if version == ENV_VERSION else TRAINED / f"v{env_version(env_id(version))}"


def shipped_agents(version: int = ENV_VERSION) -> list[str]:
    """Names of the agents shipped for the env's ``version`` (folders holding an agent: :func:`shipped_folder`)."""
    where = _trained_dir(version)
    if not where.is_dir():
        return []
    return sorted(p.name for p in where.iterdir() if _is_agent_folder(p))


def shipped_folder(name: str, version: int = ENV_VERSION) -> Path:
    """The folder of the shipped agent ``name`` trained on the env's ``version`` (``ValueError`` naming the
    versions it is shipped for where it has none for this one)."""
    folder = _trained_dir(version) / name
    if not (folder / META_FILE).is_file():
        have = [env_id(v) for v in ENV_VERSIONS if (_trained_dir(v) / name / META_FILE).is_file()]
        raise ValueError(
            f"no shipped agent {name!r} trained on {env_id(version)}"
            + (f"; it is shipped for {', '.join(have)}" if have else f"; shipped: {', '.join(shipped_agents(version))}")
        )
    return folder


def rl_available() -> bool:
    """Whether Stable-Baselines3 (and torch) can be imported, without importing them."""
    import importlib.util

    return importlib.util.find_spec("stable_baselines3") is not None and importlib.util.find_spec("torch") is not None


def _shipped_builder(name: str, pinned: Path | None = None) -> Any:
    def build(env: Any) -> AgentPolicy:  # the agent of that name trained on the env's version (or the pinned folder)
        if pinned is not None:
            return AgentPolicy.load(pinned, env)
        config = getattr(getattr(env, "unwrapped", env), "config", None)
        version = env_version(config.env_id) if getattr(config, "env_id", None) else ENV_VERSION
        return AgentPolicy.load(shipped_folder(name, version), env)

    return build


def register_shipped(name: str, folder: Path, newest: bool, pinned: bool = False) -> None:
    """Register the agent in ``folder`` as the policy ``name`` (run in the version of the env it is given: its
    folder of that version under :data:`TRAINED`); ``newest``: trained on the newest version (then in the default
    set where SB3 and torch can be imported, unless its agent.json says ``"default_set": false``). A preview
    agent's entry carries the env arguments its input needs (``env_kwargs``: its offsets, :mod:`agents.preview`).
    ``pinned``: the policy loads ``folder`` itself in any env version (an agent folder outside :data:`TRAINED`)."""
    base, meta = residual_base(folder), _meta(folder)
    register_policy(
        name,
        _shipped_builder(name, folder if pinned else None),
        family="agents",
        # a family's further training seeds may opt out (agent.json "default_set": false): the main job's time
        default=rl_available() and newest and meta.get("default_set", True),
        description="shipped" if newest else f"shipped for {trained_env_id(meta)} only",
        cost=agent_cost(folder),
        pool=None if base == "none" else base,  # its residual base pools with that controller
        env_kwargs=agent_env_kwargs(meta) or None,  # a preview agent's env previews its offsets, a band agent's has it
    )


# every shipped agent is a policy by name
_newest = shipped_agents()
for _name in sorted({n for v in ENV_VERSIONS for n in shipped_agents(v)}):
    _folder = shipped_folder(_name, ENV_VERSION if _name in _newest else next(
        v for v in reversed(ENV_VERSIONS) if _name in shipped_agents(v)
    ))  # fmt: skip
    register_shipped(_name, _folder, _name in _newest)
