"""A trained agent as a policy with the controllers' ``predict`` protocol, on raw env observations.

:class:`AgentPolicy` bundles what an agent needs at evaluation exactly as in training: the SB3 model, the
VecNormalize observation statistics it was trained with, the residual base policy and the action repeat
(:mod:`agents.residual`). ``mrdamper evaluate --agent NAME=PATH`` loads one from a folder written by
``mrdamper train``; loading it into an env whose spaces or ``ts`` differ from the training env's is a
``ValueError``.

Nothing a folder holds runs as code by default: an agent loads from its ``agent.json`` (JSON) and ``actor.npz``
(NumPy arrays, read without pickle: the actor's MLP and VecNormalize's observation statistics), which give its
deterministic actions. The SB3 zip and ``vecnormalize.pkl`` are pickles, which run whatever code the file
carries when loaded; they load only when asked (``trust=True``, ``mrdamper evaluate --trust-pickle``), with a
:class:`PickleTrustWarning`. The stochastic actions, resuming training and agents the NumPy actor does not
cover (CrossQ, RecurrentPPO) need them.

The base policy's state and the action-repeat counters live inside the policy (one batch at a time, in the
order :func:`mr_env.rollout.run_policy` calls it); ``episode_start`` re-initialises rows.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from agents.residual import ActionComposer, make_base, make_history
from controllers.registry import register_policy
from mr_env import ENV_VERSION, ENV_VERSIONS, env_id, env_version

#: the files of a trained agent's folder
MODEL_FILE, STATS_FILE, META_FILE = "agent.zip", "vecnormalize.pkl", "agent.json"
#: the actor's MLP and observation statistics as NumPy arrays (:func:`write_actor`): a folder's deterministic actions
#: without importing torch or Stable-Baselines3 (which then load only if something else is asked of the model)
ACTOR_FILE = "actor.npz"
ACTOR_FORMAT = 1
#: the agents shipped with the package, one folder each (``mrdamper evaluate --policies NAME``), trained on the env's
#: newest version; those trained on an earlier version N under ``trained/vN/`` (:func:`shipped_folder`)
TRAINED = Path(__file__).resolve().parent / "trained"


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


def _is_agent_folder(folder: Path) -> bool:
    """Whether ``folder`` holds an agent: its :data:`META_FILE` and an :data:`ACTOR_FILE` or :data:`MODEL_FILE`."""
    return (folder / META_FILE).is_file() and ((folder / ACTOR_FILE).is_file() or (folder / MODEL_FILE).is_file())


def rl_available() -> bool:
    """Whether Stable-Baselines3 (and torch) can be imported, without importing them."""
    import importlib.util

    return importlib.util.find_spec("stable_baselines3") is not None and importlib.util.find_spec("torch") is not None


def _layers(modules: Any) -> list[tuple[str, Any]] | None:
    """An ``nn.Sequential`` (or a list of modules) of Linear / ReLU / Tanh / Identity / Flatten layers as NumPy
    steps; None if it holds anything else."""
    import torch.nn as nn

    steps: list[tuple[str, Any]] = []
    for m in modules:
        if isinstance(m, nn.Linear):
            w = m.weight.detach().numpy().astype(np.float32).T.copy()
            b = None if m.bias is None else m.bias.detach().numpy().astype(np.float32).copy()
            steps.append(("linear", (w, b)))
        elif isinstance(m, nn.ReLU):
            steps.append(("relu", None))
        elif isinstance(m, nn.Tanh):
            steps.append(("tanh", None))
        elif isinstance(m, nn.Sequential):
            inner = _layers(m)
            if inner is None:
                return None
            steps += inner
        elif not isinstance(m, (nn.Identity, nn.Flatten)):
            return None
    return steps


def _actor_steps(model: Any) -> tuple[list[tuple[str, Any]], bool] | None:
    """:func:`numpy_actor`'s layers of ``model`` and whether its output is clipped, or None."""
    try:
        import torch.nn as nn
    except ImportError:
        return None
    policy = getattr(model, "policy", None)
    name = type(model).__name__
    actor = getattr(model, "actor", None)
    if actor is not None and isinstance(getattr(actor, "mu", None), nn.Sequential):  # TD3: the actor's own tanh
        if getattr(actor, "features_extractor", None) is not None and list(actor.features_extractor.parameters()):
            return None
        steps = _layers(actor.mu)
        clip = False
    elif actor is not None and hasattr(actor, "latent_pi") and isinstance(getattr(actor, "mu", None), nn.Linear):
        if list(actor.features_extractor.parameters()) or getattr(actor, "use_sde", False):
            return None
        steps = _layers([actor.latent_pi, actor.mu, nn.Tanh()])  # SAC, TQC: tanh of the Gaussian's mean
        clip = False
    elif name == "PPO" and hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):
        if list(policy.features_extractor.parameters()) or getattr(policy, "use_sde", False):
            return None
        steps = _layers([policy.mlp_extractor.policy_net, policy.action_net])
        clip = True  # SB3 clips PPO's Gaussian mean to the action space
    else:
        return None
    if steps is None:
        return None
    return steps, clip


