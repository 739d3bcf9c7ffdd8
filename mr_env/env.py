"""``MRDamperForceTracking-v1`` (and ``-v0``): force tracking with a magnetorheological damper."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from mr_env import SIGNALS_VERSION
from mr_env.env_config import (
    OBS_BOUND,
    EnvConfig,
    _positive,
)
from mr_env.episode import MEMORY
from mr_env.nominal_band import NominalBand
from mr_env.plants import Plant

#: The episode series a single-env step reads (as Python floats, see ``reset``).
_STEP_SERIES = (
    "reference", "reference_raw", "reference_rate", "reference_acc", "band_low", "band_high", "delta", "x", "v", "noise"
)  # fmt: skip


class PlantActionMap:
    """The documented controller interface of the single and the vector env, read from ``self.plant``:
    the physical action range and unit, I_max, the linear block, and the affine action map."""

    plant: Plant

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
    def current_max(self) -> float | None:
        """I_max (A) of a current-driven plant, None for the linear plant."""
        return getattr(self.plant, "current_max", None)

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


class MRDamperForceTrackingEnv(PlantActionMap, gym.Env):
    r"""
    ## Description

    Track a reference damping force F*(t) with a magnetorheological (MR) damper (a Lord RD-8041-1), after
    Ma, Yu, Guo, Lin, "Extended State Observer-Based Force Tracking Control for Magnetorheological
    Dampers". The damper is a Hammerstein model: a recurrent neural network for the hysteretic nonlinearity
    followed by the linear block G(s) = 579800 / (s² + 671.5 s + 579900) (eq. 1), with a lumped
    disturbance δ(t) added at the linear block's input (eq. 3). The piston is moved by an exogenous
    excitation (the test machine, or the road); the controller only chooses the coil current. The plant is
    a pluggable component:

    * ``plant="hammerstein"`` (default) — the identified model shipped with the package (the current-gated
      hysteretic RNN with the coil lag in front, identified on the virtual rig over 0-2 A, then G(s):
      :mod:`mr_env.plants.gated`; it stays inside the force envelope under switching currents and gives
      0 N at rest); the action is the coil current. ``plant_kwargs={"model": "forward-elman"}`` runs the
      paper's Elman network instead (0-1 A; not physically valid under switching currents).
    * ``plant="rig"`` — the virtual test rig itself (modified Bouc–Wen, RIG.md) as the plant: true model
      mismatch for every model-based controller; the action is the coil current.
    * ``plant="linear"`` — the paper's simulation study (Section IV): the action is the force command
      ``u`` (N) into the linear block, the piston motion plays no role.

    Time is discrete with sample time ``ts``; the action is held over each sample (zero-order hold). The
    reference, the disturbance and the excitation are components: pass a registered name (with
    ``*_kwargs``), your own object with ``reset(rng)`` and ``evaluate(t)``, or a plain function of t.

    **Feasible references.** A semi-active damper cannot produce every force: at each instant the
    reachable force lies between the plant's response at 0 A and at I_max for the present piston motion.
    For the current-driven plants the env computes that band from the plant itself (with the episode's δ,
    motion and plant variation) and projects the reference onto it (``feasible_reference=True``): the reward
    and the metrics score the feasible reference, since no controller should be blamed for a force the damper
    cannot make. The band is the simulator's knowledge, not a rig's: the observation (version 1) holds the
    reference as given, and ``info`` reports the feasible one, the band's edges and the fraction of time the
    raw reference lies outside (:mod:`mr_env.episode`). ``reference="reachable"`` is the plant's own response
    to a hidden random current: feasible by construction.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``, mapped linearly onto the plant's physical range
    ``[action_low, action_high]`` (``env.unwrapped.action_to_physical``). Values outside [-1, 1] are
    clipped; NaN/inf or a wrong shape raise ``ValueError``.

    | Num | Action                         | Physical range                                         |
    |-----|--------------------------------|--------------------------------------------------------|
    | 0   | coil current i                 | 0 ... I_max A (``current_max``, 1 A default, ≤ 2 A)    |
    |     | (plant="linear": force command u into G(s)) | -5000 N ... 5000 N (settable)             |

    ## Observation Space

    ``Box(-10, 10, (8,), float32)``: each entry is a physical value divided by its scale
    (``env.unwrapped.obs_scales``, :class:`ObservationScales`), clipped to ±10. Indices: :class:`OBS`.

    | Num | Observation (version 1: what a rig measures or is given)            | Scale (default)        |
    |-----|---------------------------------------------------------------------|------------------------|
    | 0   | reference force F*(t_k), as given (raw)                             | force = 3000 N         |
    | 1   | reference rate F*' ≈ (F*(t_k) − F*(t_{k−1})) / ts                   | force_rate = 2e5 N/s   |
    | 2   | reference acceleration F*'' ≈ (F*'(t_k) − F*'(t_{k−1})) / ts        | force_acc = 2e7 N/s²   |
    | 3   | measured force F (load cell, with ``force_noise_std``)              | force = 3000 N         |
    | 4   | tracking error e = F* − F (raw reference, measured force)           | force = 3000 N         |
    | 5   | piston displacement x                                               | displacement = 0.037 m |
    | 6   | piston velocity ẋ                                                   | velocity = 0.6 m/s     |
    | 7   | previous action (after clipping)                                    | 1 (already in [-1,1])  |

    The observation returned by ``step`` holds the values at the end of the sample, t_{k+1}. Entries 1–2 are
    backward differences of the samples given so far (0 before the episode has two, three samples): every entry
    at t_k reads nothing after t_k, and nothing of the plant stepped but its measured force. (Against the paper's
    tracking differentiator, ``benchmarks/causal_rates.py``: the cascade tracks within a few percent either way;
    a controller that wants a TD's rates computes them from entry 0.)
    Version 0 observed instead, in entries 0, 1, 2 and 4, the *feasible* reference (clipped to the true
    plant's band) and its central differences, which read F*(t_{k+1}).

    **Preview** (``preview=``, default off): on a test machine the actuator's command is known in advance, on a
    car a preview sensor sees the road ahead. With offsets j_1 < … < j_P (``preview=P`` means j = 1 … P) the
    observation grows to ``8 + 3P`` entries (``8 + P`` with ``preview_motion=False``); past the episode's
    end the last sample is repeated:

    | Num               | Observation                               | Scale (default)        |
    |-------------------|-------------------------------------------|------------------------|
    | 8 … 7+P           | F*(t + j_i ts), the raw reference ahead (v0: feasible) | force = 3000 N |
    | 8+P … 7+2P        | x(t + j_i ts), piston displacement ahead  | displacement = 0.037 m |
    | 8+2P … 7+3P       | ẋ(t + j_i ts), piston velocity ahead      | velocity = 0.6 m/s     |

    **Band** (``band_observation="nominal"``, default None): the reachable band as a controller holding the nominal
    identified model computes it — the model run from rest at 0 A and at I_max on the measured motion, δ = 0, no
    variation (:mod:`mr_env.nominal_band`) — appended after the preview. Never the band of the plant stepped: on the
    rig, under plant variation or δ it differs from the band ``info`` reports and the reward scores.

    | Num               | Observation                                                   | Scale (default) |
    |-------------------|---------------------------------------------------------------|-----------------|
    | last − 1          | the nominal model's force at t_k with 0 A or I_max held, the lower | force = 3000 N |
    | last              | the same, the higher                                          | force = 3000 N  |

    For learning controllers, which cannot see the force's dynamics behind G(s) in one observation,
    :class:`mr_env.observation.HistoryObservation` (``length``, ``stride``, ``encoding="raw" | "diff"``) gives the
    last ``length`` observations ``stride`` samples apart — all of it measurable on a rig (load cell,
    displacement sensor, the commands sent); the differences of F are a causal force-rate estimate.

    ## Rewards

    The same tracking penalty for every controller, on the true (noise-free) force and the feasible
    reference:

    $$ r_k = -\left(\frac{F^*(t_{k+1}) - F(t_{k+1})}{\text{force scale}}\right)^2
             - w_{\Delta a} (a_k - a_{k-1})^2 $$

    with ``action_rate_weight`` w_Δa = 0 by default. The maximum is 0.

    ## Starting State

    The plant at rest (its recurrent state zero, F = 0, dF/dt = 0) at t = 0; the piston at the
    excitation's start. Random references, disturbances, excitations, plant variations and load-cell noise
    are redrawn from the env's ``np_random`` at every ``reset`` (same seed, same trajectory).

    ## Episode End

    No termination. The episode is truncated after ``round(duration / ts)`` steps.

    ## Version History

    * v1: the observation holds only what a rig measures or is given: the reference as given (raw), its rates
      by backward differences, e against the raw reference, the preview of the raw reference. The reward, the
      metrics and ``info`` still score the feasible reference; the vector env's ``infos`` gain ``reference_raw``,
      ``band_low`` and ``band_high``. The plant and the episodes (signals version 2) are v0's: a policy that
      reads the observation acts differently, so its trajectories move. Agents record the id they were trained
      on, and a v0 agent refuses to run on v1.
    * v0: the first version. Entries 0–2 and 4 observed the feasible reference, clipped to the band of the plant
      actually stepped (its variation and perturbation included), and its central differences (F*'(t_k) read
      F*(t_{k+1})). Signals version 2 (mrdamper-gym 0.2.0) moved its episodes by about 1e-13 relative without a
      new version; from v1 on, every change that moves trajectories moves the version.

    ## Arguments

    ```python
    import gymnasium as gym
    import mr_env  # registers the env
    env = gym.make("MRDamperForceTracking-v1", reference="reachable", excitation="road")
    venv = gym.make_vec("MRDamperForceTracking-v1", num_envs=64)  # NumPy-batched, see mr_env.vector_env
    ```

    * ``plant``: ``"hammerstein" | "rig" | "linear"`` or a :class:`~mr_env.plants.base.Plant` instance;
      ``plant_kwargs`` go to a named plant (e.g. ``model="path/forward.json"`` for ``"hammerstein"``,
      ``action_range=(-5000, 5000)`` N for ``"linear"``). For ``"rig"``, ``perturbation=p`` (dimensionless,
      in [0, 0.9), default 0) multiplies each Bouc–Wen parameter (α, c0, c1 coefficients, k0, k1 in N/m,
      β, γ, A, η in s⁻¹; not n, x0) by its own factor uniform in [1 - p, 1 + p], drawn per damper at every
      reset from ``np_random`` (same seed, same rig; the band uses the perturbed rig; the factors:
      ``env.unwrapped.episode.param_factors``), before ``plant_variation``; with ``perturbation_seed=k``
      (int) the factors are drawn once from ``np.random.default_rng(k)``: one fixed perturbed rig
      (:class:`~mr_env.plants.rig_plant.RigPlant`).
    * ``current_max``: I_max in A, in (0, 2] (default 1 A, the continuous rating; 2 A is the intermittent one).
    * ``reference``: ``"sine" | "step" | "composite" | "triangle" | "constant" | "multisine" |
      "random_multisine" | "random_steps" | "reachable"``, an instance or a function of t; ``reference_kwargs``.
    * ``disturbance``: ``"none" | "paper" | "random_multisine" | "random_steps"``, an instance, a function
      of t, or None; ``disturbance_kwargs``.
    * ``excitation``: ``"sine"`` (the paper's tests: ``v_max`` 0.052 / 0.131 / 0.262 / 0.524 m/s,
      default 0.131) ``| "road" | "mixed"`` (one of the paper's sines or the road, drawn per episode) ``| "none"``,
      an instance or a function ``t -> (x, ẋ)``; ``excitation_kwargs``.
      Default None: ``"sine"``, or ``"none"`` for ``plant="linear"``.
      A displacement beyond the ±37 mm stroke raises ``ValueError``.
    * ``plant_variation``: ``"none" | "temperature" | "degradation" | "random"``, a
      :class:`~mr_env.plants.variation.PlantVariation` or a dict (yield and viscosity scales, drawn per
      episode).
    * ``feasible_reference``: project the reference onto the reachable band (default True).
    * ``ts``: sample time in s (default 1e-4; a model file identified at another ts is refused);
      ``duration``: episode length in s (default 1.5).
    * ``obs_scales``: an :class:`ObservationScales` or a dict of its fields.
    * ``preview``: None (default), an int P (the next P samples) or a sequence of sample offsets j ≥ 1 whose
      reference (and, with ``preview_motion=True``, the default, piston motion) join the observation (table above).
    * ``band_observation``: None (default) or ``"nominal"``: the band entries above. ``band_model``: the nominal
      model's file or shipped name; default the Hammerstein plant's own model, and for ``"rig"`` the shipped
      ``"forward"`` model identified from it; the linear block (a force command) or a plant instance without
      ``band_model`` is a ``ValueError``.
    * ``force_noise_std``: load-cell noise on the measured force (N, default 0).
    * ``version``: the observation's version, 0 or 1; the registered id sets it (``MRDamperForceTracking-v1``: 1).
    * ``action_rate_weight``: weight of the action-rate penalty (default 0).
    * ``render_mode``: ``"rgb_array"`` — a live plot of reference, force and current over the last
      ``render_window`` s (default 0.2), for :class:`gymnasium.wrappers.RecordVideo` (which needs moviepy:
      the ``plot`` extra installs it).

    ``info`` carries the physical values at t_{k+1}: ``t`` (s), ``reference`` (feasible, N),
    ``reference_raw`` (N), ``reference_rate`` (N/s), ``reference_acc`` (N/s²), ``band_low``/``band_high``
    (N, ±inf without a band), ``force`` (true, N), ``force_measured`` (N), ``error`` (N, true, vs the
    feasible reference), ``delta`` (N, δ held over the sample), ``action_physical`` (plant unit), ``x``
    (m), ``v`` (m/s), ``infeasible_fraction`` (of the episode's samples evaluated so far — its series are
    evaluated a window at a time, :mod:`mr_env.episode` — and of the whole episode by its last step; constant
    where every row shares the band and the reference); ``reset`` adds ``plant_scales``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30, "signals_version": SIGNALS_VERSION}
    _spec: EnvSpec | None = None

    @property
    def spec(self) -> EnvSpec | None:
        """The spec ``gym.make`` gave, carrying the episode length the arguments imply
        (``max_episode_steps = duration / ts``): wrappers that read it (``TimeAwareObservation``) work. The env
        truncates at that step itself, so ``gym.make(env.spec)``'s ``TimeLimit`` truncates at the same step."""
        spec = self._spec
        if spec is None or spec.max_episode_steps is not None:
            return spec
        return replace(spec, max_episode_steps=self.n_steps)

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        self._spec = value

    def __init__(self, render_mode: str | None = None, render_window: float = 0.2, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not supported; accepted: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.render_window = _positive("render_window (s)", render_window)
        self.config = cfg = EnvConfig(**kwargs)
        self.ts, self.duration, self.n_steps, self.t_grid = cfg.ts, cfg.duration, cfg.n_steps, cfg.t_grid
        self.obs_scales = cfg.obs_scales
        self.force_noise_std = cfg.force_noise_std
        self.action_rate_weight = cfg.action_rate_weight
        self.plant = cfg.make_plant(1)
        self.reference, self.disturbance, self.excitation = cfg.reference, cfg.disturbance, cfg.excitation
        self.episode = cfg.make_episodes(self.plant, 1)
        ep = self.episode
        # 1-D views of row 0 for render() (the arrays are refilled in place at every reset)
        self._ref, self._ref_raw = ep.views["reference"][0], ep.views["reference_raw"][0]
        self._step_plant = getattr(self.plant, "step_scalar", None) or self._step_batched
        self._band = cfg.make_band(self.plant, 1)
        self._memory: tuple[list[float], ...] | None = None  # the plant's memory of this episode (see reset)
        self._f: dict[str, list[float]] = {}  # this episode's series as floats (see reset)
        self._inv_f = cfg.inv_scales.tolist()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(cfg.obs_dim,), dtype=np.float32)
        self._preview = cfg.preview.size > 0
        self._causal = cfg.version >= 1
        self._force_hist = np.zeros(self.n_steps + 1)
        self._action_hist = np.zeros(self.n_steps + 1)
        self._row = np.zeros(1, dtype=int)
        self._renderer = None
        self._k = -1  # step() before reset() is an error
        self._valid = self._due = 0  # samples of the episode in self._f; the step that needs more

    # ---- Gymnasium API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        ep = self.episode
        ep.draw(self._row, [self.np_random])
        self.plant.reset(self._row, None if ep.plant_scales is None else ep.plant_scales[self._row])
        if self._band is not None:
            self._band.reset(self._row)
        # The step reads this episode's row as Python floats: indexing a list and float arithmetic cost a
        # fraction of NumPy scalars' (the same IEEE operations, so bitwise what the vector env computes).
        # A series shared by every episode (a deterministic component's) is converted once; one evaluated a
        # window at a time (mr_env.episode) as far as it is final, and extended as the steps reach its end.
        self._valid, self._k = 0, 0
        for name in _STEP_SERIES + (MEMORY if ep.has_memory else ()):
            if name in ep.per_row:
                self._f[name] = []
            elif (name != "noise" or self.force_noise_std) and not (name in ep.shared_series and name in self._f):
                self._f[name] = ep.views[name][0].tolist()
        self._extend()
        if ep.has_memory:
            self._memory = (self._f["a0"], self._f["a1"], self._f["a2"])
        self._force = float(self.plant.force[0])
        self._force_hist[0] = self._force
        self._prev_action = 0.0
        self._action_physical = float(self.action_to_physical(0.0))
        self._k = 0
        self._force_measured = self._force + self._f["noise"][0] if self.force_noise_std else self._force
        info = self._info()
        info["plant_scales"] = tuple(float(s) for s in ep.scales[0])
        return self._observation(), info

    def step(self, action):
        k = check_step(self._k, self.n_steps)
        if k >= self._due:
            self._extend()
        a = _action_value(action)
        if a > 1.0:
            a = 1.0
        elif a < -1.0:
            a = -1.0
        lo, hi = self.plant.action_low, self.plant.action_high
        u = lo + 0.5 * (a + 1.0) * (hi - lo)
        f = self._f
        if self._memory is not None:
            a0, a1, a2 = self._memory
            force = self.plant.step_memory_scalar(u, f["delta"][k], a0[k], a1[k], a2[k])
        else:
            x, v = f["x"], f["v"]
            force = self._step_plant(u, f["delta"][k], x[k], v[k], x[k + 1], v[k + 1])
        if self._band is not None:
            x, v = f["x"], f["v"]
            self._band.step(x[k], v[k], x[k + 1], v[k + 1])
        self._force = force
        self._action_hist[k] = u
        self._k = k = k + 1
        self._force_hist[k] = force
        self._force_measured = force + f["noise"][k] if self.force_noise_std else force
        e = (f["reference"][k] - force) * self._inv_f[0]
        reward = -(e * e)
        if self.action_rate_weight:
            reward -= self.action_rate_weight * (a - self._prev_action) ** 2
        self._prev_action = a
        self._action_physical = u
        return self._observation(), float(reward), False, k >= self.n_steps, self._info()

    def render(self) -> np.ndarray | None:
        """``rgb_array``: uint8 (400, 600, 3) plot of the last ``render_window`` s (None without render_mode)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array' to gym.make")
            return None
        from mr_env.rendering import FORCE_COLOURS, TracePlot

        if self._renderer is None:
            current_range = (0.0, self.current_max) if self.current_max else (self.action_low, self.action_high)
            self._renderer = TracePlot(
                current_range=current_range,
                labels=("raw reference", "reference", "force"),
                colours=(FORCE_COLOURS[2], FORCE_COLOURS[0], FORCE_COLOURS[1]),
            )
        k = max(self._k, 0)
        k0 = max(0, k - int(round(self.render_window / self.ts)))
        sl = slice(k0, k + 1)
        unit = self.plant.action_unit
        traces = [self._ref_raw[sl], self._ref[sl], self._force_hist[sl]]
        actions = (
            np.concatenate([self._action_hist[k0:k], [self._action_physical]]) if k > k0 else self._action_hist[sl]
        )
        title = f"t = {k * self.ts:.3f} s   action in {unit}"
        return self._renderer.draw(self.t_grid[sl], traces, actions, title=title)

    # ---- helpers ------------------------------------------------------------------------------------
    def _extend(self) -> None:
        """Evaluate the episode's next window if the step needs it and append its final samples to the
        step's lists (``self._due``: the step that needs the next one)."""
        ep, old = self.episode, self._valid
        ep.advance(self._row + max(self._k, 0))
        new = self._valid = int(ep.valid[0])
        for name in ep.per_row:
            if name in self._f:
                self._f[name].extend(ep.views[name][0, old:new].tolist())
        self._due = new - 1 if new < self.n_steps + 1 else self.n_steps + 1

    def _step_batched(self, u: float, delta: float, x0: float, v0: float, x1: float, v1: float) -> float:
        """Fallback for plants without ``step_scalar``."""
        f = self.plant.step(
            np.array([u]), np.array([delta]), np.array([x0]), np.array([v0]), np.array([x1]), np.array([v1])
        )
        return float(np.asarray(f).reshape(-1)[0])

    def _observation(self) -> np.ndarray:
        # In floats, the vector env's operations in its order: scale, clip to ±OBS_BOUND, round to float32.
        k, f, inv, b = self._k, self._f, self._inv_f, OBS_BOUND
        fm = self._force_measured
        if self._causal:  # v1: the reference as given, its rates from its past samples
            raw = f["reference_raw"]
            ref = raw[k]
            ts = self.ts
            rate = (ref - raw[k - 1]) / ts if k >= 1 else 0.0
            acc = (rate - (raw[k - 1] - raw[k - 2]) / ts) / ts if k >= 2 else 0.0
        else:  # v0: the feasible reference and its central differences (they read F*(t_{k+1}))
            ref, rate, acc = f["reference"][k], f["reference_rate"][k], f["reference_acc"][k]
        values = (
            ref * inv[0],
            rate * inv[1],
            acc * inv[2],
            fm * inv[3],
            (ref - fm) * inv[4],
            f["x"][k] * inv[5],
            f["v"][k] * inv[6],
            self._prev_action * inv[7],
        )
        obs = np.array([b if y > b else (-b if y < -b else y) for y in values], dtype=np.float32)
        if not self._preview and self._band is None:
            return obs
        parts = [obs]
        if self._preview:
            ep, cfg = self.episode, self.config
            ep.advance(self._row + k, int(cfg.preview[-1]))
            idx = cfg.preview_index(k)
            views = ep.views  # as far as evaluated (the property would evaluate the whole episode at every step)
            series = [views[cfg.observed_reference]] + [views["x"], views["v"]] * cfg.preview_motion
            ahead = np.concatenate([q[0, idx] for q in series]) * cfg.preview_inv_scales
            parts.append(np.clip(ahead, -b, b).astype(np.float32))
        if self._band is not None:
            parts.append(band_entries(self._band, inv[0]).reshape(-1))
        return np.concatenate(parts)

    def _info(self) -> dict[str, float]:
        k, f = self._k, self._f
        ref = f["reference"][k]
        return {
            "t": k * self.ts,
            "reference": ref,
            "reference_raw": f["reference_raw"][k],
            "reference_rate": f["reference_rate"][k],
            "reference_acc": f["reference_acc"][k],
            "band_low": f["band_low"][k],
            "band_high": f["band_high"][k],
            "force": float(self._force),
            "force_measured": float(self._force_measured),
            "error": ref - float(self._force),
            "delta": f["delta"][k - 1] if k > 0 else f["delta"][0],
            "action_physical": float(self._action_physical),
            "x": f["x"][k],
            "v": f["v"][k],
            "infeasible_fraction": float(self.episode.infeasible_so_far[0]),
        }


def band_entries(band: NominalBand, inv_force: float) -> np.ndarray:
    """The observation's band entries (n, 2): the nominal band's low and high edge, scaled and clipped, float32."""
    edges = np.stack([band.low, band.high], axis=1) * inv_force
    return np.clip(edges, -OBS_BOUND, OBS_BOUND).astype(np.float32)


def check_step(k: int, n_steps: int) -> int:
    """``k``, the sample a step starts from, or a ``RuntimeError`` before ``reset`` (k < 0) and after the episode's
    last step (k ≥ ``n_steps``)."""
    if k < 0:
        raise RuntimeError("call reset() before step()")
    if k >= n_steps:
        raise RuntimeError("episode is over (truncated); call reset() before step()")
    return k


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
