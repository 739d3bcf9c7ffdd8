"""Identification of the current-gated hysteretic RNN (:mod:`mr_env.plants.gated`) and its inverse.

Recipe (the reasons are in ``mr_env/models/README.md``):

1. The recurrent layer is a fixed bank of hysteresis units over a grid of flip rates κ and relaxation
   speeds β (:func:`default_bank`), run over every whole test from rest: its states depend on the piston
   motion only, so they are computed once.
2. For a coil-lag rate η the force is *linear* in the output weights P: F = Σ_j,f P_jf G*(b_j(c) φ_f)
   (G(s) is linear; the basis b = (1, c, c²) of the lagged current c = u / i_s).
   The normal equations
   are accumulated test by test (samples after ``settle`` s, every test's samples weighted equally,
   ridge ``ridge``) and solved exactly.
3. η (1/s): by default Spencer et al.'s 190 1/s (the modified Bouc–Wen model's coil lag, RIG.md). Given
   a grid (``eta_grid``, ``mrdamper identify --eta 160,190,220``), η is chosen by the force RMSE on the
   validation tests whose current varies slowly (``meta["family"] == "varying"``; all validation tests
   where no family is recorded). The data cannot separate the coil lag from G(s)'s own 1.2 ms delay: on
   the rig's data the scan over 160/190/220 1/s prefers 220 by RMSE (16.4 against 17.3 N at 190), which
   shortens the model's current-step response (12.2 against the rig's 13.0 ms) and widens its envelope
   excursions under fast switching (74 against 63 N at 1 A, ``benchmarks/plant_validity.py``'s 1.5 s runs),
   so the shipped model keeps the physical constant.
   The controller tests weigh ``controller_weight`` (0.3) each in the least squares: the memory cannot
   follow the rig's current-dependent knee after a switch (see ``mr_env/models/README.md``), and at full
   weight they pull the constant-current fit (0.131 m/s: 28 N max error against 18.5 N).
4. The inverse's hold force D (:class:`~mr_env.plants.gated_inverse.GatedInverse`) is chosen from ``hold_grid``
   on the training constant-current tests by the RMSE of the current.

Deterministic, NumPy only, and fast: a few minutes for the full data set on one core.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from mr_env.identification.data import DamperTest
from mr_env.plants.gated import N_BASIS, GatedModel
from mr_env.plants.gated_inverse import GatedInverse
from mr_env.plants.linear_block import LinearBlock, LinearBlockParams

#: Normalisation constants: the stroke, the paper's top velocity, the current scale, 1 kN.
DEFAULT_SCALES = {"x": 0.037, "v": 0.524, "current": 2.0, "force": 1000.0}
#: Flip rates (1/m) and relaxation speeds (m/s) of the default bank (the rig's Bouc–Wen unit lies inside:
#: A / z_max ≈ 8600 1/m and α z_max / (c0 + c1) ≈ 0.012 m/s). The slowest unit relaxes at κ β = 14 1/s
#: once the piston stops (a bank down to β = 0.003 m/s relaxes at 4.5 1/s and leaves more force after a stop).
#: Other banks: ``mrdamper identify data.npz --kappa ... --beta ...``, then ``benchmarks/identification.py``
#: and ``benchmarks/plant_validity.py --models FILE``; a denser bank fits little better and steps slower.
DEFAULT_KAPPA = (2000.0, 4000.0, 8000.0, 16000.0)
DEFAULT_BETA = (0.007, 0.012, 0.02, 0.03)
#: The coil-lag rate: Spencer et al.'s 190 1/s unless a grid is given (see the module docstring, step 3).
DEFAULT_ETA_GRID = (190.0,)
DEFAULT_HOLD_GRID = (100.0, 200.0, 400.0, 800.0, 1600.0, 3200.0)
DEFAULT_SETTLE = 0.05


def _padded(tests: Sequence[DamperTest], *fields: str) -> list[np.ndarray]:
    """Per field, the tests' arrays side by side (T_max, n), zero after each test's end."""
    T = max(len(t) for t in tests)
    out = []
    for f in fields:
        a = np.zeros((T, len(tests)))
        for j, t in enumerate(tests):
            a[: len(t), j] = getattr(t, f)
        out.append(a)
    return out


def batched_features(model: GatedModel, tests: Sequence[DamperTest]) -> list[np.ndarray]:
    """φ (T, F) of every test; tests of one length are stepped side by side (the units depend on the
    motion only)."""
    out: list[np.ndarray | None] = [None] * len(tests)
    for length in sorted({len(t) for t in tests}):
        group = [j for j, t in enumerate(tests) if len(t) == length]
        x, v = _padded([tests[j] for j in group], "x", "v")
        phi = model.features(x, v)
        for c, j in enumerate(group):
            out[j] = np.ascontiguousarray(phi[:, c])
    return out


def default_bank(kappa: Sequence[float] = DEFAULT_KAPPA, beta: Sequence[float] = DEFAULT_BETA):
    """Every (κ, β) pair of the grids, as two (H,) arrays."""
    k, b = np.meshgrid(np.asarray(kappa, float), np.asarray(beta, float), indexing="ij")
    return k.ravel(), b.ravel()


def _design(model: GatedModel, phi: np.ndarray, current: np.ndarray, lb: LinearBlock) -> np.ndarray:
    """(T, 3F) columns G*(f_s b_j φ_f) of one test for the model's η."""
    c = model.effective_current(current) / model.scales["current"]
    basis = np.stack([np.ones_like(c), c, c * c], axis=1)  # (T, 3)
    X = (basis[:, :, None] * phi[:, None, :]).reshape(len(c), -1) * model.scales["force"]
    return lb.simulate(X)