def _act_function(steps: list[tuple[str, Any]], clip: bool) -> Any:
    """The NumPy forward pass of an actor's layers ``steps`` (float32), clipped to [-1, 1] if ``clip``."""

    def act(obs: np.ndarray) -> np.ndarray:
        h = np.asarray(obs, dtype=np.float32)
        for kind, params in steps:
            if kind == "linear":
                h = h @ params[0]
                if params[1] is not None:
                    h += params[1]
            elif kind == "relu":
                np.maximum(h, 0.0, out=h)
            else:
                np.tanh(h, out=h)
        return np.clip(h, -1.0, 1.0) if clip else h

    return act


def numpy_actor(model: Any) -> Any | None:
    """The deterministic action of an SB3 MLP policy (TD3, SAC, TQC, PPO on a flat Box) as a NumPy function of
    normalised observations (n, d) -> (n, 1), the same numbers as ``model.predict(obs, deterministic=True)`` to
    float32 rounding without torch's per-call overhead; None for what it does not cover (CrossQ's batch
    renormalisation, recurrent policies, a feature extractor with parameters)."""
    found = _actor_steps(model)
    return None if found is None else _act_function(*found)


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_actor(folder: str | Path, model: Any, obs_rms: Any | None = None, clip_obs: float = 10.0,
                epsilon: float = 1e-8) -> Path | None:  # fmt: skip
    """Write :data:`ACTOR_FILE` in ``folder`` (beside its :data:`MODEL_FILE`, which must be written first): the
    actor's layers as float32 arrays (:func:`numpy_actor`'s) and VecNormalize's observation statistics, with the
    zip's SHA-256 so that a file left beside a replaced zip is not used. Returns its path, or None (nothing
    written, a previous file removed) for a model :func:`numpy_actor` does not cover."""
    folder = Path(folder)
    path = folder / ACTOR_FILE
    found = _actor_steps(model)
    if found is None:
        path.unlink(missing_ok=True)
        return None
    steps, clip = found
    arrays: dict[str, Any] = {
        "format": np.array(ACTOR_FORMAT),
        "zip_sha256": np.array(_sha256(folder / MODEL_FILE)),
        "kinds": np.array([kind for kind, _ in steps]),
        "clip": np.array(bool(clip)),
        "clip_obs": np.array(float(clip_obs)),
        "epsilon": np.array(float(epsilon)),
    }
    for j, (kind, params) in enumerate(steps):
        if kind == "linear":
            arrays[f"w{j}"] = params[0]
            if params[1] is not None:
                arrays[f"b{j}"] = params[1]
    if obs_rms is not None:
        arrays["obs_mean"], arrays["obs_var"] = np.asarray(obs_rms.mean), np.asarray(obs_rms.var)
    with path.open("wb") as f:
        np.savez(f, **arrays)
    return path


class ObsStats:
    """VecNormalize's observation statistics as read from an :data:`ACTOR_FILE`: ``mean``, ``var``."""

    def __init__(self, mean: np.ndarray, var: np.ndarray) -> None:
        self.mean, self.var = mean, var


def read_actor(folder: str | Path, trust: bool = False) -> tuple[Any, ObsStats | None, float, float] | None:
    """The folder's :data:`ACTOR_FILE` as ``(act, obs_rms, clip_obs, epsilon)`` (``act`` as :func:`numpy_actor`'s),
    read without pickle (:func:`mr_env.safety.read_npz`); None if there is none. A file written for another zip
    than the folder's is a ``ValueError``, or with ``trust`` (the zip may then be loaded instead) None and a
    warning. A file that is not an actor file is a ``ValueError`` that says so."""
    found = read_actor_layers(folder, trust)
    if found is None:
        return None
    steps, clip, stats, clip_obs, epsilon = found
    return _act_function(steps, clip), stats, clip_obs, epsilon


