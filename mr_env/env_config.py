"""The arguments of ``MRDamperForceTracking-v1`` (and ``-v0``), validated once for the single and the vector env:
the observation's layout and scales (:class:`OBS`, :class:`ObservationScales`), :class:`EnvConfig` (the plant,
the signals, the preview, the band option, the version) and the preview's offsets and scales."""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from enum import IntEnum
from pathlib import Path
from typing import Any

import numpy as np

from mr_env import ENV_VERSION, env_id
from mr_env.episode import EpisodeSignals, check_episode_memory
from mr_env.nominal_band import NominalBand, check_band_observation
from mr_env.plants import Plant, PlantVariation, make_plant, make_variation
from mr_env.plants.base import check_current_max
from mr_env.signals import SignalLike, make_disturbance, make_excitation, make_reference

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


class EnvConfig:
    """The validated arguments of ``MRDamperForceTracking-v1`` (and ``-v0``), shared by the single and the vector env.

    See :class:`MRDamperForceTrackingEnv` for the arguments.
    """

    def __init__(
        self,
        plant: str | Plant = "hammerstein",
        reference: str | SignalLike | Any = "sine",
        disturbance: str | SignalLike | Any | None = "paper",
        excitation: str | Any | None = None,
        ts: float = 1e-4,
        duration: float = 1.5,
        reference_kwargs: dict[str, Any] | None = None,
        disturbance_kwargs: dict[str, Any] | None = None,
        excitation_kwargs: dict[str, Any] | None = None,
        plant_kwargs: dict[str, Any] | None = None,
        current_max: float | None = None,
        plant_variation: str | PlantVariation | dict[str, Any] | None = None,
        feasible_reference: bool = True,
        obs_scales: ObservationScales | dict[str, float] | None = None,
        force_noise_std: float = 0.0,
        action_rate_weight: float = 0.0,
        preview: int | Sequence[int] | None = None,
        preview_motion: bool = True,
        band_observation: str | None = None,
        band_model: str | Path | None = None,
        version: int = ENV_VERSION,
    ) -> None:
        #: the env's version (the registered id passes it): 0 observes the feasible reference and its central
        #: differences, 1 only what a rig measures or is given (the Version History of the env's docstring)
        self.env_id = env_id(version)
        self.version = int(version)
        #: the observation's reference: the raw one (v1, causal) or the feasible projection (v0)
        self.observed_reference = "reference_raw" if self.version >= 1 else "reference"
        self.ts = _positive("ts (sample time, s)", ts)
        self.duration = _positive("duration (s)", duration)
        self.n_steps = int(round(self.duration / self.ts))
        if self.n_steps < 1:
            raise ValueError(f"duration ({duration} s) must be at least one sample time ts ({ts} s)")
        check_episode_memory(self.n_steps + 1, 1, f"duration {duration:g} s at ts {ts:g} s: ")
        if force_noise_std < 0 or not math.isfinite(force_noise_std):
            raise ValueError(f"force_noise_std must be a finite number >= 0 N, got {force_noise_std!r}")
        self.force_noise_std = float(force_noise_std)
        if action_rate_weight < 0 or not math.isfinite(action_rate_weight):
            raise ValueError(f"action_rate_weight must be a finite number >= 0, got {action_rate_weight!r}")
        self.action_rate_weight = float(action_rate_weight)
        if isinstance(obs_scales, dict):
            obs_scales = ObservationScales(**obs_scales)
        self.obs_scales = obs_scales or ObservationScales()
        self.plant_spec = plant
        self.plant_kwargs = dict(plant_kwargs or {})
        if current_max is not None:
            if plant == "linear" or (not isinstance(plant, str)):
                raise ValueError(
                    "current_max applies to the current-driven plants ('hammerstein', 'rig'); "
                    f"for plant={plant!r} set its action range through plant_kwargs"
                )
            self.plant_kwargs["current_max"] = check_current_max(current_max)
        self.variation = make_variation(plant_variation)
        self.feasible_reference = bool(feasible_reference)
        self.reference = make_reference(reference, **(reference_kwargs or {}))
        self.disturbance = make_disturbance(disturbance, **(disturbance_kwargs or {}))
        if excitation is None:  # the plant's default: the paper's 0.131 m/s test; none for the linear block
            excitation = "none" if plant == "linear" else "sine"
        self.excitation = make_excitation(excitation, **(excitation_kwargs or {}))
        self.t_grid = np.arange(self.n_steps + 1) * self.ts
        self.preview = preview_offsets(preview)
        self.preview_motion = bool(preview_motion)
        s = self.obs_scales
        self.inv_scales = np.array(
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
        #: 1 / scale of each preview entry: F*(t + j ts) for j in preview, then x, then ẋ ahead
        self.preview_inv_scales = 1.0 / preview_scales(s, self.preview.size, self.preview_motion)
        #: the nominal model of the opt-in band entries (None without them, :mod:`mr_env.nominal_band`)
        self.band_model = check_band_observation(band_observation, band_model, plant, self.plant_kwargs)
        self.band_observation = band_observation
        #: length of the observation vector: the 8 entries of OBS, the preview, then the band (2 with the option)
        self.obs_dim = len(OBS) + self.preview_inv_scales.size + 2 * (self.band_model is not None)

    def preview_index(self, k: np.ndarray | int) -> np.ndarray:
        """Sample indices k + j (clamped at the episode's last sample) of the preview at sample ``k`` (int or (n,))."""
        return np.minimum(np.add.outer(k, self.preview), self.n_steps)

    def make_plant(self, n: int) -> Plant:
        """The plant for a batch of ``n``, checked against the variation setting."""
        plant = make_plant(self.plant_spec, self.ts, n, **self.plant_kwargs)
        if not self.variation.is_identity and not getattr(plant, "supports_variation", False):
            raise ValueError(
                "plant_variation needs a plant that supports it ('hammerstein', 'rig'); "
                f"{type(plant).__name__} does not"
            )
        return plant

    def make_band(self, plant: Plant, n: int) -> NominalBand | None:
        """The nominal band of ``n`` rows for the observation's band entries, or None without them."""
        if self.band_model is None:
            return None
        if getattr(plant, "current_max", None) is None:
            raise ValueError(
                f"band_observation='nominal' is for current-driven plants (the band of 0 A … I_max); "
                f"{type(plant).__name__} has no current_max"
            )
        return NominalBand(self.band_model, self.ts, n, plant.current_max)

    def make_episodes(self, plant: Plant, n: int) -> EpisodeSignals:
        """The per-episode signal arrays for ``n`` rows."""
        return EpisodeSignals(
            self.t_grid,
            self.reference,
            self.disturbance,
            self.excitation,
            self.variation,
            plant,
            getattr(plant, "current_max", None),
            self.force_noise_std,
            self.feasible_reference,
            n,
        )


def preview_scales(scales: ObservationScales, n_offsets: int, motion: bool) -> np.ndarray:
    """Physical value of 1.0 in each preview entry (N, then m and m/s with ``motion``), ``n_offsets`` of each."""
    parts = [scales.force] + [scales.displacement, scales.velocity] * bool(motion)
    return np.repeat(np.array(parts, dtype=float), n_offsets)


def preview_offsets(preview: int | Sequence[int] | None) -> np.ndarray:
    """The preview's sample offsets j ≥ 1 (sorted, unique) from ``preview``: an int P (j = 1 .. P), a sequence of
    offsets, or None / 0 (no preview)."""
    if preview is None or (isinstance(preview, (int, np.integer)) and not isinstance(preview, bool) and preview == 0):
        return np.zeros(0, dtype=np.int64)
    if isinstance(preview, (int, np.integer)) and not isinstance(preview, bool):
        if preview < 0:
            raise ValueError(
                f"preview must be an int >= 0 (samples ahead), a sequence of offsets >= 1 or None; got {preview}"
            )
        return np.arange(1, int(preview) + 1, dtype=np.int64)
    try:
        offsets = [operator.index(j) for j in preview]
    except TypeError:
        raise ValueError(
            f"preview must be an int >= 0 (samples ahead), a sequence of int offsets >= 1 or None; got {preview!r}"
        ) from None
    if not offsets or min(offsets) < 1:
        raise ValueError(f"preview offsets must be ints >= 1 (samples ahead), got {preview!r}")
    return np.array(sorted(set(offsets)), dtype=np.int64)


def _positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value
