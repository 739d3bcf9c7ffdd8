"""Reward transforms for training only: a learning signal that separates a 1 N policy from a 30 N one.

The env's reward is ``r = -(e / 3000 N)²`` (plus an optional action-rate term): about -1e-7 for a 1 N error and
-1e-4 for 30 N. The comparison and the evaluation always use the env's reward and report N; an agent may be
*trained* on a monotone transform of the per-step cost ``c = -r``, with ``e0`` the error scale (N) at which the
cost is 1:

| ``kind``  | training reward                  | per-step value at e = 1 N / 30 N (e0 = 10 N) |
|-----------|----------------------------------|----------------------------------------------|
| ``env``   | ``r`` (unchanged)                | -1.1e-7 / -1.0e-4                            |
| ``scale`` | ``-c / c0``, c0 = (e0 / 3000)²   | -0.01 / -9                                   |
| ``log``   | ``-log(1 + c / c0)``             | -0.01 / -2.3                                 |

``scale`` is a fixed linear rescaling (what VecNormalize's return scaling approximates, without statistics that
freeze the early, large errors); ``log`` also compresses the large errors of an untrained policy so they do
not dominate the critic's targets. The transform is a function of the per-step reward alone, so it also applies
to the action-rate term. A ``gain`` multiplies it (e.g. 1 − γ: the values are then the mean per-step cost, not
its sum over γ's horizon, a scale a critic's last layer reaches in a few thousand updates).
"""

from __future__ import annotations

import math

import numpy as np

#: accepted transforms
REWARD_KINDS = ("env", "scale", "log")
#: the env's force scale of the reward (N), :class:`mr_env.env_config.ObservationScales`' default
FORCE_SCALE = 3000.0


class RewardTransform:
    """``kind`` (see :data:`REWARD_KINDS`) with error scale ``e0`` (N, > 0), applied to (n,) rewards.

    Args:
        kind: the transform; error_scale: e0 in N; force_scale: the env's reward scale in N.
    """

    def __init__(
        self, kind: str = "env", error_scale: float = 10.0, force_scale: float = FORCE_SCALE, gain: float = 1.0
    ) -> None:
        if kind not in REWARD_KINDS:
            raise ValueError(f"reward transform must be one of {REWARD_KINDS}, got {kind!r}")
        for name, value in (("error scale", error_scale), ("force scale", force_scale), ("gain", gain)):
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise ValueError(f"reward transform: the {name} must be a positive number of N, got {value!r}")
        self.kind, self.error_scale, self.force_scale = kind, float(error_scale), float(force_scale)
        self.gain = float(gain)
        self._inv_c0 = (self.force_scale / self.error_scale) ** 2

    def __call__(self, reward: np.ndarray) -> np.ndarray:
        r = np.asarray(reward, dtype=np.float32)
        if self.kind == "env":
            return r if self.gain == 1.0 else (self.gain * r).astype(np.float32)
        cost = np.maximum(-r, 0.0) * self._inv_c0
        return (self.gain * (-cost if self.kind == "scale" else -np.log1p(cost))).astype(np.float32)

    def describe(self) -> dict[str, float | str]:
        """What ``agent.json`` records."""
        return {"kind": self.kind, "error_scale_N": self.error_scale, **({"gain": self.gain} if self.gain != 1 else {})}
