"""What an RL agent's action becomes at the damper: residual composition and action repeat.

One :class:`ActionComposer` serves both training (:class:`agents.envs.AgentVecEnv`, a VecEnv wrapper) and
evaluation (:class:`agents.policy.AgentPolicy`, a ``predict`` policy), so an agent is evaluated exactly as it
was trained:

* **residual** (``base`` given): the applied action is ``clip(base(obs) + scale · a, -1, 1)``, with ``a`` the
  agent's action in [-1, 1] and ``base`` a model-based policy (the cascade or the PID) run at every env step;
  its state follows the episode starts. The agent also observes the base action (a 9th observation entry).
  With ``a = 0`` the agent is its base.
* **action repeat** ``k``: the agent acts every ``k`` env steps and its action (the residual correction) is
  held in between; the base policy still acts at every step (at the env's ``ts``).

:func:`make_history` gives the agent its last ``h`` observations, ``stride`` env steps apart, pushed at every
env step (:class:`mr_env.observation.HistoryBuffer`), for the force dynamics behind G(s) and the coil lag that
one observation does not show; training and evaluation stack them the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.registry import make_policy
from mr_env.observation import HistoryBuffer

RESIDUAL_BASES = ("none", "cascade", "cascade-adaptive", "pid")
#: the teachers a pure agent can be cloned from (``mrdamper train --pretrain``): the residual bases but "none",
#: ``mpc`` (it reads the env's preview of every sample ahead: a teacher in training, never an input at run time) and
#: ``mpc-causal`` (the same MPC without preview, its horizon extrapolated from the present samples)
EXPERTS = ("cascade", "pid", "mpc", "mpc-causal")
#: the bound of the residual correction, in normalised action units
DEFAULT_RESIDUAL_SCALE = 0.3


def make_base(name: str, env: Any) -> Any | None:
    """The base policy ``name`` (one of :data:`RESIDUAL_BASES`; ``"none"``: None) built from ``env``'s interface."""
    return _build("residual base", name, RESIDUAL_BASES[1:], env)


def make_expert(name: str, env: Any) -> Any | None:
    """The teacher ``name`` (``"none"`` or one of :data:`EXPERTS`) built from ``env``'s interface; a ``ValueError``
    that says what the env lacks (``mpc``: the dense preview, ``preview=200``)."""
    return _build("expert", name, EXPERTS, env)


def _build(role: str, name: str, accepted: tuple[str, ...], env: Any) -> Any | None:
    if name == "none":
        return None
    if name not in accepted:
        raise ValueError(f"unknown {role} {name!r}; accepted: none, {', '.join(accepted)}")
    try:
        return make_policy(name, env)
    except ValueError as exc:
        raise ValueError(f"{role} {name!r} does not fit this env: {exc}") from None


class ActionComposer:
    """Per-row residual composition for a batch of ``n`` envs (see the module docstring).

    Args:
        n: batch size.
        base: the base policy (SB3 ``predict`` on raw observations) or None.
        scale: the bound of the correction (normalised units, > 0); ignored without a base.
    """

    def __init__(self, n: int, base: Any | None = None, scale: float = DEFAULT_RESIDUAL_SCALE) -> None:
        if base is not None and not (0.0 < scale <= 2.0):
            raise ValueError(f"residual scale must lie in (0, 2] (normalised action units), got {scale!r}")
        self.n, self.base, self.scale = int(n), base, float(scale)
        self._state: np.ndarray | None = None
        self._start = np.ones(self.n, dtype=bool)
        self.base_action = np.zeros((self.n, 1), dtype=np.float32)

    @property
    def extra_obs(self) -> int:
        """Observation entries the agent sees beyond the env's (the base action in residual mode)."""
        return 0 if self.base is None else 1

    def episode_start(self, rows: np.ndarray) -> None:
        """Mark ``rows`` (bool (n,)) as starting an episode: the base policy re-initialises them."""
        self._start |= rows

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """The agent's observation for the env's ``obs`` (n, 8): the base policy acts here (once per env step)."""
        if self.base is None:
            return obs
        action, self._state = self.base.predict(obs, state=self._state, episode_start=self._start)
        self._start[:] = False
        self.base_action[:] = np.asarray(action, dtype=np.float32).reshape(self.n, 1)
        return np.concatenate([obs, self.base_action], axis=1)

    def compose(self, correction: np.ndarray) -> np.ndarray:
        """The env action (n, 1) for the agent's action (n, 1) at the last observed step."""
        a = np.asarray(correction, dtype=np.float32).reshape(self.n, 1)
        if self.base is None:
            return a
        return np.clip(self.base_action + self.scale * np.clip(a, -1.0, 1.0), -1.0, 1.0)


#: where an agent's observation history is pushed: every env step (``"env"``) or at its decisions only
#: (``"decision"``, with zeros before the episode: SB3's ``VecFrameStack``, the agents trained before the env-rate
#: history existed)
HISTORY_RATES = ("env", "decision")


def make_history(
    n: int, dim: int, length: int = 1, stride: int = 1, encoding: str = "raw", rate: str = "env"
) -> HistoryBuffer:
    """The agent's :class:`mr_env.observation.HistoryBuffer` for ``n`` rows of ``dim`` entries."""
    if rate not in HISTORY_RATES:
        raise ValueError(f"history rate must be one of {HISTORY_RATES}, got {rate!r}")
    if rate == "decision" and (stride != 1 or encoding != "raw"):
        raise ValueError("a history at the agent's decision steps (legacy agents) has stride 1 and raw encoding")
    return HistoryBuffer(n, dim, length, stride, encoding, pad="first" if rate == "env" else "zeros")
