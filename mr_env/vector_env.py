"""``MRDamperForceTracking-v1`` (and ``-v0``) as a native vector env: one NumPy-batched plant for ``num_envs`` dampers.

``gymnasium.make_vec("MRDamperForceTracking-v1", num_envs=N)`` builds it (the registered
``vector_entry_point``); it takes the single env's arguments (:class:`mr_env.env.MRDamperForceTrackingEnv`)
and runs the same code on a batch (:mod:`mr_env.episode`, the plants), so row ``i`` after
``reset(seed=s)`` is identical to a single env after ``reset(seed=s + i)`` given the same actions.

Autoreset follows Gymnasium 1.x's default, ``AutoresetMode.NEXT_STEP``: the step after a row's episode
ends resets that row and returns its first observation with reward 0 and ``terminated = truncated =
False`` (its action is ignored). ``reset(options={"reset_mask": mask})`` resets only the rows in ``mask``.
``reset(options={"episode_of": sources})`` makes row r's episode a copy of row ``sources[r]``'s (a source is
its own source and is reset in the same call; a replica's seed is not used): several controllers on the same
episodes at the cost of one (:meth:`mr_env.episode.EpisodeSignals.draw`).

``infos`` holds arrays of the physical values at t_{k+1} (``reference``: the feasible one the reward scores,
``reference_raw``, ``band_low``/``band_high``: the band of the plant stepped, ``force``, ``error``,
``action_physical``, ``infeasible_fraction``), each with its ``_key`` mask, as Gymnasium's vector envs do.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mr_env import SIGNALS_VERSION
from mr_env.env import PlantActionMap, band_entries
from mr_env.env_config import OBS, OBS_BOUND, EnvConfig

INFO_KEYS = (
    "reference", "reference_raw", "band_low", "band_high", "force", "error", "action_physical", "infeasible_fraction"
)  # fmt: skip


class MRDamperForceTrackingVectorEnv(PlantActionMap, VectorEnv):
    """``num_envs`` MR-damper force-tracking envs in one NumPy batch (see the module docstring).

    Args:
        num_envs: batch size.
        render_mode: not supported (None); render a single env instead.
        **kwargs: the single env's arguments (plant, reference, disturbance, excitation, ts, ...).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": [], "signals_version": SIGNALS_VERSION}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; use a single env with render_mode='rgb_array'")
        kwargs.pop("max_episode_steps", None)  # the episode length is `duration`
        self.num_envs = n = int(num_envs)
        self.render_mode = None
        self.config = cfg = EnvConfig(**kwargs)
        self.ts, self.n_steps, self.obs_scales = cfg.ts, cfg.n_steps, cfg.obs_scales
        self.plant = cfg.make_plant(n)
        self.episode = cfg.make_episodes(self.plant, n)
        self._band = cfg.make_band(self.plant, n)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.single_observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(cfg.obs_dim,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._rngs = [seeding.np_random()[0] for _ in range(n)]
        self._k = np.full(n, -1)
        self._autoreset = np.zeros(n, dtype=bool)
        self._prev = np.zeros(n)
        self._force = np.zeros(n)
        self._u = np.zeros(n)
        self._obs = np.zeros((len(OBS), n))
        self._inv_col = cfg.inv_scales[:, None].copy()
        self._rows = np.arange(n)
        self._true = np.ones(n, dtype=bool)
        self._zeros_f = np.zeros(n)
        self._no = np.zeros(n, dtype=bool)
        self._lo, self._hi = float(self.plant.action_low), float(self.plant.action_high)
        self._series = self.episode.views  # the episode's series, valid as far as the steps need
        self._slack = 0  # steps before a row needs its episode's next window (see _reset_rows)
        self._ready = False  # every row reset at least once
        self._aligned = True  # every row at the same sample (set by _reset_rows)
        self._causal = cfg.version >= 1

    # ---- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        n = self.num_envs
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        sources = options.pop("episode_of", None)
        if mask is None:
            rows = self._rows
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({n},) with a True entry, got {mask!r}"
                )
            rows = np.flatnonzero(mask)
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be None, an int or a list of {n} seeds, got {len(seeds)} seeds")
        for r in rows:
            if seeds[r] is not None:  # seed None: the row's generator continues, as gym.Env.reset does
                self._rngs[r] = seeding.np_random(seeds[r])[0]
        self._reset_rows(rows, sources)
        return self._observation(), self._infos()

    def _reset_rows(self, rows: np.ndarray, sources: Any = None) -> None:
        ep = self.episode
        ep.draw(rows, self._rngs, sources)
        self.plant.reset(rows, None if ep.plant_scales is None else ep.plant_scales[rows])
        if self._band is not None:
            self._band.reset(rows)
        self._force[rows] = self.plant.force[rows]
        self._k[rows] = 0
        self._prev[rows] = 0.0
        self._u[rows] = 0.5 * (self._hi + self._lo)
        self._autoreset[rows] = False
        self._at = self._index(self._k)
        self._ready = bool(self._k.min() >= 0)
        self._aligned = bool(np.all(self._k == self._k[0]))  # until a reset of some rows only
        self._update_slack()

    def _update_slack(self) -> None:
        """Steps left before some row's next step needs samples its episode has not evaluated yet."""
        need = np.minimum(self._k + 2, self.n_steps + 1)
        self._slack = int(np.min(self.episode.valid - need))

    def step(self, actions: np.ndarray):
        n = self.num_envs
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions, dtype=float)
        if a.shape not in ((n, 1), (n,)):
            raise ValueError(
                f"actions must have shape ({n}, 1) (normalised values in [-1, 1]), got {np.shape(actions)}"
            )
        a = a.reshape(n)
        if not np.isfinite(a).all():
            raise ValueError(
                "actions must be finite (normalised values in [-1, 1]); "
                f"NaN/inf in rows {np.flatnonzero(~np.isfinite(a))[:10].tolist()}"
            )
        a = np.minimum(np.maximum(a, -1.0), 1.0)  # (np.clip is slower on these sizes)
        lo, hi = self._lo, self._hi
        u = lo + 0.5 * (a + 1.0) * (hi - lo)
        ep, s = self.episode, self._series
        if self._slack < 0:  # some row's next samples: evaluate its episode's next window
            ep.advance(self._k)
            self._update_slack()
        if self._aligned:  # every row at one sample: plain columns, no per-row index arrays
            k0 = min(int(self._k[0]), self.n_steps - 1)  # an autoresetting row (k = n_steps) must stay on the grid
            k = np.full(n, k0)
            i0, i1 = (slice(None), k0), (slice(None), k0 + 1)
        else:
            k = np.minimum(self._k, self.n_steps - 1)
            i0, i1 = self._index(k), self._index(k + 1)
        if ep.has_memory:  # the plant's memory is run ahead of the steps: the step reads its coefficients
            force = self.plant.step_memory(u, s["delta"][i0], s["a0"][i0], s["a1"][i0], s["a2"][i0])
        else:
            force = self.plant.step(u, s["delta"][i0], s["x"][i0], s["v"][i0], s["x"][i1], s["v"][i1])
        if self._band is not None:
            self._band.step(s["x"][i0], s["v"][i0], s["x"][i1], s["v"][i1])
        self._force[:] = force
        self._k, self._at = k + 1, i1
        reward = self._reward(a)
        self._prev[:] = a
        self._u[:] = u
        truncated = self._k >= self.n_steps
        done = self._autoreset
        if done.any():
            rows = np.flatnonzero(done)
            self._reset_rows(rows)
            reward[rows] = 0.0
            truncated[rows] = False
        self._autoreset = truncated.copy()
        self._slack -= 1
        return self._observation(), reward, self._no.copy(), truncated, self._infos()

    def _index(self, k: np.ndarray) -> tuple[Any, Any]:
        """Index of every row's sample ``k`` into an (n, T + 1) episode array: a plain column while the rows
        are in step (no gather), else one fancy index."""
        k0 = int(k[0])
        if np.all(k == k0):
            return slice(None), k0
        return self._rows, k

    def _gather(self, arr: np.ndarray) -> np.ndarray:
        """Every row's value of ``arr`` at its present sample (index computed once per step)."""
        return arr[self._at]

    def _reward(self, a: np.ndarray) -> np.ndarray:
        e = (self._gather(self._series["reference"]) - self._force) * self.config.inv_scales[0]
        reward = -(e * e)
        w = self.config.action_rate_weight
        if w:
            reward -= w * (a - self._prev) ** 2
        return reward

    def _measured(self) -> np.ndarray:
        if self.config.force_noise_std:
            return self._force + self._gather(self._series["noise"])
        return self._force

    def _observation(self) -> np.ndarray:
        # Built entry-major, (8, n): every write is one contiguous row; transposed on the float32 copy.
        s, obs = self._series, self._obs
        fm = self._measured()
        if self._causal:  # v1: the reference as given, its rates from its past samples (backward differences)
            ref = self._gather(s["reference_raw"])
            self._backward_rates(s["reference_raw"], ref, obs[OBS.REF_RATE], obs[OBS.REF_ACC])
        else:  # v0: the feasible reference and its central differences
            ref = self._gather(s["reference"])
            obs[OBS.REF_RATE] = self._gather(s["reference_rate"])
            obs[OBS.REF_ACC] = self._gather(s["reference_acc"])
        obs[OBS.REF] = ref
        obs[OBS.FORCE] = fm
        np.subtract(ref, fm, out=obs[OBS.ERROR])
        obs[OBS.X] = self._gather(s["x"])
        obs[OBS.V] = self._gather(s["v"])
        obs[OBS.PREV_ACTION] = self._prev
        obs *= self._inv_col
        np.minimum(np.maximum(obs, -OBS_BOUND, out=obs), OBS_BOUND, out=obs)
        if not self.config.preview.size and self._band is None:
            return obs.T.astype(np.float32, order="C")
        parts = [obs.T.astype(np.float32)]
        if self.config.preview.size:
            parts.append(self._preview().astype(np.float32))
        if self._band is not None:
            parts.append(band_entries(self._band, self.config.inv_scales[OBS.REF]))
        return np.concatenate(parts, axis=1)

    def _backward_rates(self, raw: np.ndarray, ref: np.ndarray, rate: np.ndarray, acc: np.ndarray) -> None:
        """F*' ≈ (F*_k − F*_{k−1}) / ts and F*'' ≈ (F*'_k − F*'_{k−1}) / ts into ``rate``, ``acc`` (n,) for every
        row at its sample k (``ref``: F*_k); 0 where the episode has not the samples yet (k < 1, k < 2). The single
        env's operations, in its order."""
        ts = self.ts
        rows, k = self._at
        k = np.asarray(k)
        km1, km2 = np.maximum(k - 1, 0), np.maximum(k - 2, 0)
        r1, r2 = raw[rows, km1], raw[rows, km2]
        np.divide(np.subtract(ref, r1), ts, out=rate)
        np.divide(np.subtract(rate, np.divide(np.subtract(r1, r2), ts)), ts, out=acc)
        if np.any(k < 2):
            acc[k < 2] = 0.0
            rate[k < 1] = 0.0

    def _preview(self) -> np.ndarray:
        """The preview entries (n, obs_dim - 8): F* at k + j, then x and ẋ there, scaled and clipped."""
        cfg, ep = self.config, self.episode
        rows, k = self._at
        ep.advance(np.broadcast_to(k, (self.num_envs,)), int(cfg.preview[-1]))
        idx = cfg.preview_index(k)
        if not isinstance(rows, slice):
            rows = rows[:, None]
        views = ep.views  # as far as evaluated (the property would evaluate the whole episode at every step)
        series = [views[cfg.observed_reference]] + [views["x"], views["v"]] * cfg.preview_motion
        ahead = np.concatenate([a[rows, idx] for a in series], axis=1) * cfg.preview_inv_scales
        return np.clip(ahead, -OBS_BOUND, OBS_BOUND)

    def _infos(self) -> dict[str, Any]:
        ref = self._gather(self._series["reference"])
        values = {
            "reference": ref,
            "reference_raw": self._gather(self._series["reference_raw"]),
            "band_low": self._gather(self._series["band_low"]),
            "band_high": self._gather(self._series["band_high"]),
            "force": self._force.copy(),
            "error": ref - self._force,
            "action_physical": self._u.copy(),
            "infeasible_fraction": self.episode.infeasible_so_far.copy(),
        }
        infos: dict[str, Any] = {}
        for key in INFO_KEYS:
            infos[key] = values[key]
            infos["_" + key] = self._true
        return infos
