"""The env an agent trains on: the native vector env through :class:`mr_env.sb3.Sb3VecEnv`, with the residual
composition and the action repeat of :mod:`agents.residual`, and the training distribution.

The training distribution randomises what the evaluation varies (``training_env_kwargs``): plant variation
``"random"``, the reachable reference (random currents under the episode's motion), road excitation, and a
random multisine disturbance. A *mix* of configurations (``mrdamper train --env-kwargs '[{...}, {...}]'``)
splits the rows among them (:class:`ConcatVecEnv`): plants, reference kinds and excitations side by side in
one training batch. Evaluation always runs the env at its own ``ts``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

import mr_env
from agents.preview import PreviewInput
from agents.residual import DEFAULT_RESIDUAL_SCALE, ActionComposer, make_base, make_expert, make_history
from mr_env.sb3 import Sb3VecEnv

#: The default training scenario (see the module docstring); each key can be overridden.
TRAINING_ENV_KWARGS: dict[str, Any] = {
    "plant": "hammerstein",
    "reference": "reachable",
    "excitation": "road",
    "disturbance": "random_multisine",
    "plant_variation": "random",
    "duration": 0.5,
}


#: named training mixes (``mrdamper train --env-kwargs NAME``), each row configuration over
#: :data:`TRAINING_ENV_KWARGS` (random plant variation, random multisine δ, 0.5 s):
#:
#: * ``coverage`` — what the default evaluation asks, for one pure agent: both plants, reachable references and
#:   the paper's sine reference made feasible (its δ), on one of the paper's four sine tests or the road per
#:   episode (``excitation="mixed"``);
#: * ``rig-mismatch`` — where the cascade's model is wrong, for a residual agent: the rig and rigs with their
#:   Bouc–Wen parameters perturbed by ×[0.7, 1.3] per episode, mostly reachable references;
#: * ``model-mismatch`` — ``coverage`` with a perturbed rig beside each plant (a new damper per episode, none of
#:   which any model was fitted to), for a pure agent that has to hold up where the model is wrong;
#: * ``coverage-road`` — ``coverage`` whose sine-reference episodes run on the road half the time (the road 4 to 1
#:   against each of the paper's four sine tests, :data:`ROAD_WEIGHTS`) instead of a fifth: the rollouts of the
#:   gradient fine-tuning (docs/rl.md: the sine reference with road motion is where fine-tuning on ``coverage`` lost).
ROAD_WEIGHTS = [1, 1, 1, 1, 4]  # MixedExcitation's members: the paper's sine tests (0.052 … 0.524 m/s), the road
_COVERAGE: list[dict[str, Any]] = [
    {"reference": "reachable", "excitation": "mixed"},
    {"plant": "rig", "reference": "reachable", "excitation": "mixed"},
    {"reference": "sine", "excitation": "mixed", "disturbance": "paper"},
    {"plant": "rig", "reference": "sine", "excitation": "mixed", "disturbance": "paper"},
]
TRAINING_MIXES: dict[str, list[dict[str, Any]]] = {
    "coverage": _COVERAGE,
    "coverage-road": [
        {**c, "excitation_kwargs": {"weights": ROAD_WEIGHTS}} if c["reference"] == "sine" else c for c in _COVERAGE
    ],
    "rig-mismatch": [
        {"plant": "rig", "reference": "reachable", "excitation": "mixed"},
        {"plant": "rig", "reference": "reachable", "excitation": "mixed", "plant_kwargs": {"perturbation": 0.3}},
        {"plant": "rig", "reference": "reachable", "excitation": "mixed", "plant_kwargs": {"perturbation": 0.3}},
        {
            "plant": "rig",
            "reference": "sine",
            "excitation": "mixed",
            "disturbance": "paper",
            "plant_kwargs": {"perturbation": 0.3},
        },
    ],
    "model-mismatch": [
        {"reference": "reachable", "excitation": "mixed"},
        {"plant": "rig", "reference": "reachable", "excitation": "mixed"},
        {"plant": "rig", "reference": "reachable", "excitation": "mixed", "plant_kwargs": {"perturbation": 0.3}},
        {"reference": "sine", "excitation": "mixed", "disturbance": "paper"},
        {"plant": "rig", "reference": "sine", "excitation": "mixed", "disturbance": "paper"},
        {
            "plant": "rig",
            "reference": "sine",
            "excitation": "mixed",
            "disturbance": "paper",
            "plant_kwargs": {"perturbation": 0.3},
        },
    ],
}


def training_env_kwargs(**overrides: Any) -> dict[str, Any]:
    """:data:`TRAINING_ENV_KWARGS` updated with ``overrides``."""
    return {**TRAINING_ENV_KWARGS, **overrides}


def parse_env_kwargs(text: str) -> dict[str, Any] | list[dict[str, Any]]:
    """A JSON object (one configuration), a non-empty list of them (a mix sharing the rows) or the name of a
    mix in :data:`TRAINING_MIXES` (the ``--env-kwargs`` of ``mrdamper train`` and of the gradient fine-tuning);
    ``argparse.ArgumentTypeError`` otherwise."""
    if text in TRAINING_MIXES:
        return [dict(c) for c in TRAINING_MIXES[text]]
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"--env-kwargs must be a mix name ({', '.join(TRAINING_MIXES)}), a JSON object or a list of objects, "
            f"got {text!r} ({exc})"
        ) from None
    if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        return value
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(
            f"--env-kwargs must be a JSON object or a non-empty list of objects, got {text!r}"
        )
    return value


class ConcatVecEnv(VecEnv):
    """SB3 VecEnvs side by side as one, their rows concatenated in order (a training mix of configurations).

    ``seed(s)`` seeds row ``i`` of the whole batch with ``s + i``; the attribute methods map each requested
    index to its sub-env. The sub-envs must share the observation and action spaces."""

    def __init__(self, venvs: Sequence[VecEnv]) -> None:
        self.venvs = list(venvs)
        if not self.venvs:
            raise ValueError("ConcatVecEnv needs at least one VecEnv")
        first = self.venvs[0]
        for v in self.venvs[1:]:
            if v.observation_space != first.observation_space or v.action_space != first.action_space:
                raise ValueError(
                    "the configurations of a mix must share the observation and action spaces, got "
                    f"{first.observation_space}/{first.action_space} and {v.observation_space}/{v.action_space}"
                )
        starts = np.cumsum([0] + [v.num_envs for v in self.venvs])
        self._slices = [slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:], strict=True)]
        super().__init__(int(starts[-1]), first.observation_space, first.action_space)

    def _where(self, indices: Any) -> list[tuple[VecEnv, list[int]]]:
        """(sub-env, its local indices) for global ``indices``, in order."""
        out: list[tuple[VecEnv, list[int]]] = []
        for i in self._get_indices(indices):
            j = next(k for k, sl in enumerate(self._slices) if sl.start <= i < sl.stop)
            if not out or out[-1][0] is not self.venvs[j]:
                out.append((self.venvs[j], []))
            out[-1][1].append(i - self._slices[j].start)
        return out

    def reset(self) -> np.ndarray:
        obs = np.concatenate([v.reset() for v in self.venvs])
        self.reset_infos = [info for v in self.venvs for info in v.reset_infos]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        for v, sl in zip(self.venvs, self._slices, strict=True):
            v.step_async(actions[sl])

    def step_wait(self):
        results = [v.step_wait() for v in self.venvs]
        self.reset_infos = [info for v in self.venvs for info in v.reset_infos]
        obs, rewards, dones = (np.concatenate([r[j] for r in results]) for j in range(3))
        return obs, rewards, dones, [info for r in results for info in r[3]]

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        return [
            s
            for v, sl in zip(self.venvs, self._slices, strict=True)
            for s in v.seed(None if seed is None else seed + sl.start)
        ]

    def close(self) -> None:
        for v in self.venvs:
            v.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [x for v, local in self._where(indices) for x in v.get_attr(attr_name, local)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for v, local in self._where(indices):
            v.set_attr(attr_name, value, local)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        return [
            x
            for v, local in self._where(indices)
            for x in v.env_method(method_name, *method_args, indices=local, **method_kwargs)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [x for v, local in self._where(indices) for x in v.env_is_wrapped(wrapper_class, local)]


def _natives(venv: VecEnv) -> list[Any]:
    """The native vector envs behind an :class:`Sb3VecEnv` or a :class:`ConcatVecEnv` of them."""
    return [n for v in venv.venvs for n in _natives(v)] if isinstance(venv, ConcatVecEnv) else [venv.venv]


class AgentVecEnv(VecEnvWrapper):
    """An :class:`Sb3VecEnv` as the agent sees it: residual composition, action repeat, observation history,
    the training reward.

    Args:
        venv: the SB3 view of the native vector env.
        base: the residual base policy (``predict`` on raw observations) or None.
        action_repeat: env steps per agent action (``n_steps`` must be a multiple of it).
        residual_scale: the bound of the residual correction.
        history: observations the agent sees at once (:func:`agents.residual.make_history`);
            history_stride: env steps between two of them; history_encoding: ``"raw"`` or ``"diff"``;
            history_rate: ``"env"`` (pushed every env step) or ``"decision"`` (legacy agents).
        expert: a policy (``predict`` on raw observations) run beside the agent at every env step, whose
            action at each decision step is :attr:`expert_action` (the labels of :mod:`agents.pretrain`).
        reward: the training reward transform (:class:`agents.reward.RewardTransform`) or None (the env's).
        preview: the agent's preview offsets (samples ahead; :mod:`agents.preview`): the env's preview at them is
            appended once to the history of the env's base entries; None: the agent reads no preview (and its
            history takes the whole observation). The expert always sees the whole observation.
    """

    def __init__(
        self,
        venv: Sb3VecEnv | ConcatVecEnv,
        base: Any | None = None,
        action_repeat: int = 1,
        residual_scale: float = 0.3,
        history: int = 1,
        history_stride: int = 1,
        history_encoding: str = "raw",
        history_rate: str = "env",
        expert: Any | None = None,
        reward: Any | None = None,
        preview: Sequence[int] | None = None,
    ) -> None:
        if int(action_repeat) != action_repeat or action_repeat < 1:
            raise ValueError(f"action_repeat must be a positive integer, got {action_repeat!r}")
        natives = _natives(venv)
        #: the env's sample time (s); a mix shares it
        self.ts = float(natives[0].ts)
        if any(not np.isclose(n.ts, self.ts) for n in natives):
            raise ValueError(f"the configurations of a mix must share ts, got {[n.ts for n in natives]}")
        for n_steps in (n.n_steps for n in natives):
            if n_steps % int(action_repeat):
                raise ValueError(
                    f"action_repeat ({action_repeat}) must divide the episode's {n_steps} steps, so every episode "
                    "ends on an agent step"
                )
        self.composer = ActionComposer(venv.num_envs, base, residual_scale)
        self.expert = None if expert is None else ActionComposer(venv.num_envs, expert)
        self.reward = reward
        self.action_repeat = int(action_repeat)
        #: the agent's preview input (None: none), the same for every configuration of a mix
        self.preview = None if preview is None else PreviewInput.from_env(natives[0], preview)
        if self.preview is not None and base is not None:
            raise ValueError("a preview agent is a pure agent: --preview-offsets does not combine with --residual")
        for other in natives[1:] if self.preview is not None else []:
            if not np.array_equal(PreviewInput.from_env(other, preview).columns, self.preview.columns):
                raise ValueError("the configurations of a mix must share the preview (preview=, preview_motion=)")
        env_dim = venv.observation_space.shape[0] if self.preview is None else self.preview.base_dim
        dim = env_dim + self.composer.extra_obs
        self.history = make_history(venv.num_envs, dim, history, history_stride, history_encoding, history_rate)
        self.env_rate = history_rate == "env"
        shortest = min(n.n_steps for n in natives)
        if self.env_rate and self.history.window > shortest:
            raise ValueError(
                f"an observation history of {history} samples {history_stride} apart spans {self.history.window} env "
                f"steps ({self.history.window * self.ts * 1e3:g} ms), longer than the episode's {shortest} steps"
            )
        space = self.history.space()
        if self.preview is not None:
            space = gym.spaces.Box(space.low[0], space.high[0], (space.shape[0] + self.preview.size,), np.float32)
        super().__init__(venv, observation_space=space)
        self._obs: np.ndarray | None = None
        self._actions: np.ndarray | None = None

    @property
    def expert_action(self) -> np.ndarray:
        """The expert's action (n, 1) for the last observation returned (needs ``expert``)."""
        if self.expert is None:
            raise ValueError("this env has no expert (make_training_env(..., expert=...))")
        return self.expert.base_action

    def _see(self, obs: np.ndarray, starts: np.ndarray | None, push: bool) -> np.ndarray | None:
        """One env step's observation: the base and the expert act on it (once per env step); the history
        takes it at the env's rate (or at decisions, ``push``)."""
        seen = self.composer.observe(obs if self.preview is None else self.preview.base(obs))
        if self.expert is not None:
            self.expert.observe(obs)
        if self.env_rate or push:
            stacked = self.history.push(seen, starts=starts)  # a decision-rate buffer advances every row here
            return stacked if self.preview is None else self.preview.append(stacked, obs)
        return None

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        starts = np.ones(self.num_envs, dtype=bool)
        self.composer.episode_start(starts)
        if self.expert is not None:
            self.expert.episode_start(starts)
        self._obs = obs
        return self._see(obs, starts, True).copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None or self._obs is None:
            raise RuntimeError("call reset() and step_async(actions) before step_wait()")
        correction = self._actions
        total = np.zeros(self.num_envs, dtype=np.float32)
        for j in range(self.action_repeat):
            if j:
                self._see(self._obs, None, False)
            obs, reward, dones, infos = self.venv.step(self.composer.compose(correction))
            total += reward if self.reward is None else self.reward(reward)
            self._obs = obs
        # n_steps % action_repeat == 0: episodes end on the last sub-step only
        self._actions = None
        for i in np.flatnonzero(dones):  # the terminal observation as the agent would have seen it
            terminal = whole = np.asarray(infos[i]["terminal_observation"], dtype=np.float32)
            if self.preview is not None:
                terminal = self.preview.base(whole)
            if self.composer.extra_obs:  # the base action of the last step stands in for the next one
                terminal = np.append(terminal, self.composer.base_action[i]).astype(np.float32)
            stacked = self.history.terminal(i, terminal)
            infos[i]["terminal_observation"] = stacked if self.preview is None else self.preview.append(stacked, whole)
        if dones.any():
            self.composer.episode_start(dones)
            if self.expert is not None:
                self.expert.episode_start(dones)
        return self._see(obs, dones, True).copy(), total, dones, infos


