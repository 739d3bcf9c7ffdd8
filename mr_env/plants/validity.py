"""Physical-validity checks of a current-driven damper plant: does it stay a damper?

A damper model that reproduces constant-current tests can still produce, under the time-varying currents
a controller or an RL agent commands, forces no damper can. These checks drive any current-driven plant
(the Hammerstein model of any forward model file, the virtual rig) through the plant's own offline
``response`` (the same numbers as stepping it) and measure:

* :func:`envelope_excursion` — random bang-bang currents between 0 A and I_max, switched every ``hold``
  samples, against the envelope [min, max] of the plant's *own* responses at constant 0 A and I_max for
  the same piston motion (all from rest, no δ). A semi-active damper's force lies between those (within
  its own hysteresis: the rig leaves it by 7-18 N);
* :func:`rest_force` — the force with the piston at rest at mid-stroke, at constant currents in 0-2 A,
  after a start-up transient (the rig: 0 N), and after the piston has moved and stopped (:func:`stop_force`);
* :func:`step_lag` — the time to 90 % of the force change after a 0 → I and an I → 0 current step at a
  constant 0.05 m/s (the rig: 13.2 ms from 0 to 1 A).

``benchmarks/plant_validity.py`` runs them for every shipped forward model and the rig; the tests run them
on short episodes so a regressed model fails CI.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from mr_env.signals.excitation import Excitation, SineExcitation
from mr_env.signals.road import RoadExcitation

#: Switching periods of the random currents, in samples (every sample … every 0.1 s at 10 kHz).
HOLDS = (1, 10, 100, 1000)
#: Excitations of the envelope check: the paper's four sines and the road.
ENVELOPE_MOTIONS = ("sine-0.052", "sine-0.131", "sine-0.262", "sine-0.524", "road")
#: An excursion larger than this counts as a violation (N).
EXCURSION_BOUND = 50.0


def make_motion(name: str, seed: int = 0, horizon: float = 10.0) -> Excitation:
    """``"sine-<v_max>"`` (a paper preset) or ``"road"`` (the env's road excitation, seeded)."""
    if name.startswith("sine-"):
        return SineExcitation.paper_preset(float(name[5:]))
    if name == "road":
        road = RoadExcitation(horizon=horizon)
        road.reset(np.random.default_rng(seed))
        return road
    raise ValueError(f"unknown motion {name!r}; choose 'sine-<v_max>' (v_max in 0.052, 0.131, 0.262, 0.524) or 'road'")


def _motion_columns(exc: Excitation, ts: float, T: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    x, v = exc.evaluate(ts * np.arange(T + 1))
    return np.repeat(x[:, None], m, axis=1), np.repeat(v[:, None], m, axis=1)


def random_switching(T: int, hold: int, current_max: float, rng: np.random.Generator, m: int = 1) -> np.ndarray:
    """(T, m) currents: a fresh uniform choice of 0 A or ``current_max`` every ``hold`` samples."""
    picks = rng.integers(0, 2, size=(-(-T // hold), m)).astype(float) * current_max
    return np.repeat(picks, hold, axis=0)[:T]


def envelope_excursion(
    plant: Any,
    motion: Excitation,
    duration: float = 1.5,
    holds: Sequence[int] = HOLDS,
    seeds: Sequence[int] = (0,),
    skip: float = 0.0,
) -> dict[str, dict[str, float]]:
    """Per switching period: the worst excursion (N) of the force outside the envelope of the plant's own
    constant-current responses, and the share of samples outside it by more than :data:`EXCURSION_BOUND`.

    ``plant`` is a current-driven plant with ``response`` (its ``current_max`` is I_max); samples before
    ``skip`` s are not scored. All responses start from rest; no δ."""
    ts, imax = plant.ts, plant.current_max
    T = int(round(duration / ts))
    cols = [np.zeros(T), np.full(T, imax)]
    labels = []
    for hold in holds:
        for seed in seeds:
            rng = np.random.default_rng([int(hold), int(seed)])
            cols.append(random_switching(T, int(hold), imax, rng)[:, 0])
            labels.append(hold)
    current = np.stack(cols, axis=1)
    x, v = _motion_columns(motion, ts, T, current.shape[1])
    force = plant.response(current, x, v, np.zeros_like(current))
    k0 = int(round(skip / ts))
    f = force[k0:]
    lo, hi = np.minimum(f[:, 0], f[:, 1]), np.maximum(f[:, 0], f[:, 1])
    out: dict[str, dict[str, float]] = {}
    for hold in holds:
        idx = [2 + c for c, h in enumerate(labels) if h == hold]
        exc = np.maximum(np.maximum(lo[:, None] - f[:, idx], f[:, idx] - hi[:, None]), 0.0)
        out[str(hold)] = {"worst": float(exc.max()), "share_over_bound": float(np.mean(exc > EXCURSION_BOUND))}
    return out


def network_envelope_excursion(
    model: Any,
    motion: Excitation,
    current_max: float,
    duration: float = 1.5,
    holds: Sequence[int] = HOLDS,
    seed: int = 0,
) -> dict[str, float]:
    """As :func:`envelope_excursion`, but for a forward model's own output w (N), *before* G(s): how far w
    leaves [min, max] of its responses at constant 0 A and ``current_max`` (the same current sequences).

    Splits an excursion of the Hammerstein force into what the network does and what the linear block
    adds: G(s) (ζ = 0.44, 21 % step overshoot) can carry a w that stays inside its envelope outside the
    force envelope when w hops between the two edges faster than G settles."""
    ts = model.ts
    T = int(round(duration / ts))
    cols = [np.zeros(T), np.full(T, current_max)]
    for hold in holds:
        cols.append(random_switching(T, int(hold), current_max, np.random.default_rng([int(hold), int(seed)]))[:, 0])
    current = np.stack(cols, axis=1)
    x, v = _motion_columns(motion, ts, T, current.shape[1])
    w = model.stepper(current.shape[1]).simulate(np.stack([current, x[1:], v[1:]], axis=-1))
    lo, hi = np.minimum(w[:, 0], w[:, 1]), np.maximum(w[:, 0], w[:, 1])
    exc = np.maximum(np.maximum(lo[:, None] - w[:, 2:], w[:, 2:] - hi[:, None]), 0.0)
    return {str(h): float(exc[:, j].max()) for j, h in enumerate(holds)}


def rest_force(
    plant: Any, currents: Sequence[float] = (0.0, 0.5, 1.0, 1.5, 2.0), duration: float = 0.5, settle: float = 0.2
) -> dict[str, float]:
    """max |F| (N) over [``settle``, ``duration``] s with the piston at rest at mid-stroke, per constant
    current (currents above the plant's I_max are left out)."""
    ts = plant.ts
    T = int(round(duration / ts))
    use = [c for c in currents if c <= plant.current_max + 1e-12]
    current = np.tile(np.asarray(use, float), (T, 1))
    z = np.zeros((T + 1, len(use)))
    force = plant.response(current, z, z, z[:-1])
    k0 = int(round(settle / ts))
    return {f"{c:g}": float(np.abs(force[k0:, j]).max()) for j, c in enumerate(use)}


def stop_force(plant: Any, current: float | None = None, rest_after: float = 0.2) -> float:
    """max |F| (N) after the piston, moved through two cycles of a 10 mm, 2 Hz sine, has stopped at
    mid-stroke for ``rest_after`` s (until 0.3 s after the stop), at constant ``current`` (default I_max)."""
    ts = plant.ts
    current = plant.current_max if current is None else current
    move, rest = 1.0, 0.3
    T = int(round((move + rest) / ts))
    t = ts * np.arange(T + 1)
    om = 2 * math.pi * 2.0
    on = t < move
    x = np.where(on, 0.01 * np.sin(om * t), 0.0)[:, None]
    v = np.where(on, 0.01 * om * np.cos(om * t), 0.0)[:, None]
    v[~on] = 0.0
    force = plant.response(np.full((T, 1), float(current)), x, v, np.zeros((T, 1)))[:, 0]
    return float(np.abs(force[t >= move + rest_after]).max())


def step_lag(plant: Any, level: float = 1.0, velocity: float = 0.05) -> dict[str, float]:
    """Time (ms) to 90 % of the force change after a 0 → ``level`` and a ``level`` → 0 current step at
    0.15 s, with the piston at a constant ``velocity`` (m/s) from x = -10 mm (the rig's RIG.md test)."""
    ts = plant.ts
    T = int(round(0.3 / ts))
    t = ts * np.arange(T + 1)
    x = (velocity * t - 0.01)[:, None].repeat(2, axis=1)
    v = np.full_like(x, velocity)
    k = int(round(0.15 / ts))
    cur = np.zeros((T, 2))
    cur[k:, 0] = level
    cur[:k, 1] = level
    force = plant.response(cur, x, v, np.zeros_like(cur))
    out = {}
    for j, name in enumerate(("up", "down")):
        f = force[:, j]
        f0, f1 = f[k], f[-1]
        crossed = (f - f0) / (f1 - f0) >= 0.9
        crossed[: k + 1] = False
        out[name] = float((np.argmax(crossed) - k) * ts * 1e3)
    return out
