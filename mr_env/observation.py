"""Observations for learning controllers: a history of the env's observations at its own rate, with a stride.

One observation does not show the force's dynamics behind G(s) (F' is not observed) nor the coil lag's state;
a short history of what a real rig measures (load cell, displacement sensor, the commands sent) does. Every
entry here is causal and computable on a rig: the env's own observation (which already carries the previous
action) at earlier samples. Nothing privileged (band edges, plant state) is added.

:class:`HistoryBuffer` keeps, per row of a batch, the last ``(length - 1) · stride + 1`` observations pushed at
the env's rate (every ``ts``) and returns ``length`` of them, ``stride`` samples apart, oldest first, flattened
to ``(n, length · dim)``. With ``encoding="diff"`` the newest observation is kept whole and each older one is
replaced by the difference to its successor (o_t, o_t − o_{t−s}, o_{t−s} − o_{t−2s}, ...): the differences of
the measured force are a force-rate estimate (F' ≈ ΔF / (s·ts)), of the previous action the current's steps.
Before an episode's first sample the history holds that first observation (the plant starts at rest), so a
difference is 0 there, not a jump from zeros.

:class:`HistoryObservation` is the single-env Gymnasium wrapper; :class:`agents.envs.AgentVecEnv` and
:class:`agents.policy.AgentPolicy` use the same buffer in training and evaluation, pushed at every env step
whatever the action repeat.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from mr_env.env_config import OBS_BOUND

#: accepted values of ``encoding``
ENCODINGS = ("raw", "diff")


def check_history(length: Any, stride: Any = 1, encoding: str = "raw") -> tuple[int, int, str]:
    """``(length, stride, encoding)`` validated: positive integers and one of :data:`ENCODINGS`."""
    for name, value in (("length", length), ("stride", stride)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"observation history {name} must be a positive integer, got {value!r}")
    if encoding not in ENCODINGS:
        raise ValueError(f"observation history encoding must be one of {ENCODINGS}, got {encoding!r}")
    if length == 1 and stride != 1:
        raise ValueError(f"a stride ({stride}) needs a history length of at least 2, got length 1")
    return int(length), int(stride), str(encoding)


class HistoryBuffer:
    """The last ``length`` observations of each of ``n`` rows, ``stride`` pushes apart (see the module docstring).

    Args:
        n: batch size; dim: entries per observation.
        length: observations returned (1: just the latest); stride: pushes between two of them.
        encoding: ``"raw"`` (the observations) or ``"diff"`` (the newest and the differences between
            successive returned ones).
        pad: ``"first"`` (before the first push of an episode the history holds that observation) or
            ``"zeros"`` (SB3's ``VecFrameStack``; kept for agents trained before this module existed).
    """

    def __init__(
        self, n: int, dim: int, length: int = 1, stride: int = 1, encoding: str = "raw", pad: str = "first"
    ) -> None:
        self.length, self.stride, self.encoding = check_history(length, stride, encoding)
        if pad not in ("first", "zeros"):
            raise ValueError(f"pad must be 'first' or 'zeros', got {pad!r}")
        self.n, self.dim, self.pad = int(n), int(dim), pad
        self.window = (self.length - 1) * self.stride + 1  # samples kept
        self._ring = np.zeros((self.n, self.window, self.dim), dtype=np.float32)
        self._head = 0  # index of the newest sample in the ring (shared by all rows: they push together)
        self._pushed = False
        self.out = np.zeros((self.n, self.length * self.dim), dtype=np.float32)
        # per head: the ring indices of the returned samples, oldest first (a step only looks them up)
        back = self.stride * np.arange(self.length - 1, -1, -1)
        self._index = [(h - back) % self.window for h in range(self.window)]
        self._samples = np.zeros((self.n, self.length, self.dim), dtype=np.float32)  # gathered, before encoding

    @property
    def size(self) -> int:
        """Entries of one stacked observation (``length · dim``)."""
        return self.length * self.dim

    def space(self) -> gym.spaces.Box:
        """The stacked observation's space (float32; differences can reach twice the env's bound)."""
        bound = OBS_BOUND if self.encoding == "raw" or self.length == 1 else 2 * OBS_BOUND
        return gym.spaces.Box(-bound, bound, shape=(self.size,), dtype=np.float32)

    def _encode(self, samples: np.ndarray, out: np.ndarray) -> np.ndarray:
        """(m, length, dim) samples, oldest first → ``out`` (m, length · dim) in the buffer's encoding."""
        view = out.reshape(samples.shape)
        if self.encoding == "diff" and self.length > 1:
            np.subtract(samples[:, 1:], samples[:, :-1], out=view[:, :-1])
            view[:, -1] = samples[:, -1]
        else:
            view[...] = samples
        return out

    def push(self, obs: np.ndarray, starts: np.ndarray | None = None, rows: np.ndarray | None = None) -> np.ndarray:
        """Append ``obs`` (n, dim) for every row; rows in ``starts`` (bool (n,)) begin an episode: their history
        is refilled first (see ``pad``). Returns the stacked observations (n, length · dim), a live buffer.

        ``rows`` (bool (n,), ``pad="zeros"`` only): only these rows advance, the others keep their history (a
        buffer pushed at decision steps, legacy agents); at the env's rate every row advances every step."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != (self.n, self.dim):
            raise ValueError(f"expected observations of shape {(self.n, self.dim)}, got {obs.shape}")
        if self.pad == "zeros":  # SB3's VecFrameStack: a shift per row, zeros before the episode
            return self._push_rows(obs, np.ones(self.n, bool) if rows is None else np.asarray(rows, bool), starts)
        if rows is not None:
            raise ValueError("rows= is for a history pushed at decision steps (pad='zeros'); all rows advance here")
        head = (self._head + 1) % self.window
        self._ring[:, head] = obs
        if not self._pushed:
            self._ring[:] = obs[:, None, :]
        elif starts is not None and np.any(starts):
            fresh = np.asarray(starts, dtype=bool)
            self._ring[fresh] = obs[fresh, None, :]
        self._head, self._pushed = head, True
        np.take(self._ring, self._index[head], axis=1, out=self._samples)
        return self._encode(self._samples, self.out)

    def _push_rows(self, obs: np.ndarray, rows: np.ndarray, starts: np.ndarray | None) -> np.ndarray:
        """Per-row advance (a shift, the ring kept in order with its head at the end): only ``rows`` take ``obs``."""
        ring = self._ring
        if starts is not None:
            ring[np.asarray(starts, dtype=bool) & rows] = 0.0
        ring[rows, :-1] = ring[rows, 1:]  # the ring is kept in order here (head fixed at the end)
        ring[rows, -1] = obs[rows]
        self._head, self._pushed = self.window - 1, True
        return self._encode(ring, self.out)

    def terminal(self, i: int, obs: np.ndarray) -> np.ndarray:
        """Row ``i``'s stack as it would be with ``obs`` (dim,) pushed, without changing it (SB3's
        ``terminal_observation``)."""
        head = (self._head + 1) % self.window
        ring = self._ring[i].copy()
        ring[head] = np.asarray(obs, dtype=np.float32)
        return self._encode(ring[self._index[head]][None], np.empty((1, self.size), np.float32))[0]


class HistoryObservation(gym.ObservationWrapper):
    """A single env's observation as its last ``length`` observations, ``stride`` env steps apart
    (:class:`HistoryBuffer`; ``encoding="diff"`` for differences).

    ## Observation Space

    ``Box(-b, b, (length · 8,), float32)``, b = 10 (``"raw"``) or 20 (``"diff"``, a difference of two
    entries in ±10). Entry ``j · 8 + k`` is entry ``k`` of :class:`mr_env.env_config.OBS`:

    | block j | ``encoding="raw"``                  | ``encoding="diff"``                         |
    |---------|-------------------------------------|---------------------------------------------|
    | 0       | o(t − (length−1)·stride·ts)         | o(t − (length−2)·s·ts) − o(t − (length−1)·s·ts) |
    | ...     | ...                                 | ...                                         |
    | length−2| o(t − stride·ts)                    | o(t) − o(t − stride·ts)                     |
    | length−1| o(t)                                | o(t)                                        |

    Before an episode's first observation the history holds that observation.

    ```python
    env = HistoryObservation(gym.make("MRDamperForceTracking-v1"), length=16, stride=1, encoding="diff")
    ```
    """

    def __init__(self, env: gym.Env, length: int = 16, stride: int = 1, encoding: str = "raw") -> None:
        super().__init__(env)
        shape = env.observation_space.shape
        if shape is None or len(shape) != 1:
            raise ValueError(f"HistoryObservation needs a flat Box observation, got {env.observation_space}")
        self.buffer = HistoryBuffer(1, shape[0], length, stride, encoding)
        self.observation_space = self.buffer.space()
        self._start = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._start = True
        return super().reset(seed=seed, options=options)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        starts = np.array([self._start])
        self._start = False
        return self.buffer.push(np.asarray(observation, dtype=np.float32)[None], starts=starts)[0].copy()
