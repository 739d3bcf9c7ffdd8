"""The reachable band a controller holding the nominal model computes: the observation's opt-in band entries.

At each instant a semi-active damper can only make forces between its response at 0 A and at I_max for the
present piston motion. The env scores every controller against the band of the plant actually stepped (its δ,
its variation, a perturbed rig's factors): the simulator's knowledge, which no rig has. What a rig's
controller *can* have is the band its own model predicts from the measured motion — here the nominal identified
Hammerstein model (the shipped ``"forward"`` model, or the file the user names), run from rest at 0 A and at I_max
alongside the plant, with δ = 0 and no variation. ``band_observation="nominal"`` appends it to the observation
(:class:`mr_env.env.MRDamperForceTrackingEnv`): causal (the model is fed the motion up to t_k), and the same for
every plant stepped under the same motion.

:class:`NominalBand` is that computation for a batch of ``n`` rows (the single env's n is 1); the env composes it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mr_env.plants.hammerstein import HammersteinPlant

#: the accepted values of the env's ``band_observation``: no band, or the nominal model's
BAND_OBSERVATIONS = (None, "nominal")
#: the plants whose nominal model the env knows without ``band_model``: the Hammerstein plant's own, and for the
#: rig the model identified from it (shipped)
_OWN_MODEL = ("hammerstein", "rig")


def check_band_observation(
    band_observation: str | None, band_model: str | Path | None, plant: Any, plant_kwargs: dict[str, Any]
) -> str | Path | None:
    """The nominal model's file or shipped name for ``band_observation`` (None without a band), or a
    ``ValueError`` that says what is accepted: an unknown option, ``band_model`` without the option, or the option
    on a plant with no nominal current-to-force model (the linear block; a plant instance without ``band_model``)."""
    if band_observation not in BAND_OBSERVATIONS:
        raise ValueError(
            f"band_observation must be one of {BAND_OBSERVATIONS} (None: no band in the observation; 'nominal': the "
            f"band of the nominal identified model), got {band_observation!r}"
        )
    if band_observation is None:
        if band_model is not None:
            raise ValueError("band_model is the model of band_observation='nominal'; without that option it is unused")
        return None
    if band_model is not None:
        if not isinstance(band_model, (str, Path)):
            raise ValueError(f"band_model must be a model file's path or a shipped model's name, got {band_model!r}")
        return band_model
    if isinstance(plant, str) and plant in _OWN_MODEL:
        return plant_kwargs.get("model", "forward") if plant == "hammerstein" else "forward"
    raise ValueError(
        f"band_observation='nominal' needs a nominal model of the damper (current → force), and plant={plant!r} "
        "has none the env knows: the linear block's action is a force, not a current; for your own plant pass "
        "band_model='path/forward.json' (or a shipped name such as 'forward')"
    )


class NominalBand:
    """The nominal model's band for ``n`` rows, stepped with the plant (see the module docstring).

    Args:
        model: the nominal Hammerstein model (a file's path or a shipped name, :func:`check_band_observation`).
        ts: sample time (s).
        n: rows.
        current_max: I_max (A) of the plant stepped.
    """

    def __init__(self, model: str | Path, ts: float, n: int, current_max: float) -> None:
        self.n = n = int(n)
        # rows [0, n) at 0 A, rows [n, 2n) at I_max: one batched step for both edges
        self.model = HammersteinPlant(ts, model, current_max)
        self.model.configure(2 * n)
        self._current = np.concatenate([np.zeros(n), np.full(n, float(current_max))])
        self._delta = np.zeros(2 * n)
        self.low, self.high = np.zeros(n), np.zeros(n)

    def reset(self, rows: np.ndarray) -> None:
        """Rows ``rows`` (int indices) at rest: both models' forces 0 N, the band [0, 0] at t_0."""
        rows = np.asarray(rows)
        self.model.reset(np.concatenate([rows, rows + self.n]))
        self.low[rows] = 0.0
        self.high[rows] = 0.0

    def step(self, x0: Any, v0: Any, x1: Any, v1: Any) -> tuple[np.ndarray, np.ndarray]:
        """Every row's band (N) at the end of the sample in which the piston moved from (x0, v0) to (x1, v1) (m,
        m/s; (n,) or scalars for n = 1): (low, high), each (n,), views updated in place."""
        x0, v0, x1, v1 = (np.tile(np.asarray(q, dtype=float).reshape(-1), 2) for q in (x0, v0, x1, v1))
        force = np.asarray(self.model.step(self._current, self._delta, x0, v0, x1, v1))
        n = self.n
        np.minimum(force[:n], force[n:], out=self.low)
        np.maximum(force[:n], force[n:], out=self.high)
        return self.low, self.high