def read_actor_layers(
    folder: str | Path, trust: bool = False
) -> tuple[list[tuple[str, Any]], bool, ObsStats | None, float, float] | None:
    """:func:`read_actor`'s file as its layers: ``(steps, clip, obs_rms, clip_obs, epsilon)``, ``steps`` a list of
    ``("linear", (w (in, out), b))``, ``("relu", None)`` or ``("tanh", None)``."""
    from mr_env.safety import read_npz

    folder = Path(folder)
    path = folder / ACTOR_FILE
    if not path.is_file():
        return None
    try:
        d = read_npz(path)
        if int(d["format"]) != ACTOR_FORMAT:
            raise ValueError(f"format {int(d['format'])}, this version reads {ACTOR_FORMAT}")
        steps: list[tuple[str, Any]] = []
        for j, kind in enumerate(d["kinds"].tolist()):
            if kind == "linear":
                w, b = d[f"w{j}"], d.get(f"b{j}")
                if w.dtype != np.float32 or w.ndim != 2 or (b is not None and b.shape != (w.shape[1],)):
                    raise ValueError(f"layer {j}: weights {w.dtype} {w.shape}, bias {None if b is None else b.shape}")
                steps.append((kind, (w, b)))
            elif kind in ("relu", "tanh"):
                steps.append((kind, None))
            else:
                raise ValueError(f"layer {j}: unknown kind {kind!r} (linear, relu, tanh)")
        dims = [p[0].shape for k, p in steps if k == "linear"]
        if not dims or any(a[1] != b[0] for a, b in zip(dims[:-1], dims[1:], strict=True)):
            raise ValueError(f"layer shapes {dims} do not chain")
        stats = ObsStats(d["obs_mean"], d["obs_var"]) if "obs_mean" in d else None
        if stats is not None and not (stats.mean.shape == stats.var.shape == (dims[0][0],)):
            raise ValueError(f"observation statistics {stats.mean.shape}, {stats.var.shape} for {dims[0][0]} inputs")
        digest, clip = str(d["zip_sha256"]), bool(d["clip"])
        clip_obs, epsilon = float(d["clip_obs"]), float(d["epsilon"])
    except (OSError, ValueError, KeyError, TypeError, EOFError) as exc:
        raise ValueError(
            f"{path} is not an actor file ({exc}); rewrite it from the folder's {MODEL_FILE} with "
            f"python -m agents.ship --actor-files --trust-pickle {folder} (or delete it and load the zip with "
            f"{TRUST_HINT})"
        ) from None
    if (folder / MODEL_FILE).is_file() and digest != _sha256(folder / MODEL_FILE):
        rewrite = f"rewrite it with python -m agents.ship --actor-files --trust-pickle {folder}"
        if not trust:
            raise ValueError(
                f"{path} was written for another {MODEL_FILE} than the folder's: refused ({rewrite}, or load the "
                f"zip instead with {TRUST_HINT})"
            )
        import warnings

        warnings.warn(f"{path} was written for another {MODEL_FILE}: ignored (the agent loads from {MODEL_FILE}; "
                      f"{rewrite})", stacklevel=2)  # fmt: skip
        return None
    return steps, clip, stats, clip_obs, epsilon


