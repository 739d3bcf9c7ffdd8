"""An agent folder (``mrdamper train --out``): its files, what its ``agent.json`` says (the env version it was
trained on, its residual base, its cost), the algorithms by name, and loading its pickles (the SB3 zip,
``vecnormalize.pkl``), which runs only when trusted (:func:`refuse_untrusted`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mr_env import env_id, env_version

#: the files of a trained agent's folder
MODEL_FILE, STATS_FILE, META_FILE = "agent.zip", "vecnormalize.pkl", "agent.json"
#: the actor's MLP and observation statistics as NumPy arrays (:func:`agents.actor.write_actor`): a folder's
#: deterministic actions without importing torch or Stable-Baselines3 (which then load only if something else is
#: asked of the model)
ACTOR_FILE = "actor.npz"
#: how to opt in to loading a pickle (the SB3 zip, vecnormalize.pkl), for error messages
TRUST_HINT = "trust=True (mrdamper evaluate --trust-pickle)"


class PickleTrustWarning(UserWarning):
    """A file is being loaded through pickle on request (``trust=True``): that runs the code it carries."""


def refuse_untrusted(trust: bool, what: str, opt_in: str = TRUST_HINT) -> None:
    """Before loading ``what`` through pickle: a ``ValueError`` that says so and how to opt in (``opt_in``)
    unless ``trust``; with ``trust``, a :class:`PickleTrustWarning` that loading it runs its code."""
    if not trust:
        raise ValueError(
            f"{what} loads through pickle, which runs any code the file carries: refused by default; if you trust "
            f"where it came from, opt in with {opt_in}"
        )
    import warnings

    warnings.warn(
        f"loading {what} through pickle (trusted on request): this runs the code the file carries",
        PickleTrustWarning,
        stacklevel=3,
    )


def _is_agent_folder(folder: Path) -> bool:
    """Whether ``folder`` holds an agent: its :data:`META_FILE` and an :data:`ACTOR_FILE` or :data:`MODEL_FILE`."""
    return (folder / META_FILE).is_file() and ((folder / ACTOR_FILE).is_file() or (folder / MODEL_FILE).is_file())


def trained_env_id(meta: dict[str, Any]) -> str:
    """The env id an agent was trained on (its ``agent.json``'s ``env_id``; agents written before versions were
    recorded were trained on ``MRDamperForceTracking-v0``)."""
    return str(meta.get("env_id", env_id(0)))


def check_env_version(folder: str | Path, meta: dict[str, Any], env: Any) -> None:
    """``ValueError`` unless ``env`` (wrapped or not, single or vector) is the env version the agent was trained on:
    the versions' observations mean different things (v0 observes the true plant's band, v1 the raw reference)."""
    trained = trained_env_id(meta)
    config = getattr(getattr(env, "unwrapped", env), "config", None)
    here = getattr(config, "env_id", None)
    if here is not None and here != trained:
        raise ValueError(
            f"agent {folder} was trained on {trained} and cannot run on {here}: the versions' observations differ "
            f"({env_id(0)} observes the feasible reference, clipped to the true plant's band, and its central "
            f"differences; {env_id(1)} the raw reference and its backward differences). Make the env with "
            f"gym.make({trained!r}) (mrdamper evaluate --env-version {env_version(trained)}), or retrain the agent "
            f"on {here}"
        )


def agent_folder(path: str | Path) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it holds an agent (:data:`META_FILE` and :data:`ACTOR_FILE` or
    :data:`MODEL_FILE`), else a ``ValueError`` that says what is missing."""
    folder = Path(path)
    if not _is_agent_folder(folder):
        raise ValueError(
            f"{folder} is not an agent folder: it needs {META_FILE} and {ACTOR_FILE} (or {MODEL_FILE}) "
            "(mrdamper train writes them)"
        )
    return folder


def _check_loadable(folder: Path, trust: bool) -> None:
    """A ``ValueError`` that says how to opt in for an agent folder without :data:`ACTOR_FILE`, unless ``trust``."""
    if not trust and not (folder / ACTOR_FILE).is_file():
        raise ValueError(
            f"agent {folder} has no {ACTOR_FILE} (written before it, or a model the NumPy actor does not cover: "
            f"CrossQ, RecurrentPPO): it loads only from {MODEL_FILE} and {STATS_FILE}, which load through pickle "
            f"and run any code the folder carries; if you trust where it came from, opt in with {TRUST_HINT}, or "
            f"write its {ACTOR_FILE} once with python -m agents.ship --actor-files --trust-pickle {folder}"
        )


