"""The env an agent trains on: the native vector env through :class:`mr_env.sb3.Sb3VecEnv`, with the residual
composition and the action repeat of :mod:`agents.residual`, and the training distribution.

The training distribution randomises what the evaluation varies (``training_env_kwargs``): plant variation
``"random"``, the reachable reference (random currents under the episode's motion), road excitation, and a
random multisine disturbance. Evaluation always runs the env at its own ``ts``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

import mr_env
from agents.residual import DEFAULT_RESIDUAL_SCALE, ActionComposer, ObservationHistory, make_base
from mr_env.env import OBS_BOUND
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


def training_env_kwargs(**overrides: Any) -> dict[str, Any]:
    """:data:`TRAINING_ENV_KWARGS` updated with ``overrides``."""
    return {**TRAINING_ENV_KWARGS, **overrides}


class AgentVecEnv(VecEnvWrapper):
    """An :class:`Sb3VecEnv` as the agent sees it: residual composition and action repeat.

    Args:
        venv: the SB3 view of the native vector env.
        base: the residual base policy (``predict`` on raw observations) or None.
        action_repeat: env steps per agent action (``n_steps`` must be a multiple of it).
        residual_scale: the bound of the residual correction.
        history: observations the agent sees at once, its last ``history`` (:class:`ObservationHistory`).
    """

    def __init__(
        self,
        venv: Sb3VecEnv,
        base: Any | None = None,
        action_repeat: int = 1,
        residual_scale: float = 0.3,
        history: int = 1,
    ) -> None:
        if int(action_repeat) != action_repeat or action_repeat < 1:
            raise ValueError(f"action_repeat must be a positive integer, got {action_repeat!r}")
        n_steps = venv.venv.n_steps
        if n_steps % int(action_repeat):
            raise ValueError(
                f"action_repeat ({action_repeat}) must divide the episode's {n_steps} steps, so every episode "
                "ends on an agent step"
            )
        self.composer = ActionComposer(venv.num_envs, base, residual_scale)
        self.action_repeat = int(action_repeat)
        dim = venv.observation_space.shape[0] + self.composer.extra_obs
        self.history = ObservationHistory(venv.num_envs, dim, history)
        space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(dim * self.history.length,), dtype=np.float32)
        super().__init__(venv, observation_space=space)
        self._obs: np.ndarray | None = None
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.composer.episode_start(np.ones(self.num_envs, dtype=bool))
        self._obs = obs
        return self.history.push(self.composer.observe(obs), starts=np.ones(self.num_envs, dtype=bool)).copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None or self._obs is None:
            raise RuntimeError("call reset() and step_async(actions) before step_wait()")
        correction = self._actions
        total = np.zeros(self.num_envs, dtype=np.float32)
        for j in range(self.action_repeat):
            if j:
                self.composer.observe(self._obs)  # the base policy acts at every env step
            obs, reward, dones, infos = self.venv.step(self.composer.compose(correction))
            total += reward
            self._obs = obs
            if dones.any():  # n_steps % action_repeat == 0: episodes end on the last sub-step
                self.composer.episode_start(dones)
        self._actions = None
        for i in np.flatnonzero(dones):  # the terminal observation as the agent would have seen it
            terminal = np.asarray(infos[i]["terminal_observation"], dtype=np.float32)
            if self.composer.extra_obs:  # the base action of the last step stands in for the next one
                terminal = np.append(terminal, self.composer.base_action[i]).astype(np.float32)
            infos[i]["terminal_observation"] = self.history.terminal(i, terminal)
        return self.history.push(self.composer.observe(obs), starts=dones).copy(), total, dones, infos


def make_training_env(
    n_envs: int,
    seed: int,
    residual: str = "none",
    action_repeat: int = 1,
    residual_scale: float = DEFAULT_RESIDUAL_SCALE,
    history: int = 1,
    **env_kwargs: Any,
) -> AgentVecEnv:
    """The agent's training env: ``n_envs`` rows of ``training_env_kwargs(**env_kwargs)``, row ``i`` seeded
    ``seed + i``, with the residual base ``residual``, ``action_repeat`` and the observation ``history``."""
    native = gym.make_vec(mr_env.ENV_ID, num_envs=n_envs, **training_env_kwargs(**env_kwargs))
    base = make_base(residual, native)
    sb3 = Sb3VecEnv(native)
    sb3.seed(seed)
    return AgentVecEnv(sb3, base, action_repeat, residual_scale, history)