def make_training_env(
    n_envs: int,
    seed: int,
    residual: str = "none",
    action_repeat: int = 1,
    residual_scale: float = DEFAULT_RESIDUAL_SCALE,
    history: int = 1,
    mix: Sequence[dict[str, Any]] | None = None,
    history_stride: int = 1,
    history_encoding: str = "raw",
    history_rate: str = "env",
    expert: str = "none",
    reward: Any | None = None,
    preview_input: Sequence[int] | None = None,
    **env_kwargs: Any,
) -> AgentVecEnv:
    """The agent's training env: ``n_envs`` rows of ``training_env_kwargs(**env_kwargs)``, row ``i`` seeded
    ``seed + i``, with the residual base ``residual``, ``action_repeat``, the observation ``history``
    (``history_stride``, ``history_encoding``, ``history_rate``: :class:`AgentVecEnv`), an ``expert`` policy
    by name (:data:`agents.pretrain.EXPERTS`: ``"cascade"``, ``"pid"``, ``"mpc"``, which needs the env's dense
    preview, ``"mpc-causal"``) labelling every decision, the training ``reward`` transform and the agent's preview
    offsets ``preview_input`` (:class:`AgentVecEnv`'s ``preview``; the env must preview them:
    ``env_kwargs["preview"]``).

    ``mix``: configurations (each overriding ``training_env_kwargs(**env_kwargs)``) that share the rows as
    evenly as possible, in order (:class:`ConcatVecEnv`); the base and the expert must fit each of them."""
    configs = [training_env_kwargs(**{**env_kwargs, **c}) for c in mix] if mix else [training_env_kwargs(**env_kwargs)]
    if n_envs < len(configs):
        raise ValueError(f"a mix of {len(configs)} configurations needs n_envs >= {len(configs)}, got {n_envs}")
    sizes = [n_envs // len(configs) + (j < n_envs % len(configs)) for j in range(len(configs))]
    natives = [gym.make_vec(mr_env.ENV_ID, num_envs=m, **c) for m, c in zip(sizes, configs, strict=True)]
    bases = [make_base(residual, n) for n in natives]  # each configuration must fit the base
    experts = [make_expert(expert, n) for n in natives]
    subs = [Sb3VecEnv(n) for n in natives]
    venv: Sb3VecEnv | ConcatVecEnv = subs[0] if len(subs) == 1 else ConcatVecEnv(subs)
    venv.seed(seed)
    # one base (and expert) over all rows: built from the env's interface, which a mix shares; its state is per row
    return AgentVecEnv(
        venv, bases[0], action_repeat, residual_scale, history, history_stride, history_encoding, history_rate,
        experts[0], reward, preview_input,
    )  # fmt: skip
