"""The policy protocol shared by the classical controllers and the RL agents.

Every controller here is a *policy* with Stable-Baselines3's signature::

    action, state = policy.predict(observation, state=None, episode_start=None, deterministic=True)

* ``observation``: one env observation, shape ``(8,)``, or a batch ``(n, 8)`` (indices
  :class:`mr_env.env_config.OBS`, normalised by the env's ``obs_scales``). NaN/inf or a wrong shape raise
  ``ValueError``.
* ``state``: the controller's memory (observer estimate, filter states, integrator …), a float64 array
  of shape ``(n, state_dim)``; ``None`` means "fresh" (every row is initialised from ``observation``).
  The returned state may be the *same array*, updated in place (no allocation per step); copy it if
  you need the old value.
* ``episode_start``: bool, shape ``(n,)`` (or a scalar for a single observation); rows where it is True
  are re-initialised from ``observation`` before acting, like SB3's recurrent policies.
* returns ``action`` float32 in [-1, 1], shape ``(1,)`` for a single observation, ``(n, 1)`` for a
  batch, and the state.

Controllers are built from the env's documented interface only (``obs_scales``, ``ts``, the action
range and ``linear_params``, see :func:`env_interface`) and see nothing but observations, like an agent.

Beyond ``predict``, a policy may declare what a batch harness (``mrdamper evaluate``, :mod:`mrdamper.batches`)
may ask of it: :class:`BatchPolicy`. The harness reads these declarations and calls these methods; nothing
sets attributes on a policy after it is built.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from mr_env.env_config import OBS, ObservationScales
from mr_env.plants.linear_block import LinearBlockParams

N_OBS = len(OBS)


@dataclass(frozen=True)
class EnvInterface:
    """What a controller may know about the env (SI units).

    Attributes:
        ts: sample time (s).
        scales: physical value of 1.0 in each observation entry.
        action_low, action_high: physical action range (``action_unit``), mapped affinely onto [-1, 1].
        action_unit: unit of the physical action ("N" for the linear block's force command).
        linear_params: the linear block a model-based controller may assume, or None.
        obs_dim: length of the env's observation (8, more with the env's ``preview``: a policy that does not
            read the preview ignores the entries after the first 8).
    """

    ts: float
    scales: ObservationScales
    action_low: float
    action_high: float
    action_unit: str = "N"
    linear_params: LinearBlockParams | None = None
    obs_dim: int = N_OBS

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ts) and self.ts > 0):
            raise ValueError(f"ts must be a positive number of seconds, got {self.ts!r}")
        if not (math.isfinite(self.action_low) and math.isfinite(self.action_high)) or not (
            self.action_high > self.action_low
        ):
            raise ValueError(
                f"action range must be finite with low < high, got ({self.action_low!r}, {self.action_high!r})"
            )


def env_interface(env: Any) -> EnvInterface:
    """Read the documented controller interface of a ``MRDamperForceTracking-v1`` env (wrapped or not).

    Checks that the env's action map is the affine map of ``[action_low, action_high]`` onto [-1, 1]
    that the policies invert.
    """
    u = getattr(env, "unwrapped", env)
    missing = [a for a in ("ts", "obs_scales", "action_low", "action_high", "physical_to_action") if not hasattr(u, a)]
    if missing:
        raise TypeError(f"env lacks the documented controller interface ({', '.join(missing)}): {type(u).__name__}")
    lo, hi = float(u.action_low), float(u.action_high)
    probe = np.array([lo, 0.5 * (lo + hi), hi])
    if not np.allclose(np.asarray(u.physical_to_action(probe), dtype=float), [-1.0, 0.0, 1.0], atol=1e-9):
        raise ValueError("env.physical_to_action is not the affine map of [action_low, action_high] onto [-1, 1]")
    return EnvInterface(
        ts=float(u.ts),
        scales=u.obs_scales,
        action_low=lo,
        action_high=hi,
        action_unit=str(getattr(u, "action_unit", "N")),
        linear_params=getattr(u, "linear_params", None),
        obs_dim=int(getattr(getattr(u, "config", None), "obs_dim", N_OBS)),
    )


def interface_key(env: Any) -> str:
    """Everything a controller built from ``env`` may read of it (its :func:`env_interface` and I_max), as a string:
    equal for envs a controller cannot tell apart."""
    return repr((env_interface(env), getattr(getattr(env, "unwrapped", env), "current_max", None)))


class BatchPolicy(Protocol):
    """What a policy may declare for a batch harness, beside SB3's ``predict`` (every member optional: a policy
    declares those that apply to it, the harness calls those it finds and otherwise leaves the policy alone).

    * ``poolable`` (class attribute): True where the class's registered builder reads only the env's controller
      interface (:func:`interface_key`) and every row is computed on its own (the same numbers at any batch
      size): copies of it made by one name for one interface are one controller, which a batch may run as one
      call per step for all of them (:class:`mrdamper.pooling.PolicyPool`).
    * :meth:`residual_base`: the registered name and the object of a base policy it runs inside (a residual
      agent's cascade), which a batch may pool with other copies of that controller.
    * :meth:`use_base`: replace that base (by a pooled stand-in answering for the same rows).
    * :meth:`infer_in_blocks`: infer every block of ``rows`` consecutive rows on its own (a matrix product's
      rounding depends on how many rows it has: a batch of several envs' rows then gives each env's rows the
      numbers its env alone gives).
    """

    poolable: ClassVar[bool]

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]: ...

    def residual_base(self) -> tuple[str, Any] | None: ...

    def use_base(self, policy: Any) -> None: ...

    def infer_in_blocks(self, rows: int | None) -> None: ...


class ObservationPolicy(ABC):
    """Base class: SB3-style ``predict`` over single or batched observations with per-row state.

    Subclasses set :attr:`state_dim` and implement :meth:`_reset_rows` and :meth:`_command`; this class
    validates shapes, de-normalises the observation and normalises/clips the command (so what the policy
    outputs is exactly what the env applies).

    Args:
        interface: the env interface (sample time, observation scales, action range).
    """

    #: number of state entries per row
    state_dim: int = 0
    #: True where the subclass implements :meth:`_predict_one`, a fast path for one observation (floats, or compiled)
    has_fast_path: bool = False
    #: True where the class's registered builder reads only the env's controller interface and every row is
    #: computed on its own (the same numbers at any batch size): a batch may run several copies as one
    #: (:class:`BatchPolicy`)
    poolable: bool = False

    def __init__(self, interface: EnvInterface) -> None:
        self.interface = interface
        self.obs_dim = interface.obs_dim
        self.ts = interface.ts
        s = interface.scales
        # Physical value of each observation entry = normalised value * scale.
        self._scale = np.ones(N_OBS)
        self._scale[[OBS.REF, OBS.FORCE, OBS.ERROR]] = s.force
        self._scale[OBS.REF_RATE] = s.force_rate
        self._scale[OBS.REF_ACC] = s.force_acc
        self._scale[OBS.X] = s.displacement
        self._scale[OBS.V] = s.velocity
        self._mid = 0.5 * (interface.action_high + interface.action_low)
        self._half = 0.5 * (interface.action_high - interface.action_low)
        self._scale[OBS.PREV_ACTION] = self._half  # PREV_ACTION -> physical: mid + half * a

    # -- unit conversions ---------------------------------------------------------------------------
    def physical(self, observation: np.ndarray) -> np.ndarray:
        """Observation(s) in SI units (N, N/s, N/s², m, m/s, physical previous action), float64 copy."""
        obs = np.asarray(observation, dtype=float)
        p = obs * self._scale if obs.shape[-1] == self._scale.size else obs[..., : self._scale.size] * self._scale
        p[..., OBS.PREV_ACTION] += self._mid
        return p

    def to_action(self, command: np.ndarray) -> np.ndarray:
        """Physical command(s) → normalised action, clipped to [-1, 1], float32."""
        a = (np.asarray(command, dtype=float) - self._mid) / self._half
        return np.minimum(np.maximum(a, -1.0), 1.0).astype(np.float32)  # (np.clip is slower on tiny arrays)

    # -- the protocol -------------------------------------------------------------------------------
    def predict(
        self,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | bool | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Act on one observation ``(8,)`` or a batch ``(n, 8)``; see the module docstring.

        ``deterministic`` is accepted for SB3 compatibility; these controllers are deterministic.
        """
        if self.has_fast_path and type(observation) is np.ndarray and observation.shape == (self.obs_dim,):
            if state is None or (
                type(state) is np.ndarray
                and state.shape == (1, self.state_dim)
                and state.dtype == np.float64
                and state.flags.c_contiguous
                and state.flags.writeable
            ):
                return self._predict_one(observation, state, episode_start)
        single = np.ndim(observation) == 1
        obs = self._check_observation(observation)
        n = obs.shape[0]
        phys = self.physical(obs)
        if state is None:
            state = np.zeros((n, self.state_dim))
            fresh: np.ndarray | None = np.ones(n, dtype=bool)
        else:
            state = self._check_state(state, n)
            fresh = self._check_episode_start(episode_start, n)
            kept = np.isfinite(state).all(axis=1) | fresh
            if not kept.all():
                raise ValueError(
                    f"{type(self).__name__} state contains NaN or inf in rows {np.flatnonzero(~kept)[:10].tolist()}; "
                    "pass state=None or episode_start=True for them to start fresh"
                )
            if not fresh.any():
                fresh = None
        command = self._command(phys, state, fresh)
        if not np.isfinite(command).all():
            raise FloatingPointError(
                f"{type(self).__name__} produced a non-finite command in rows "
                f"{np.flatnonzero(~np.isfinite(command))[:10].tolist()} (diverged state?)"
            )
        action = self.to_action(command).reshape(n, 1)
        return (action[0] if single else action), state

    # -- subclass hooks -----------------------------------------------------------------------------
    def _predict_one(
        self, observation: np.ndarray, state: np.ndarray | None, episode_start: Any
    ) -> tuple[np.ndarray, np.ndarray]:
        """With :attr:`has_fast_path`: :meth:`predict` for one observation ``(8,)`` and a state ``(1,
        state_dim)`` float64 array or None, returning what :meth:`predict` returns."""
        raise NotImplementedError

    @abstractmethod
    def _reset_rows(self, phys: np.ndarray, state: np.ndarray, rows: np.ndarray) -> None:
        """Initialise ``state[rows]`` from the physical observations ``phys`` (n, 8)."""

    @abstractmethod
    def _command(self, phys: np.ndarray, state: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        """Physical command (n,) for physical observations ``phys`` (n, 8); update ``state`` in place.

        ``fresh`` (bool, (n,), or None when no row is) marks rows to (re)initialise with
        :meth:`_reset_rows` at this observation; the subclass decides where in its update that happens.
        """

    # -- validation ---------------------------------------------------------------------------------
    def _check_observation(self, observation: Any) -> np.ndarray:
        d = self.obs_dim
        try:
            obs = np.asarray(observation, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"observation must be numeric, shape ({d},) or (n, {d})") from None
        if obs.ndim == 1:
            obs = obs[None, :]
        if obs.ndim != 2 or obs.shape[1] != d or obs.shape[0] == 0:
            extra = " and the env's preview" if d > N_OBS else ""
            raise ValueError(
                f"observation must have shape ({d},) or (n, {d}) (indices mr_env.env_config.OBS{extra}), "
                f"got {np.shape(observation)}"
            )
        finite = np.isfinite(obs)
        if not finite.all():
            rows = np.flatnonzero(~finite.all(axis=1)).tolist()
            raise ValueError(f"observation contains NaN or inf (rows {rows[:10]})")
        return obs

    def _check_state(self, state: Any, n: int) -> np.ndarray:
        arr = np.asarray(state)
        if arr.ndim == 1 and n == 1:
            arr = arr[None, :]
        if arr.shape != (n, self.state_dim):
            raise ValueError(
                f"{type(self).__name__} state must have shape ({n}, {self.state_dim}) for {n} observation(s), "
                f"got {np.shape(state)}; pass state=None to start fresh"
            )
        if arr.dtype != np.float64 or not arr.flags.c_contiguous or not arr.flags.writeable:
            arr = np.array(arr, dtype=float)  # the caller's array is left untouched
        return arr

    @staticmethod
    def _check_episode_start(episode_start: Any, n: int) -> np.ndarray:
        if episode_start is None:
            return np.zeros(n, dtype=bool)
        es = np.asarray(episode_start).reshape(-1)
        if es.size == 1 and n == 1:
            return es.astype(bool)
        if es.shape != (n,):
            raise ValueError(
                f"episode_start must have shape ({n},) for {n} observation(s), got {np.shape(episode_start)}"
            )
        return es.astype(bool)