def _scored(test: DamperTest, settle: float) -> np.ndarray:
    return test.t - test.t[0] >= settle


def fit_output(
    model: GatedModel,
    tests: Sequence[DamperTest],
    phis: Sequence[np.ndarray],
    settle: float = DEFAULT_SETTLE,
    ridge: float = 1e-8,
    family_weights: dict[str, float] | None = None,
) -> np.ndarray:
    """Least-squares output weights P (3, F) for ``model``'s bank and η on ``tests`` (features ``phis``);
    a test's weight is ``family_weights[meta["family"]]`` (default 1)."""
    family_weights = family_weights or {}
    lb = LinearBlock(model.ts, LinearBlockParams(**model.linear_block) if model.linear_block else LinearBlockParams())
    n = N_BASIS * model.n_features
    AtA, Atb = np.zeros((n, n)), np.zeros(n)
    for test, phi in zip(tests, phis, strict=True):
        m = _scored(test, settle)
        A = _design(model, phi, test.current, lb)[m]
        # every test counts the same, whatever its length (times its family's weight)
        w = family_weights.get(test.meta.get("family"), 1.0) / max(int(m.sum()), 1)
        AtA += w * (A.T @ A)
        Atb += w * (A.T @ test.force[m])
    AtA += ridge * np.trace(AtA) / n * np.eye(n)
    return np.linalg.solve(AtA, Atb).reshape(N_BASIS, model.n_features)


def force_errors(
    model: GatedModel, tests: Sequence[DamperTest], phis: Sequence[np.ndarray], settle: float = DEFAULT_SETTLE
):
    """Per test: (RMSE, max |e|) in N of the Hammerstein force over the scored samples."""
    lb = LinearBlock(model.ts, LinearBlockParams(**model.linear_block) if model.linear_block else LinearBlockParams())
    out = []
    for test, phi in zip(tests, phis, strict=True):
        w = model.gated_output(model.coefficients(phi), model.effective_current(test.current))
        e = (lb.simulate(w) - test.force)[_scored(test, settle)]
        out.append((float(np.sqrt(np.mean(e * e))), float(np.abs(e).max())))
    return out


