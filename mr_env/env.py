"""``MRDamperForceTracking-v0``: force tracking with a magnetorheological damper."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import IntEnum
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mr_env.plants import Plant, make_plant
from mr_env.signals import SignalLike, make_disturbance, make_reference

#: Observations are clipped to ±OBS_BOUND (in normalised units) so they always lie in the space.
OBS_BOUND = 10.0


class OBS(IntEnum):
    """Indices of the observation vector (see the env's docstring for units and scales)."""

    REF = 0
    REF_RATE = 1
    REF_ACC = 2
    FORCE = 3
    ERROR = 4
    X = 5
    V = 6
    PREV_ACTION = 7


@dataclass(frozen=True)
class ObservationScales:
    """Physical value of 1.0 in each normalised observation entry (SI units)."""

    force: float = 3000.0  # N       (F*, F, e)
    force_rate: float = 2e5  # N/s   (F*')
    force_acc: float = 2e7  # N/s²   (F*'')
    displacement: float = 0.037  # m (x; the RD-8041-1 stroke is ±37 mm)
    velocity: float = 0.6  # m/s     (ẋ)

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ObservationScales.{name} must be a positive finite number, got {value!r}")


class MRDamperForceTrackingEnv(gym.Env):
    r"""
    ## Description

    Track a reference damping force F*(t) with a magnetorheological (MR) damper, after Ma, Yu, Guo, Lin,
    "Extended State Observer-Based Force Tracking Control for Magnetorheological Dampers". The damper is a
    Hammerstein model (a hysteresis block followed by the linear block
    G(s) = 579800 / (s² + 671.5 s + 579900), eq. 1) with a lumped disturbance δ(t) added at the linear
    block's input (eq. 3). The plant is a pluggable component:

    * ``plant="linear"`` — the paper's simulation study (Section IV): the action is the force command
      ``u`` (N) into the linear block, the piston motion plays no role (x = ẋ = 0).

    Time is discrete with sample time ``ts``; the action is held over each sample (zero-order hold) and
    the plant is integrated exactly over it. The reference and the disturbance are components too: pass a
    registered name (with ``reference_kwargs``/``disturbance_kwargs``), your own object with
    ``reset(rng)`` and ``evaluate(t) -> (y, y', y'')``, or a plain function of t.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``, mapped linearly onto the plant's physical range
    ``[action_low, action_high]`` (``env.unwrapped.action_to_physical``). Values outside [-1, 1] are
    clipped; NaN/inf or a wrong shape raise ``ValueError``.

    | Num | Action                         | Physical range (plant="linear")  |
    |-----|--------------------------------|----------------------------------|
    | 0   | force command u into G(s)      | -5000 N ... 5000 N (settable)    |

    ## Observation Space

    ``Box(-10, 10, (8,), float32)``: each entry is a physical value divided by its scale
    (``env.unwrapped.obs_scales``, :class:`ObservationScales`), clipped to ±10. Indices: :class:`OBS`.

    | Num | Observation                           | Scale (default)       |
    |-----|---------------------------------------|-----------------------|
    | 0   | reference force F*                    | force = 3000 N        |
    | 1   | reference rate F*'                    | force_rate = 2e5 N/s  |
    | 2   | reference acceleration F*''           | force_acc = 2e7 N/s²  |
    | 3   | measured force F                      | force = 3000 N        |
    | 4   | tracking error e = F* - F (measured)  | force = 3000 N        |
    | 5   | piston displacement x                 | displacement = 0.037 m|
    | 6   | piston velocity ẋ                     | velocity = 0.6 m/s    |
    | 7   | previous action (after clipping)      | 1 (already in [-1,1]) |

    The observation returned by ``step`` holds the values at the end of the sample, t_{k+1}.

    ## Rewards

    The same tracking penalty for every controller, on the true (noise-free) force:

    $$ r_k = -\left(\frac{F^*(t_{k+1}) - F(t_{k+1})}{\text{force scale}}\right)^2
             - w_{\Delta a} (a_k - a_{k-1})^2 $$

    with ``action_rate_weight`` w_Δa = 0 by default. The minimum per step is about -100 at the
    observation bound; the maximum is 0.

    ## Starting State

    The plant at rest (F = 0, dF/dt = 0) at t = 0; random references and disturbances are redrawn from
    the env's ``np_random`` at every ``reset`` (same seed, same trajectory).

    ## Episode End

    No termination. The episode is truncated after ``round(duration / ts)`` steps.

    ## Arguments

    ```python
    import gymnasium as gym
    import mr_env  # registers the env
    env = gym.make("MRDamperForceTracking-v0", plant="linear", reference="sine", disturbance="paper")
    ```

    * ``plant``: ``"linear"`` or a :class:`~mr_env.plants.base.Plant` instance; ``plant_kwargs`` are
      passed to a named plant (e.g. ``action_range=(-5000, 5000)`` N for ``"linear"``).
    * ``reference``: ``"step" | "sine" | "composite" | "triangle" | "constant" | "multisine" |
      "random_multisine" | "random_steps"``, an instance or a function of t; ``reference_kwargs``.
    * ``disturbance``: ``"none" | "paper" | "random_multisine" | "random_steps"``, an instance, a
      function of t, or None; ``disturbance_kwargs``.
    * ``ts``: sample time in s (default 1e-4); ``duration``: episode length in s (default 1.5).
    * ``obs_scales``: an :class:`ObservationScales` or a dict of its fields.
    * ``force_noise_std``: load-cell noise on the measured force (N, default 0).
    * ``action_rate_weight``: weight of the action-rate penalty (default 0).

    ``info`` carries the physical values at t_{k+1}: ``t`` (s), ``reference`` (N), ``reference_rate``
    (N/s), ``reference_acc`` (N/s²), ``force`` (true, N), ``force_measured`` (N), ``error`` (N, true),
    ``delta`` (N, δ held over the sample), ``action_physical`` (plant unit), ``x`` (m), ``v`` (m/s).
    """

    metadata = {"render_modes": [], "render_fps": 30}

    def __init__(
        self,
        plant: str | Plant = "linear",
        reference: str | SignalLike | Any = "sine",
        disturbance: str | SignalLike | Any | None = "paper",
        ts: float = 1e-4,
        duration: float = 1.5,
        reference_kwargs: dict[str, Any] | None = None,
        disturbance_kwargs: dict[str, Any] | None = None,
        plant_kwargs: dict[str, Any] | None = None,
        obs_scales: ObservationScales | dict[str, float] | None = None,
        force_noise_std: float = 0.0,
        action_rate_weight: float = 0.0,
        render_mode: str | None = None,
    ) -> None:
        self.ts = _positive("ts (sample time, s)", ts)
        self.duration = _positive("duration (s)", duration)
        self.n_steps = int(round(self.duration / self.ts))
        if self.n_steps < 1:
            raise ValueError(f"duration ({duration} s) must be at least one sample time ts ({ts} s)")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not supported; accepted: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        if force_noise_std < 0 or not math.isfinite(force_noise_std):
            raise ValueError(f"force_noise_std must be a finite number >= 0 N, got {force_noise_std!r}")
        self.force_noise_std = float(force_noise_std)
        if action_rate_weight < 0 or not math.isfinite(action_rate_weight):
            raise ValueError(f"action_rate_weight must be a finite number >= 0, got {action_rate_weight!r}")
        self.action_rate_weight = float(action_rate_weight)
        if isinstance(obs_scales, dict):
            obs_scales = ObservationScales(**obs_scales)
        self.obs_scales = obs_scales or ObservationScales()

        self.plant = make_plant(plant, self.ts, **(plant_kwargs or {}))
        self.reference = make_reference(reference, **(reference_kwargs or {}))
        self.disturbance = make_disturbance(disturbance, **(disturbance_kwargs or {}))

        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(len(OBS),), dtype=np.float32)

        self.t_grid = np.arange(self.n_steps + 1) * self.ts
        s = self.obs_scales
        self._inv = np.array(
            [
                1 / s.force,
                1 / s.force_rate,
                1 / s.force_acc,
                1 / s.force,
                1 / s.force,
                1 / s.displacement,
                1 / s.velocity,
                1.0,
            ]
        )
        self._k = -1  # step() before reset() is an error

    # ---- the physical <-> normalised action map (documented, used by controllers) ------------------
    @property
    def action_low(self) -> float:
        return self.plant.action_low

    @property
    def action_high(self) -> float:
        return self.plant.action_high

    @property
    def action_unit(self) -> str:
        return self.plant.action_unit

    @property
    def linear_params(self):
        """The linear block G(s) a model-based controller may assume (:class:`LinearBlockParams`)."""
        return self.plant.linear_params

    def action_to_physical(self, action: np.ndarray | float) -> np.ndarray | float:
        """Normalised action in [-1, 1] → physical action (plant unit)."""
        lo, hi = self.plant.action_low, self.plant.action_high
        return 0.5 * (hi + lo) + 0.5 * (hi - lo) * action

    def physical_to_action(self, value: np.ndarray | float) -> np.ndarray | float:
        """Physical action (plant unit) → normalised action (not clipped)."""
        lo, hi = self.plant.action_low, self.plant.action_high
        return (value - 0.5 * (hi + lo)) / (0.5 * (hi - lo))

    # ---- Gymnasium API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        self.reference.reset(rng)
        self.disturbance.reset(rng)
        # The whole episode's signals at once: step() then only indexes arrays.
        ref, dref, ddref = (np.asarray(a, dtype=float) for a in self.reference.evaluate(self.t_grid))
        delta = np.asarray(self.disturbance.evaluate(self.t_grid)[0], dtype=float)
        for name, arr in (
            ("reference", ref),
            ("reference rate", dref),
            ("reference acceleration", ddref),
            ("disturbance", delta),
        ):
            if arr.shape != self.t_grid.shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} signal must give finite values shaped like t {self.t_grid.shape}")
        self._ref, self._dref, self._ddref, self._delta = ref, dref, ddref, delta
        # Piston motion: none for the linear plant (later plants take an excitation component).
        self._x = np.zeros_like(self.t_grid)
        self._v = np.zeros_like(self.t_grid)
        self._force = float(self.plant.reset(rng))
        self._prev_action = 0.0
        self._action_physical = float(self.action_to_physical(0.0))
        self._k = 0
        self._force_measured = self._measure(self._force)
        return self._observation(), self._info()

    def step(self, action):
        k = self._k
        if k < 0:
            raise RuntimeError("call reset() before step()")
        if k >= self.n_steps:
            raise RuntimeError("episode is over (truncated); call reset() before step()")
        a = _action_value(action)
        if a > 1.0:
            a = 1.0
        elif a < -1.0:
            a = -1.0
        u = self.plant.action_low + 0.5 * (a + 1.0) * (self.plant.action_high - self.plant.action_low)
        self._force = self.plant.step(u, self._delta[k], self._x[k], self._v[k])
        self._k = k = k + 1
        self._force_measured = self._measure(self._force)
        e = (self._ref[k] - self._force) * self._inv[0]
        reward = -(e * e)
        if self.action_rate_weight:
            reward -= self.action_rate_weight * (a - self._prev_action) ** 2
        self._prev_action = a
        self._action_physical = u
        return self._observation(), float(reward), False, k >= self.n_steps, self._info()

    # ---- helpers ------------------------------------------------------------------------------------
    def _measure(self, force: float) -> float:
        if self.force_noise_std:
            return force + self.force_noise_std * float(self.np_random.standard_normal())
        return force

    def _observation(self) -> np.ndarray:
        k = self._k
        fm = self._force_measured
        obs = np.array(
            [
                self._ref[k],
                self._dref[k],
                self._ddref[k],
                fm,
                self._ref[k] - fm,
                self._x[k],
                self._v[k],
                self._prev_action,
            ]
        )
        obs *= self._inv
        np.clip(obs, -OBS_BOUND, OBS_BOUND, out=obs)
        return obs.astype(np.float32)

    def _info(self) -> dict[str, float]:
        k = self._k
        return {
            "t": k * self.ts,
            "reference": float(self._ref[k]),
            "reference_rate": float(self._dref[k]),
            "reference_acc": float(self._ddref[k]),
            "force": float(self._force),
            "force_measured": float(self._force_measured),
            "error": float(self._ref[k] - self._force),
            "delta": float(self._delta[k - 1] if k > 0 else self._delta[0]),
            "action_physical": float(self._action_physical),
            "x": float(self._x[k]),
            "v": float(self._v[k]),
        }


def _positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _action_value(action: Any) -> float:
    """The scalar in a (1,)-shaped action; a clear error for anything else."""
    if isinstance(action, np.ndarray):
        if action.shape not in ((1,), ()):
            raise ValueError(f"action must have shape (1,) (a normalised value in [-1, 1]), got shape {action.shape}")
        a = float(action.reshape(-1)[0])
    elif isinstance(action, (float, int)) and not isinstance(action, bool):
        a = float(action)
    else:
        try:
            arr = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be a number or an array of shape (1,), got {action!r}") from None
        return _action_value(arr)
    if not math.isfinite(a):
        raise ValueError(f"action must be finite (a normalised value in [-1, 1]), got {a}")
    return a