class AgentPolicy:
    """An SB3 model as a ``predict(obs, state, episode_start, deterministic)`` policy on raw observations.

    Args:
        model: the SB3 algorithm (its ``predict``).
        obs_rms: VecNormalize's observation statistics (``mean``, ``var``) or None; ``clip_obs``, ``epsilon`` as
            VecNormalize's.
        base: the residual base policy or None; residual_scale: the correction's bound.
        action_repeat: env steps per agent action.
        history: observations the agent sees at once; history_stride: env steps between two of them;
            history_encoding: ``"raw"`` or ``"diff"``; history_rate: ``"env"`` (pushed at every env step, as
            :class:`agents.envs.AgentVecEnv` does in training) or ``"decision"`` (agents trained before it).

    A recurrent model (sb3-contrib's RecurrentPPO) keeps its LSTM state here, per row, reset at episode starts.
    """

    def __init__(
        self,
        model: Any,
        obs_rms: Any | None = None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        base: Any | None = None,
        residual_scale: float = 0.3,
        action_repeat: int = 1,
        metadata: dict[str, Any] | None = None,
        history: int = 1,
        history_stride: int = 1,
        history_encoding: str = "raw",
        history_rate: str = "env",
    ) -> None:
        self.model, self.obs_rms, self.clip_obs, self.epsilon = model, obs_rms, float(clip_obs), float(epsilon)
        self._composer: ActionComposer | None = None
        self._base, self.residual_scale, self.action_repeat = base, float(residual_scale), int(action_repeat)
        self.history, self.history_stride = int(history), int(history_stride)
        self.history_encoding, self.history_rate = history_encoding, history_rate
        make_history(1, 1, self.history, self.history_stride, history_encoding, history_rate)  # checks them
        self.recurrent = type(model).__name__ == "RecurrentPPO"
        #: NumPy inference of the model's MLP (None: through SB3's predict); the training loop's live model
        #: changes under it, so only a loaded agent (``load``) uses it
        self.fast: Any = None
        self._lstm: Any = None
        self._history: Any = None
        self.metadata = dict(metadata or {})
        self._count = np.zeros(0, dtype=int)
        self._held = np.zeros((0, 1), dtype=np.float32)
        self._row_block: int | None = None

    @property
    def base(self) -> Any | None:
        """The residual base policy (None: none)."""
        return self._base

    # -- what a batch harness may ask (controllers.base.BatchPolicy) ---------------------------------------
    def residual_base(self) -> tuple[str, Any] | None:
        """The residual base's registered name (``agent.json``'s ``residual``) and the base, or None."""
        return None if self._base is None else (str(self.metadata.get("residual", "")), self._base)

    def use_base(self, policy: Any) -> None:
        """Run ``policy`` as the residual base from now on (a batch's pooled stand-in for the same controller);
        every row starts afresh at the next :meth:`predict`."""
        if self._base is None:
            raise ValueError("use_base: this agent has no residual base to replace")
        self._base = policy
        self._composer = None

    def infer_in_blocks(self, rows: int | None) -> None:
        """Infer every block of ``rows`` consecutive rows on its own (None: the whole batch at once): a matrix
        product's rounding depends on how many rows it has, so a batch of several envs' rows (``mrdamper
        evaluate``) infers each env's block on its own and every row gets the numbers its env alone gives."""
        if rows is not None and (int(rows) != rows or rows < 1):
            raise ValueError(f"infer_in_blocks: rows must be a positive whole number or None, got {rows!r}")
        self._row_block = None if rows is None else int(rows)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """VecNormalize's observation normalisation (none without statistics)."""
        if self.obs_rms is None:
            return obs
        z = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | bool | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """The env action for the raw observation(s) ``(8,)`` or ``(n, 8)``; returns ``(action, None)``."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        obs = obs.reshape(-1, obs.shape[-1])
        n = obs.shape[0]
        start = np.ones(n, dtype=bool) if episode_start is None else np.asarray(episode_start, bool).reshape(n)
        if self._composer is None or self._composer.n != n:
            self._composer = ActionComposer(n, self.base, self.residual_scale)
            self._history = make_history(
                n, obs.shape[1] + self._composer.extra_obs, self.history, self.history_stride,
                self.history_encoding, self.history_rate,
            )  # fmt: skip
            self._count, self._held = np.zeros(n, dtype=int), np.zeros((n, 1), dtype=np.float32)
            self._lstm = None
            start = np.ones(n, dtype=bool)
        composer = self._composer
        composer.episode_start(start)
        self._count[start] = 0
        seen = composer.observe(obs)
        act = self._count % self.action_repeat == 0  # rows whose agent acts at this env step
        if self.history_rate == "env":
            stacked = self._history.push(seen, starts=start)
        if act.any():
            if self.history_rate != "env":
                stacked = self._history.push(seen, rows=act, starts=start)
            self._held[act] = self._act(self.normalize(stacked), act, start, deterministic)[act]
        self._count += 1
        action = composer.compose(self._held)
        return (action[0] if single else action), None

    def _act(self, obs: np.ndarray, act: np.ndarray, start: np.ndarray, deterministic: bool) -> np.ndarray:
        """The model's actions (n, 1) for the normalised stacked ``obs``; a recurrent model's state advances
        for the rows in ``act`` only."""
        n = obs.shape[0]
        if not self.recurrent:
            if self.fast is not None and deterministic:
                infer = self.fast
            else:
                infer = lambda o: self.model.predict(o, deterministic=deterministic)[0]  # noqa: E731
            b = self._row_block or n
            if infer is self.fast and b < n and n % b == 0:
                # the blocks as one stacked product: each block is its own matrix product (the numbers of a
                # separate call), without a Python call per block
                return np.asarray(infer(obs.reshape(n // b, b, obs.shape[-1])), dtype=np.float32).reshape(n, 1)
            blocks = [np.asarray(infer(obs[i : i + b]), dtype=np.float32).reshape(-1, 1) for i in range(0, n, b)]
            return blocks[0] if len(blocks) == 1 else np.concatenate(blocks)
        a, state = self.model.predict(obs, state=self._lstm, episode_start=start, deterministic=deterministic)
        if self._lstm is None or act.all():
            self._lstm = state
        else:
            keep = act[None, :, None]
            self._lstm = tuple(np.where(keep, new, old) for new, old in zip(state, self._lstm, strict=True))
        return np.asarray(a, dtype=np.float32).reshape(n, 1)

    @classmethod
    def load(cls, path: str | Path, env: Any, trust: bool = False) -> AgentPolicy:
        """The agent in folder ``path`` (``mrdamper train --out``), checked against ``env`` (its ``ts``, its
        observation and action spaces); the residual base is rebuilt from ``env``.

        By default from ``agent.json`` and ``actor.npz`` alone, without pickle (the deterministic actions); a
        folder without ``actor.npz`` is a ``ValueError`` that says how to opt in. ``trust=True`` lets its
        ``agent.zip`` and ``vecnormalize.pkl`` load through pickle (which runs the code they carry: only for a
        folder you trust), as the stochastic actions and other uses of :attr:`model` need."""
        folder = agent_folder(path)
        meta_path = folder / META_FILE
        try:
            meta = json.loads(meta_path.read_text())
            algo, ts = meta["algo"], float(meta["ts"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{meta_path}: not an agent description ({exc})") from None
        u = getattr(env, "unwrapped", env)
        check_env_version(folder, meta, env)
        if not math.isclose(float(u.ts), ts, rel_tol=1e-9):
            raise ValueError(f"agent {folder} was trained at ts = {ts:g} s, the env runs at ts = {u.ts:g} s")
        single_obs = getattr(env, "single_observation_space", None) or env.observation_space
        single_act = getattr(env, "single_action_space", None) or env.action_space
        if list(meta.get("env_observation_shape", [])) != list(single_obs.shape) or list(
            meta.get("env_action_shape", [])
        ) != list(single_act.shape):
            raise ValueError(
                f"agent {folder} was trained on observations {meta.get('env_observation_shape')} and actions "
                f"{meta.get('env_action_shape')}, this env has {list(single_obs.shape)} and {list(single_act.shape)}"
            )
        actor = read_actor(folder, trust)
        if actor is None:
            _check_loadable(folder, trust)
            model = load_model(folder, algo, trust)
            obs_rms, clip_obs, eps = read_stats(folder, trust)
            fast = numpy_actor(model)
        else:
            algorithm_name(algo)
            fast, obs_rms, clip_obs, eps = actor
            model = _ZipModel(folder, algo, trust)
        base = make_base(meta.get("residual", "none"), env)
        # agents written before the env-rate history pushed it at their decisions (no "history_rate" key)
        policy = cls(
            model, obs_rms, clip_obs, eps, base, meta.get("residual_scale", 0.3), meta.get("action_repeat", 1), meta,
            meta.get("history", 1), meta.get("history_stride", 1), meta.get("history_encoding", "raw"),
            meta.get("history_rate", "decision"),
        )  # fmt: skip
        policy.fast = fast
        return policy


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


class AgentFolder:
    """A ``mrdamper train`` output folder, loaded per env by :meth:`load_for` (``mrdamper evaluate --agent``);
    ``trust`` as :meth:`AgentPolicy.load`'s."""

    def __init__(self, path: str | Path, trust: bool = False) -> None:
        self.path, self.trust = agent_folder(path), bool(trust)
        _check_loadable(self.path, self.trust)  # at once, not in an evaluation process

    def load_for(self, env: Any) -> AgentPolicy:
        return AgentPolicy.load(self.path, env, self.trust)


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


def _shipped_builder(name: str) -> Any:
    def build(env: Any) -> AgentPolicy:  # the agent of that name trained on the env's version
        config = getattr(getattr(env, "unwrapped", env), "config", None)
        version = env_version(config.env_id) if getattr(config, "env_id", None) else ENV_VERSION
        return AgentPolicy.load(shipped_folder(name, version), env)

    return build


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


# every shipped agent is a policy by name, run in the version of the env it is given; those trained on the newest
# version are in the default set where SB3 and torch can be imported
_newest = shipped_agents()
for _name in sorted({n for v in ENV_VERSIONS for n in shipped_agents(v)}):
    _folder = shipped_folder(_name, ENV_VERSION if _name in _newest else next(
        v for v in reversed(ENV_VERSIONS) if _name in shipped_agents(v)
    ))  # fmt: skip
    _base = residual_base(_folder)
    register_policy(
        _name,
        _shipped_builder(_name),
        family="agents",
        default=rl_available() and _name in _newest,
        description="shipped" if _name in _newest else f"shipped for {trained_env_id(_meta(_folder))} only",
        cost=agent_cost(_folder),
        pool=None if _base == "none" else _base,  # its residual base pools with that controller
    )
