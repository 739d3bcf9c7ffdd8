"""The force-tracking interface a structure env offers its inner loop: the force-tracking policies of the registry
run on it unchanged.

:class:`ForceTrackingInterface` carries what a policy of :mod:`controllers` is built from (``ts``, the
observation scales of ``MRDamperForceTracking``, the action range and map, I_max, the linear block).
:class:`CausalTrackingObservation` builds the 8 entries of :class:`mr_env.env_config.OBS` from what a rig in a
structure has, causally: F* the outer law's demand as given, F*' and F*'' its backward differences, F the
measured force, e = F* − F, x and ẋ the piston's motion, the previous action.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from gymnasium import spaces

from mr_env import ENV_ID
from mr_env.env import PlantActionMap
from mr_env.env_config import OBS, OBS_BOUND, ObservationScales


class ForceTrackingInterface(PlantActionMap):
    """The controller interface of a force-tracking env, for the damper inside a structure env.

    Args:
        plant: the structure env's damper plant; ts: its sample time (s); obs_scales: the tracking observation's.
    """

    def __init__(self, plant, ts: float, obs_scales: ObservationScales | None = None) -> None:
        self.plant = plant
        self.ts = float(ts)
        self.obs_scales = obs_scales or ObservationScales()
        #: the spaces of the force-tracking env this interface stands for (what an agent checks it was trained on)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(len(OBS),), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        #: the force-tracking env version whose observation this is (v1's causal layout): an agent checks it
        self.config = SimpleNamespace(env_id=ENV_ID, obs_dim=len(OBS))

    @property
    def unwrapped(self) -> ForceTrackingInterface:
        return self


class CausalTrackingObservation:
    """The ``mr_env.env_config.OBS`` observation (8,) float32 from a force demand and the damper's measurements.

    F*' = (F*_k − F*_{k−1}) / ts and F*'' = (F*_k − 2 F*_{k−1} + F*_{k−2}) / ts²; before the first demand the
    history repeats it (zero derivatives). Entries are scaled by ``interface.obs_scales``, clipped to ±10 and
    rounded to float32 like the force-tracking env's.
    """

    def __init__(self, interface: ForceTrackingInterface) -> None:
        s = interface.obs_scales
        self.ts = interface.ts
        self._inv = (1 / s.force, 1 / s.force_rate, 1 / s.force_acc, 1 / s.force, 1 / s.force, 1 / s.displacement,
                     1 / s.velocity, 1.0)  # fmt: skip
        self.reset()

    def reset(self) -> None:
        self._hist: tuple[float, float] | None = None

    def __call__(self, demand: float, force: float, x: float, v: float, prev_action: float) -> np.ndarray:
        """``demand`` F* (N), measured ``force`` (N), piston ``x`` (m) and ``v`` (m/s), ``prev_action`` in [-1, 1]."""
        f1, f2 = self._hist if self._hist is not None else (demand, demand)
        ts = self.ts
        rate = (demand - f1) / ts
        acc = (demand - 2.0 * f1 + f2) / (ts * ts)
        self._hist = (demand, f1)
        inv, b = self._inv, OBS_BOUND
        values = (demand * inv[0], rate * inv[1], acc * inv[2], force * inv[3], (demand - force) * inv[4],
                  x * inv[5], v * inv[6], prev_action)  # fmt: skip
        return np.array([b if y > b else (-b if y < -b else y) for y in values], dtype=np.float32)