def load_model(folder: Path, algo: str, trust: bool = False, opt_in: str = TRUST_HINT) -> Any:
    """The SB3 model in ``folder``'s :data:`MODEL_FILE`, only with ``trust`` (:func:`refuse_untrusted`; ``opt_in``
    is how its error says to opt in); a clear error for a file SB3 cannot load."""
    path = Path(folder) / MODEL_FILE
    cls_ = algorithm(algo)
    if not path.is_file():
        raise ValueError(f"agent {folder} has no {MODEL_FILE}: only its deterministic actions ({ACTOR_FILE}) load")
    refuse_untrusted(trust, f"the SB3 model {path}", opt_in)
    try:
        return cls_.load(path, device="cpu")
    except Exception as exc:  # SB3 raises many kinds for a corrupt zip
        raise ValueError(f"cannot load {path} as {algo} ({exc})") from None


def read_stats(folder: str | Path, trust: bool = False, opt_in: str = TRUST_HINT) -> tuple[Any | None, float, float]:
    """VecNormalize's ``(obs_rms, clip_obs, epsilon)`` from ``folder``'s :data:`STATS_FILE` (None, 10, 1e-8
    without one), a pickle: only with ``trust`` (:func:`refuse_untrusted`)."""
    path = Path(folder) / STATS_FILE
    if not path.is_file():
        return None, 10.0, 1e-8
    refuse_untrusted(trust, f"the observation statistics {path}", opt_in)
    import pickle

    try:
        with path.open("rb") as f:
            stats = pickle.load(f)  # noqa: S301 (SB3's VecNormalize.save, written by mrdamper train)
        return stats.obs_rms, float(stats.clip_obs), float(stats.epsilon)
    except Exception as exc:
        raise ValueError(f"cannot read the observation statistics {path} ({exc})") from None


class _ZipModel:
    """An agent folder's SB3 model, loaded from its zip at the first use of an attribute (with an
    :data:`ACTOR_FILE`, the deterministic actions need none); without ``trust`` that use is a ``ValueError``
    that says what needs the zip and how to opt in."""

    def __init__(self, folder: Path, algo: str, trust: bool = False) -> None:
        self._folder, self._algo, self._trust, self._model = folder, algo, trust, None

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        if self._model is None:
            if not self._trust:
                raise ValueError(
                    f"agent {self._folder} was loaded without pickle ({ACTOR_FILE}: its deterministic actions only); "
                    f"its SB3 model (model.{name}: e.g. the stochastic actions, deterministic=False) is in "
                    f"{MODEL_FILE}, which loads through pickle and runs any code the folder carries: if you trust "
                    f"where it came from, load the agent with {TRUST_HINT}"
                )
            self._model = load_model(self._folder, self._algo, self._trust)
        return getattr(self._model, name)


ALGORITHMS = ("sac", "td3", "ppo", "tqc", "crossq", "recurrentppo")
#: the algorithms sb3-contrib provides (the rest are Stable-Baselines3's)
CONTRIB = {"tqc": "TQC", "crossq": "CrossQ", "recurrentppo": "RecurrentPPO"}


def algorithm_name(name: str) -> str:
    """``name`` lower-cased if it is one of :data:`ALGORITHMS` (nothing imported), else a ``ValueError``."""
    key = str(name).lower()
    if key not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; accepted: {', '.join(ALGORITHMS)}")
    return key


def algorithm(name: str) -> Any:
    """The SB3 (or sb3-contrib: TQC, CrossQ, RecurrentPPO) algorithm class for ``name`` (case-insensitive)."""
    key = algorithm_name(name)
    if key in CONTRIB:
        try:
            import sb3_contrib
        except ImportError:
            raise ValueError(f"algorithm {key!r} needs sb3-contrib: pip install sb3-contrib") from None
        cls = getattr(sb3_contrib, CONTRIB[key], None)
        if cls is None:
            raise ValueError(f"algorithm {key!r} needs a newer sb3-contrib (has {sb3_contrib.__version__})")
        return cls
    import stable_baselines3 as sb3

    return getattr(sb3, key.upper())


def residual_base(folder: str | Path) -> str:
    """The residual base (``"none"``, ``"cascade"``, ``"pid"``) of the agent in ``folder``, from its description."""
    return str(_meta(folder).get("residual", "none"))


def agent_cost(folder: str | Path) -> float:
    """The agent's rough compute per step for ``mrdamper evaluate --jobs``'s balance (a
    :attr:`controllers.registry.PolicyEntry.cost`): its MLP at every decision, 1 / action repeat of the steps, and
    the bookkeeping at every step (its base, pooled with others, is not counted)."""
    return 2.0 + 6.0 / max(int(_meta(folder).get("action_repeat", 1)), 1)


def _meta(folder: str | Path) -> dict[str, Any]:
    meta_path = Path(folder) / META_FILE
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{meta_path}: not an agent description ({exc})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: not an agent description (a JSON object)")
    return meta