def fit_gated(
    train: Sequence[DamperTest],
    val: Sequence[DamperTest],
    kappa: Sequence[float] = DEFAULT_KAPPA,
    beta: Sequence[float] = DEFAULT_BETA,
    eta_grid: Sequence[float] = DEFAULT_ETA_GRID,
    current_range: tuple[float, float] = (0.0, 2.0),
    linear: LinearBlockParams | None = None,
    settle: float = DEFAULT_SETTLE,
    ridge: float = 1e-8,
    progress: bool = True,
    controller_weight: float = 0.3,
) -> tuple[GatedModel, dict[str, Any]]:
    """Identify a :class:`GatedModel` (see the module docstring); returns it and a training record."""
    t0 = time.perf_counter()
    linear = linear or LinearBlockParams()
    ts = float(f"{train[0].ts:.10g}")  # the data's nominal sample time, not its float rounding
    if any(abs(t.ts - ts) > 1e-9 * ts for t in [*train, *val]):
        raise ValueError("all tests must share one sample time")
    k, b = default_bank(kappa, beta)
    lbd = {"gain": linear.gain, "a0": linear.a0, "a1": linear.a1}

    def make(eta: float) -> GatedModel:
        return GatedModel(k, b, np.zeros((N_BASIS, 2 * k.size + 2)), eta, ts, DEFAULT_SCALES, current_range, lbd)

    probe = make(float(eta_grid[0]))
    feats_tr, feats_va = batched_features(probe, train), batched_features(probe, val)
    scan = []
    best = None
    judge = [j for j, t in enumerate(val) if t.meta.get("family") == "varying"]
    judge = judge or list(range(len(val)))
    for eta in tqdm([float(e) for e in eta_grid], desc="coil lag η", disable=not progress, leave=False):
        model = make(eta)
        model.P = fit_output(model, train, feats_tr, settle, ridge, {"controller": controller_weight})
        errs = force_errors(model, [val[j] for j in judge], [feats_va[j] for j in judge], settle)
        rmse = float(np.sqrt(np.mean([e[0] ** 2 for e in errs])))
        scan.append({"eta": eta, "val_rmse": rmse, "val_max": max(e[1] for e in errs)})
        if best is None or rmse < best[0]:
            best = (rmse, model)
    model = best[1]
    train_errs = force_errors(model, train, feats_tr, settle)
    record = {
        "algorithm": "linear least squares on the output layer (normal equations, ridge), eta by validation grid",
        "bank": {"kappa": list(map(float, kappa)), "beta": list(map(float, beta))},
        "scan": scan,
        "eta": model.eta,
        "settle_s": settle,
        "max_velocity": float(max(np.abs(t.v).max() for t in train)),
        "ridge": ridge,
        "train_rmse": float(np.sqrt(np.mean([e[0] ** 2 for e in train_errs]))),
        "eta_judged_on": f"{len(judge)} validation tests (varying-current family)",
        "controller_weight": controller_weight,
        "val_rmse_judged": best[0],
        "val_rmse": float(np.sqrt(np.mean([e[0] ** 2 for e in force_errors(model, val, feats_va, settle)]))),
        "time_s": time.perf_counter() - t0,
    }
    return model, record


def fit_inverse(
    forward: GatedModel,
    tests: Sequence[DamperTest],
    hold_grid: Sequence[float] = DEFAULT_HOLD_GRID,
    settle: float = DEFAULT_SETTLE,
    progress: bool = True,
) -> tuple[GatedInverse, dict[str, Any]]:
    """The matched inverse, its hold force D chosen on constant-current ``tests`` by the current RMSE."""
    t0 = time.perf_counter()
    scan, best = [], None
    for d in tqdm(hold_grid, desc="inverse hold force", disable=not progress, leave=False):
        inv = GatedInverse(forward, float(d))
        errs = inverse_errors(inv, tests, settle)
        rmse = float(np.sqrt(np.mean([e[0] ** 2 for e in errs])))
        scan.append({"hold_force": float(d), "rmse": rmse, "max": max(e[1] for e in errs)})
        if best is None or rmse < best[0]:
            best = (rmse, inv)
    return best[1], {"hold_scan": scan, "hold_force": best[1].hold_force, "time_s": time.perf_counter() - t0}


def inverse_errors(inverse: Any, tests: Sequence[DamperTest], settle: float = DEFAULT_SETTLE):
    """Per test: (RMSE, max |e|) in A of the inverse model's current, fed the measured force and motion
    (all tests stepped side by side)."""
    f, x, v = _padded(tests, "force", "x", "v")
    est_all = inverse.simulate(np.stack([f, x, v], axis=-1))
    out = []
    for j, test in enumerate(tests):
        e = (est_all[: len(test), j] - test.current)[_scored(test, settle)]
        out.append((float(np.sqrt(np.mean(e * e))), float(np.abs(e).max())))
    return out
