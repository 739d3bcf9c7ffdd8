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
:class:`agents.folders.PickleTrustWarning`. The stochastic actions, resuming training and agents the NumPy actor
does not cover (CrossQ, RecurrentPPO) need them. The folder's files, its checks and its pickles are
:mod:`agents.folders`; the NumPy actor :mod:`agents.actor`; the shipped agents :mod:`agents.shipped`.

The base policy's state and the action-repeat counters live inside the policy (one batch at a time, in the
order :func:`mr_env.rollout.run_policy` calls it); ``episode_start`` re-initialises rows.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from agents.actor import numpy_actor, read_actor
from agents.folders import (
    META_FILE,
    _check_loadable,
    _ZipModel,
    agent_folder,
    algorithm_name,
    check_env_version,
    load_model,
    read_stats,
)
from agents.preview import PreviewInput, agent_preview, preview_env_kwargs
from agents.residual import ActionComposer, make_base, make_history

#: the env arguments of the observation's opt-in band entries (:mod:`mr_env.nominal_band`), recorded in the
#: ``agent.json`` of an agent whose input has them
BAND_KWARGS = ("band_observation", "band_model")


def agent_env_kwargs(meta: dict[str, Any]) -> dict[str, Any]:
    """The env arguments the agent described by ``meta`` (its ``agent.json``) needs beyond the scenario's: a
    preview agent's (:func:`agents.preview.preview_env_kwargs`) and the band entries' where its input has them
    (``PolicyEntry.env_kwargs``; ``{}`` for an agent of the 8 plain entries)."""
    return {**preview_env_kwargs(meta), **{k: meta[k] for k in BAND_KWARGS if meta.get(k) is not None}}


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
        preview: the agent's :class:`agents.preview.PreviewInput` in the env it runs in (None: no preview): the
            history takes the env's base entries and the preview at the agent's offsets is appended once.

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
        preview: PreviewInput | None = None,
    ) -> None:
        self.preview = preview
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
        """The env action for the raw observation(s) ``(d,)`` or ``(n, d)`` (the env's ``d`` entries: 8, and a
        preview agent's env's preview); returns ``(action, None)``."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        obs = obs.reshape(-1, obs.shape[-1])
        n = obs.shape[0]
        whole, obs = obs, (obs if self.preview is None else self.preview.base(obs))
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
            if self.preview is not None:
                stacked = self.preview.append(stacked, whole)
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
        spec = agent_preview(meta)
        preview = None if spec is None else PreviewInput.from_env(env, *spec)
        shape = list(single_obs.shape) if preview is None else [preview.base_dim]  # the entries its history takes
        if list(meta.get("env_observation_shape", [])) != shape or list(meta.get("env_action_shape", [])) != list(
            single_act.shape
        ):
            raise ValueError(
                f"agent {folder} was trained on observations {meta.get('env_observation_shape')} and actions "
                f"{meta.get('env_action_shape')}, this env has {shape} and {list(single_act.shape)}"
                + ("" if preview is None else " (its entries beside the preview)")
                + (f"; its input has the band entries: make the env with {agent_env_kwargs(meta)}"
                   if meta.get("band_observation") else "")
            )  # fmt: skip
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
            meta.get("history_rate", "decision"), preview,
        )  # fmt: skip
        policy.fast = fast
        return policy


class AgentFolder:
    """A ``mrdamper train`` output folder, loaded per env by :meth:`load_for` (``mrdamper evaluate --agent``);
    ``trust`` as :meth:`AgentPolicy.load`'s."""

    def __init__(self, path: str | Path, trust: bool = False) -> None:
        self.path, self.trust = agent_folder(path), bool(trust)
        _check_loadable(self.path, self.trust)  # at once, not in an evaluation process

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env arguments the agent needs beyond the scenario's (a preview agent's ``preview``, the band
        entries' ``band_observation``; ``{}`` otherwise: :func:`agent_env_kwargs`): ``mrdamper evaluate`` makes its
        env with them, as it does a registered policy's."""
        return agent_env_kwargs(json.loads((self.path / META_FILE).read_text()))

    def load_for(self, env: Any) -> AgentPolicy:
        return AgentPolicy.load(self.path, env, self.trust)
