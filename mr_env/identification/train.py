"""Identification of the forward (Hammerstein) and inverse RNN models by Levenberg–Marquardt.

``mrdamper identify DATA -o MODEL`` (paper Sec. II-B, III-A):

* **forward**: Elman network (current A, displacement m, velocity m/s -> w, N) followed by the fixed linear
  block G(s) of eq. (1); the loss is the MSE between G∘RNN and the measured force, so the Jacobian is the
  network's output Jacobian (RTRL through the recurrence) filtered by G. Trained on every test, including
  the time-varying-current tests: constant-current tests alone say nothing about the current dynamics.
* **inverse**: two-hidden-layer Elman network (measured force N, displacement m, velocity m/s -> commanded
  current A); trained on the constant-current tests by default (``--inverse-varying`` adds the others).

Data handling. Before anything else the tests are split 70 % / 30 % with ``data.split_train_validation``
(its default: whole tests, validation tests spread evenly over velocities and currents, e.g. 0.2, 0.5,
0.8 A at 0.131 m/s); validation tests only choose the stopping iteration (early stopping, best validation
MSE kept, as MATLAB's trainlm) and the best restart; they never enter gradients or normalisation ranges.
The network runs at the data's sample time (the recurrence is per sample, so training happens at the
model's ts, 1e-4 s for the rig). To bound memory and time, each constant-current test contributes its last
``cycles`` periods (steady state) and each time-varying-current test ``varying_windows`` windows spread
over it, cut into windows of ``window`` seconds (at most ``max_windows`` per constant-current test).
Every window starts from the zero state; its first ``washout`` seconds (RNN and linear-block start-up)
are not in the loss, and the loss takes every ``stride``-th sample after that (adjacent samples at 10 kHz
carry almost the same information; the recurrence and its sensitivities still run at every sample).
Inputs and output are mapped to [-1, 1] over the training windows (Remark 1). Memory is dominated by the
Jacobian, (residuals x parameters) doubles: 37,800 x 151 (46 MB) for the shipped forward model.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mr_env.identification.data import DamperTest
from mr_env.identification.lm import LMResult, levenberg_marquardt
from mr_env.plants.elman_net import ElmanNet, Normalization
from mr_env.plants.linear_block import LinearBlock, LinearBlockParams
from mr_env.plants.model_file import load_model
from mr_env.plants.rnn import (
    FORWARD_INPUTS,
    FORWARD_OUTPUT,
    INVERSE_INPUTS,
    INVERSE_OUTPUT,
    RNNModel,
)

KINDS = ("forward", "inverse")
DEFAULT_HIDDEN = {"forward": (10,), "inverse": (10, 10)}
#: Start-up time excluded from the full-test validation metrics (s): RNN state and G(s) settle.
DEFAULT_SETTLE = 0.05


# --------------------------------------------------------------------------------------------------------
# test properties
def is_constant_current(test: DamperTest, tol: float = 1e-9) -> bool:
    """True when the commanded current never changes during the test."""
    return bool(np.ptp(test.current) <= tol)


def test_frequency(test: DamperTest) -> float | None:
    """Excitation frequency in Hz from the test's metadata, if it records one."""
    for key in ("frequency", "frequency_hz", "f"):
        value = test.meta.get(key)
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    return None


def test_max_velocity(test: DamperTest) -> float:
    """Peak piston velocity (m/s): the metadata's nominal value if any, else max |v| rounded to 1 mm/s."""
    for key in ("v_max", "max_velocity", "velocity_max"):
        value = test.meta.get(key)
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    f, amp = test_frequency(test), test.meta.get("amplitude")
    if f is not None and isinstance(amp, (int, float)) and amp > 0:
        return round(2 * math.pi * f * float(amp), 3)
    return round(float(np.max(np.abs(test.v))), 3)


def test_current(test: DamperTest) -> float | None:
    """The constant commanded current (A) of a constant-current test, else None."""
    return round(float(test.current[0]), 3) if is_constant_current(test) else None


def model_io(test: DamperTest, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Model inputs (T, 3) and target (T,) of a test: forward (i, x, v) -> F, inverse (F, x, v) -> i."""
    if kind == "forward":
        return np.stack([test.current, test.x, test.v], axis=1), np.asarray(test.force, float)
    if kind == "inverse":
        return np.stack([test.force, test.x, test.v], axis=1), np.asarray(test.current, float)
    raise ValueError(f"model kind must be one of {KINDS}, got {kind!r}")


# --------------------------------------------------------------------------------------------------------
# windows
@dataclass
class WindowConfig:
    """How tests are cut into training windows (see the module docstring); times in s.

    Constant-current tests contribute their last ``cycles`` periods (at most ``max_windows`` windows),
    time-varying-current tests ``varying_windows`` windows spread over the whole test.
    """

    cycles: float | None = 1.0
    window: float = 0.12
    washout: float = 0.02
    stride: int = 10
    max_windows: int | None = None
    #: windows per time-varying-current test (evenly spread over the whole test; None: all)
    varying_windows: int | None = 12

    def __post_init__(self) -> None:
        if self.window <= self.washout or self.washout < 0:
            raise ValueError(f"need 0 <= washout < window, got washout={self.washout}, window={self.window}")
        if self.stride < 1:
            raise ValueError(f"stride must be >= 1, got {self.stride}")
        if self.cycles is not None and self.cycles <= 0:
            raise ValueError(f"cycles must be positive or None, got {self.cycles}")


@dataclass
class Windows:
    """Equal-length windows of several tests: inputs (T, n, k), target (T, n) in SI; loss rows ``keep``."""

    inputs: np.ndarray
    target: np.ndarray
    keep: np.ndarray
    test_index: np.ndarray
    start: np.ndarray

    @property
    def n_loss_samples(self) -> int:
        """Number of residuals (kept samples times windows)."""
        return int(self.keep.size * self.inputs.shape[1])


def segment(test: DamperTest, cycles: float | None) -> slice:
    """The last ``cycles`` periods of a test (whole test without a known frequency or for None)."""
    f = test_frequency(test)
    n = len(test)
    if cycles is None or f is None:
        return slice(0, n)
    length = int(round(cycles / f / test.ts))
    return slice(max(0, n - length), n)


def make_windows(tests: Sequence[DamperTest], kind: str, config: WindowConfig) -> Windows:
    """Cut the tests into equal-length windows (a shorter test gives one window if long enough)."""
    if not tests:
        raise ValueError("no tests to make training windows from")
    ts = tests[0].ts
    for t in tests:
        if not math.isclose(t.ts, ts, rel_tol=1e-6):
            raise ValueError(
                f"tests have different sample times ({t.name}: {t.ts:g} s, {tests[0].name}: {ts:g} s); resample them"
            )
    length = int(round(config.window / ts))
    wash = int(round(config.washout / ts))
    ins, tgts, idx, starts = [], [], [], []
    for i, test in enumerate(tests):
        constant = is_constant_current(test)
        seg = segment(test, config.cycles if constant else None)
        n_seg = seg.stop - seg.start
        if n_seg < length:
            if len(test) < length:
                continue  # too short for a window
            seg = slice(len(test) - length, len(test))
            n_seg = length
        count = n_seg // length
        offsets = seg.start + (n_seg - count * length) + length * np.arange(count)  # end-aligned
        cap = config.max_windows if constant else config.varying_windows
        if cap is not None and count > cap:
            pick = np.round(np.linspace(0, count - 1, cap)).astype(int)
            offsets = offsets[np.unique(pick)]
        x, y = model_io(test, kind)
        for o in offsets:
            ins.append(x[o : o + length])
            tgts.append(y[o : o + length])
            idx.append(i)
            starts.append(int(o))
    if not ins:
        raise ValueError(f"every test is shorter than one window of {config.window} s")
    return Windows(
        inputs=np.stack(ins, axis=1),
        target=np.stack(tgts, axis=1),
        keep=np.arange(wash, length, config.stride),
        test_index=np.asarray(idx),
        start=np.asarray(starts),
    )


# --------------------------------------------------------------------------------------------------------
# the least-squares problem
class Problem:
    """Residuals ``(model - target) / out_scale`` at the kept samples of a set of windows.

    For the forward model the network output passes through the linear block (exact ZOH at ``ts``).
    """

    def __init__(
        self, net: ElmanNet, norm: Normalization, windows: Windows, ts: float, linear: LinearBlockParams | None
    ) -> None:
        self.net, self.norm, self.windows = net, norm, windows
        self.xn = norm.norm_inputs(windows.inputs)
        self.scale, self.offset = norm.out_scale, norm.out_offset
        self.target = windows.target[windows.keep] / self.scale
        self.block = LinearBlock(ts, linear) if linear is not None else None
        self.linear = (self.block.Ad, self.block.Bd, self.block.params.gain) if self.block else None

    def residual_jacobian(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """r (M,) and J (M, P)."""
        y, jac = self.net.jacobian(theta, self.xn, self.windows.keep, self.scale, self.offset, self.linear)
        r = y / self.scale - self.target
        jac /= self.scale
        return r.ravel(), jac.reshape(-1, jac.shape[-1])

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """r (M,) without the Jacobian."""
        y = self.net.outputs(theta, self.xn) * self.scale + self.offset
        if self.block is not None:
            y = self.block.simulate(y)
        return (y[self.windows.keep] / self.scale - self.target).ravel()

    def mse(self, theta: np.ndarray) -> float:
        """Mean squared residual (normalised units)."""
        r = self.residual(theta)
        return float(np.mean(r * r))


# --------------------------------------------------------------------------------------------------------
# training
@dataclass
class TrainConfig:
    """Training settings; see :func:`train_model`. Times in s."""

    kind: str = "forward"
    hidden: tuple[int, ...] | None = None
    max_iter: int = 100
    seed: int = 0
    restarts: int = 1
    restart_iter: int = 5
    mu0: float = 1e-3
    damping: str = "identity"
    max_fail: int = 6
    time_limit: float | None = None
    recurrent_scale: float = 0.1
    windows: WindowConfig = field(default_factory=WindowConfig)
    validation_windows: WindowConfig | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"model kind must be one of {KINDS}, got {self.kind!r}")
        if self.hidden is None:
            self.hidden = DEFAULT_HIDDEN[self.kind]
        self.hidden = tuple(int(h) for h in self.hidden)
        if self.restarts < 1 or self.max_iter < 1:
            raise ValueError("restarts and max_iter must be >= 1")


@dataclass
class TrainResult:
    """A trained model, its LM result and a description of the run."""

    model: RNNModel
    lm: LMResult
    info: dict[str, Any]


def _progress(total: int, desc: str, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="it", leave=True, dynamic_ncols=True)


def train_model(
    train_tests: Sequence[DamperTest],
    val_tests: Sequence[DamperTest],
    config: TrainConfig,
    progress: bool = False,
    data_description: str = "",
    log: Callable[[str], None] | None = None,
    split_description: str = "",
) -> TrainResult:
    """Identify one model (``config.kind``) by Levenberg–Marquardt with validation early stopping.

    ``train_tests`` give gradients and normalisation ranges; ``val_tests`` (may be empty) only the early
    stopping loss. With ``restarts > 1`` several Nguyen–Widrow initialisations are trained for
    ``restart_iter`` iterations and the best (validation, else training, loss) is trained on.
    """
    t0 = time.perf_counter()
    kind = config.kind
    if not train_tests:
        raise ValueError("no training tests")
    ts = float(f"{train_tests[0].ts:.12g}")  # the median spacing, without floating-point dust (1e-4, not 9.99...e-5)
    win = make_windows(train_tests, kind, config.windows)
    norm = Normalization.from_data(win.inputs.reshape(-1, 3), win.target)
    net = ElmanNet(3, config.hidden)
    linear = LinearBlockParams() if kind == "forward" else None
    problem = Problem(net, norm, win, ts, linear)
    val_problem = None
    if val_tests:
        vwin = make_windows(val_tests, kind, config.validation_windows or config.windows)
        val_problem = Problem(net, norm, vwin, ts, linear)
    rng = np.random.default_rng(config.seed)
    scale2 = norm.out_scale**2
    unit = FORWARD_OUTPUT[1] if kind == "forward" else INVERSE_OUTPUT[1]
    lm_kw = dict(mu0=config.mu0, damping=config.damping, max_fail=config.max_fail)
    if log:
        log(
            f"{kind}: {len(train_tests)} training tests -> {win.inputs.shape[1]} windows x {win.inputs.shape[0]} "
            f"samples ({win.n_loss_samples} residuals), {net.n_params} parameters; "
            f"{len(val_tests)} validation tests"
        )

    def run(theta: np.ndarray, iters: int, desc: str, time_limit: float | None) -> LMResult:
        bar = _progress(iters, desc, progress)

        def callback(entry: dict[str, float]) -> None:
            if bar is None:
                return
            if entry["iteration"] > 0:
                bar.update(1)
            post = {"train_mse": f"{entry['loss'] * scale2:.4g} {unit}²", "mu": f"{entry['mu']:.0e}"}
            if "val_loss" in entry:
                post["val_mse"] = f"{entry['val_loss'] * scale2:.4g} {unit}²"
            bar.set_postfix(post)

        try:
            return levenberg_marquardt(
                problem.residual_jacobian, theta, problem.residual,
                val_problem.mse if val_problem else None,
                max_iter=iters, time_limit=time_limit, callback=callback, **lm_kw,
            )  # fmt: skip
        finally:
            if bar is not None:
                bar.close()

    stages = []

    def init() -> np.ndarray:
        return net.init_params(rng, config.recurrent_scale)

    theta = init()
    if config.restarts > 1:
        best = None
        for k in range(config.restarts):
            th = theta if k == 0 else init()
            res = run(th, config.restart_iter, f"{kind} restart {k + 1}/{config.restarts}", None)
            score = res.val_loss if res.val_loss is not None else res.loss
            stages.append({"stage": f"restart {k + 1}", "loss": res.loss, "val_loss": res.val_loss,
                           "iterations": res.n_iter})  # fmt: skip
            if best is None or score < best[0]:
                best = (score, res.theta)
        theta = best[1]
    remaining = None if config.time_limit is None else max(1.0, config.time_limit - (time.perf_counter() - t0))
    lm = run(theta, config.max_iter, kind, remaining)
    elapsed = time.perf_counter() - t0

    inputs, output = (FORWARD_INPUTS, FORWARD_OUTPUT) if kind == "forward" else (INVERSE_INPUTS, INVERSE_OUTPUT)
    info = {
        "data": data_description,
        "train_tests": [t.name for t in train_tests],
        "validation_tests": [t.name for t in val_tests],
        "split": (split_description + "; " if split_description else "")
        + "validation tests only choose the stopping iteration (and the restart)",
        "windows": asdict(config.windows),
        "n_windows": int(win.inputs.shape[1]),
        "window_samples": int(win.inputs.shape[0]),
        "n_residuals": win.n_loss_samples,
        "algorithm": f"Levenberg-Marquardt ({config.damping} damping, mu0 {config.mu0:g}), RTRL Jacobian"
        + (" through G(s)" if kind == "forward" else ""),
        "init": f"Nguyen-Widrow, recurrent std {config.recurrent_scale:g}/sqrt(H), {config.restarts} restart(s)",
        "seed": config.seed,
        "max_iter": config.max_iter,
        "iterations": lm.n_iter,
        "best_iteration": lm.best_iteration,
        "stop_reason": lm.reason,
        "train_mse": lm.loss * scale2,
        "val_mse": None if lm.val_loss is None else lm.val_loss * scale2,
        "mse_unit": f"{unit}^2",
        "time_s": round(elapsed, 1),
        "stages": stages,
    }
    model = RNNModel(
        kind=kind,
        hidden=config.hidden,
        theta=lm.theta,
        normalization=norm,
        ts=ts,
        inputs=inputs,
        output=output,
        metadata={"training": info},
        linear_block=asdict(linear) if linear is not None else None,
    )
    return TrainResult(model, lm, info)


# --------------------------------------------------------------------------------------------------------
# validation on whole tests
def evaluation_mask(test: DamperTest, settle: float = DEFAULT_SETTLE) -> np.ndarray:
    """Samples used for metrics: the last full period of a generated constant-current periodic test (its
    steady state, as the paper's figures show), else every sample after the first ``settle`` s.

    Measured tests (``meta["kind"] == "measured"``) are always scored over the whole test: the UTFSM
    recordings ramp the stroke up at the start and stop mid-cycle, so their last period is no steady state.
    """
    mask = test.t - test.t[0] >= settle
    f = test_frequency(test)
    periodic = is_constant_current(test) and f is not None and test.meta.get("kind") != "measured"
    if periodic and test.t[-1] - test.t[0] >= 1.0 / f + settle:
        mask &= test.t >= test.t[-1] - 1.0 / f
    return mask


def predict(model: RNNModel, test: DamperTest) -> np.ndarray:
    """The model's prediction over a whole test from rest: force (N) for forward, current (A) for inverse."""
    from mr_env.plants.gated import GatedModel

    x, _ = model_io(test, model.kind)
    if isinstance(model, GatedModel):  # the data sets' convention: w_k from the currents before t_k
        lb = LinearBlockParams(**model.linear_block) if model.linear_block else LinearBlockParams()
        return LinearBlock(model.ts, lb).simulate(model.nonlinear_force(test.current, test.x, test.v))
    y = model.simulate(x)
    if model.kind == "forward":
        lb = LinearBlockParams(**model.linear_block) if model.linear_block else LinearBlockParams()
        y = LinearBlock(model.ts, lb).simulate(y)
    return y


def predict_many(model: Any, tests: Sequence[DamperTest]) -> list[np.ndarray]:
    """:func:`predict` for every test; a gated model steps the tests of one length side by side."""
    from mr_env.plants.gated import GatedModel
    from mr_env.plants.gated_inverse import GatedInverse

    if not isinstance(model, (GatedModel, GatedInverse)):
        return [predict(model, t) for t in tests]
    out: list[Any] = [None] * len(tests)
    for length in sorted({len(t) for t in tests}):
        group = [j for j, t in enumerate(tests) if len(t) == length]
        cols = {f: np.stack([getattr(tests[j], f) for j in group], axis=1) for f in ("current", "x", "v", "force")}
        if isinstance(model, GatedModel):
            lb = LinearBlockParams(**model.linear_block) if model.linear_block else LinearBlockParams()
            y = LinearBlock(model.ts, lb).simulate(model.nonlinear_force(cols["current"], cols["x"], cols["v"]))
        else:
            y = model.simulate(np.stack([cols["force"], cols["x"], cols["v"]], axis=-1))
        for c, j in enumerate(group):
            out[j] = y[:, c]
    return out


def evaluate(
    model: RNNModel, tests: Sequence[DamperTest], split: str = "", settle: float = DEFAULT_SETTLE
) -> list[dict[str, Any]]:
    """Per-test RMSE and max |error| of a model simulated over each whole test (see :func:`evaluation_mask`)."""
    from mr_env.metrics import max_abs_error, rmse

    rows = []
    for test, y in zip(tests, predict_many(model, tests), strict=True):
        _, target = model_io(test, model.kind)
        err = y - target
        m = evaluation_mask(test, settle)
        rows.append({
            "test": test.name,
            "split": split,
            "v_max": test_max_velocity(test),
            "current": test_current(test),
            "rmse": rmse(err[m]),
            "max_error": max_abs_error(err[m]),
            "target_range": float(np.ptp(target[m])),
            "target_rms": rmse(target[m]),
        })  # fmt: skip
    return rows


def summarize(rows: Sequence[dict[str, Any]], unit: str) -> dict[str, Any]:
    """Group per-test metrics by peak velocity (and current): RMSE over the group, max of max |error|."""
    groups: dict[float, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["v_max"], []).append(r)
    by_v = {}
    for v in sorted(groups):
        g = groups[v]
        by_v[f"{v:g}"] = {
            "rmse": float(np.sqrt(np.mean([r["rmse"] ** 2 for r in g]))),
            "max_error": max(r["max_error"] for r in g),
            "n_tests": len(g),
        }
    return {
        "unit": unit,
        "overall": {
            "rmse": float(np.sqrt(np.mean([r["rmse"] ** 2 for r in rows]))) if rows else None,
            "max_error": max((r["max_error"] for r in rows), default=None),
            # pooled RMSE over pooled RMS of the target (the rig-vs-measured benchmark's second figure)
            "relative_rmse": float(
                np.sqrt(np.sum([r["rmse"] ** 2 for r in rows]) / np.sum([r["target_rms"] ** 2 for r in rows]))
            )
            if rows and any(r["target_rms"] > 0 for r in rows)
            else None,
            "n_tests": len(rows),
        },
        "by_velocity": by_v,
        "tests": list(rows),
    }


def format_table(rows: Sequence[dict[str, Any]], unit: str, title: str = "") -> str:
    """Plain-text table of per-test metrics."""
    lines = [title] if title else []
    lines.append(f"{'test':<28} {'split':<10} {'v_max':>7} {'I (A)':>6} {'RMSE':>9} {'max|e|':>9}  [{unit}]")
    for r in sorted(rows, key=lambda r: (r["v_max"], r["current"] if r["current"] is not None else -1, r["test"])):
        cur = "var" if r["current"] is None else f"{r['current']:.2f}"
        lines.append(
            f"{r['test'][:28]:<28} {r['split']:<10} {r['v_max']:7.3f} {cur:>6} {r['rmse']:9.4g} {r['max_error']:9.4g}"
        )
    return "\n".join(lines)


def validation_report(model: RNNModel, train: Sequence[DamperTest], val: Sequence[DamperTest]) -> dict[str, Any]:
    """Metrics on the validation tests (and, for reference, the training tests) of a model."""
    unit = model.output.unit
    use = (lambda t: is_constant_current(t)) if model.kind == "inverse" else (lambda t: True)
    val_rows = evaluate(model, [t for t in val if use(t)], "validation")
    train_rows = evaluate(model, [t for t in train if use(t)], "train")
    return {"validation": summarize(val_rows, unit), "train": summarize(train_rows, unit)}


# --------------------------------------------------------------------------------------------------------
# data loading and the CLI
def load_tests(path: str | Path, ts: float | None = None) -> tuple[list[DamperTest], str]:
    """Tests from a data set file (``dataset_format.read_dataset``), a folder of UTFSM tests (``utfsm.read_utfsm``) or
    ``"utfsm"`` (the 30 measured tests shipped with the package, where no such file exists), optionally
    resampled to ``ts`` (s); returns them and a one-line description."""
    from mr_env.identification import data, utfsm
    from mr_env.identification.dataset_format import read_dataset

    path = utfsm.UTFSM_DIR if str(path) == "utfsm" and not Path(path).exists() else Path(path)
    if path.is_dir():
        where = "mr_env/data/utfsm-sine-tests (shipped)" if path.resolve() == utfsm.UTFSM_DIR else path
        tests, what = list(utfsm.read_utfsm(path)), f"UTFSM measured tests in {where}"
    else:
        tests, what = list(read_dataset(path)), f"data set {path}"
    if not tests:
        raise ValueError(f"{path}: no tests")
    if ts is not None:
        tests = [data.resample(t, ts) for t in tests]
        what += f", resampled to ts = {ts:g} s"
    seeds = {t.meta.get("seed") for t in tests}
    if len(seeds) == 1 and None not in seeds:
        what += f", generated with seed {seeds.pop()}"
    sample_times = sorted({round(t.ts, 12) for t in tests})
    if len(sample_times) > 1:
        raise ValueError(f"{path}: tests have sample times {sample_times} s; pass --ts to resample them to one")
    return tests, what + f" ({len(tests)} tests, ts = {tests[0].ts:g} s)"


def select_tests(tests: Sequence[DamperTest], patterns: Sequence[str] | None) -> list[DamperTest]:
    """Tests whose name matches any of the shell-style ``patterns`` (all for None)."""
    if not patterns:
        return list(tests)
    chosen = [t for t in tests if any(fnmatch.fnmatchcase(t.name, p) for p in patterns)]
    if not chosen:
        raise ValueError(f"no test matches {list(patterns)} (names look like {tests[0].name!r})")
    return chosen


def _hidden(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"hidden sizes are comma-separated integers, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"hidden sizes must be positive, got {text!r}")
    return sizes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``mrdamper identify``."""
    parser.add_argument("data", help="data set file (mrdamper generate-data) or a folder of UTFSM tests")
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        help="model file (.json); with --model both, a folder receiving forward.json and inverse.json",
    )
    parser.add_argument("--model", choices=("forward", "inverse", "both"), default="forward")
    parser.add_argument(
        "--structure", choices=("gated", "elman"), default="gated",
        help="gated: the current-gated hysteretic RNN with the coil lag in front (the shipped default, fitted by "
        "least squares in seconds to minutes; its inverse is matched to it, so --model inverse needs --forward); "
        "elman: the paper's Elman networks trained by Levenberg-Marquardt (default: %(default)s)",
    )  # fmt: skip
    parser.add_argument("--forward", default=None, help="gated --model inverse: the forward model file to match")
    parser.add_argument("--kappa", default=None, help="gated: comma-separated flip rates of the units, 1/m")
    parser.add_argument("--beta", default=None, help="gated: comma-separated relaxation speeds of the units, m/s")
    parser.add_argument(
        "--eta", default=None,
        help="gated: the coil-lag rate in 1/s (default 190, Spencer's value), or comma-separated rates to choose "
        "from by the RMSE on the varying-current validation tests",
    )  # fmt: skip
    parser.add_argument(
        "--top-current",
        type=float,
        default=None,
        help="gated: identified current range 0-A (default: the data's maximum)",
    )
    parser.add_argument(
        "--hidden",
        type=_hidden,
        default=None,
        help="hidden layer sizes, e.g. 10 or 10,10 (default: forward 10, inverse 10,10; not with --model both)",
    )
    parser.add_argument("--iterations", type=int, default=100, help="maximum LM iterations (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="initialisation seed (default 0)")
    parser.add_argument("--restarts", type=int, default=1, help="initialisations tried for --restart-iter iterations")
    parser.add_argument("--restart-iter", type=int, default=5)
    parser.add_argument("--tests", nargs="+", metavar="GLOB", help="use only tests whose name matches")
    parser.add_argument(
        "--cycles",
        type=float,
        default=1.0,
        help="last periods of each periodic test used for training (0: whole test; default 1)",
    )
    parser.add_argument("--window", type=float, default=0.12, help="training window length, s (default 0.12)")
    parser.add_argument("--washout", type=float, default=0.02, help="start of each window left out of the loss, s")
    parser.add_argument("--stride", type=int, default=10, help="loss uses every STRIDE-th sample (default 10)")
    parser.add_argument(
        "--max-windows",
        type=int,
        default=None,
        help="at most this many windows per constant-current test (default: all)",
    )
    parser.add_argument(
        "--varying-windows",
        type=int,
        default=12,
        help="windows per time-varying-current test, spread over it (default 12)",
    )
    parser.add_argument("--ts", type=float, default=None, help="resample the tests to this sample time (s) first")
    parser.add_argument("--fraction", type=float, default=0.7, help="training fraction of the tests (default 0.7)")
    parser.add_argument(
        "--inverse-varying", action="store_true", help="also train the inverse model on time-varying-current tests"
    )
    parser.add_argument(
        "--damping",
        choices=("identity", "marquardt"),
        default="identity",
        help="LM damping matrix: mu*I (trainlm) or mu*diag(J^T J)",
    )
    parser.add_argument(
        "--max-fail",
        type=int,
        default=6,
        help="early stopping: iterations without a new best validation MSE (default 6)",
    )
    parser.add_argument("--time-limit", type=float, default=None, help="stop each model's training after this many s")
    parser.add_argument("--report", default=None, help="write the validation report JSON here")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _floats(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"expected comma-separated numbers, got {text!r}") from None


def _validation_summary(report: dict) -> dict:
    """The per-split summaries of :func:`validation_report` (no per-test rows) for a model's metadata."""
    return {k: {"unit": r["unit"], "overall": r["overall"], "by_velocity": r["by_velocity"]} for k, r in report.items()}


def _run_gated(args: argparse.Namespace, train_tests, val_tests, desc: str) -> int:
    """``mrdamper identify --structure gated``: least-squares fit of the gated forward model and its inverse."""
    from mr_env.identification import gated_fit
    from mr_env.plants.gated import GatedModel

    command = "mrdamper " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["identify"] else None
    out = Path(args.output)
    kw = {}
    for key, name in (("kappa", "kappa"), ("beta", "beta"), ("eta_grid", "eta")):
        values = _floats(getattr(args, name))
        if values:
            kw[key] = values
    top = args.top_current or float(max(np.max(t.current) for t in train_tests))
    split = (
        f"data.split_train_validation(fraction={args.fraction:g}): "
        f"{len(train_tests)} train / {len(val_tests)} validation"
    )
    reports = {}
    forward = None
    if args.model in ("forward", "both"):
        print(f"gated forward model on {desc}; {split}")
        forward, rec = gated_fit.fit_gated(
            train_tests, val_tests, current_range=(0.0, top), progress=not args.quiet, **kw
        )
        rec.update({"data": desc, "split": split, "command": command})
        forward.metadata["training"] = rec
        report = validation_report(forward, train_tests, val_tests)
        forward.metadata["validation"] = _validation_summary(report)
        path = out / "forward.json" if args.model == "both" else out
        forward.save(path)
        rmse, secs = rec["val_rmse"], rec["time_s"]
        print(f"forward: eta {forward.eta:g} 1/s, validation RMSE {rmse:.2f} N, {secs:.0f} s -> {path}")
        print(format_table(report["validation"]["tests"], "N", "forward model, validation tests:"))
        reports["forward"] = {"model": str(path), "training": rec, **report}
    if args.model in ("inverse", "both"):
        if forward is None:
            if not args.forward:
                raise ValueError("--structure gated --model inverse needs --forward FILE (the forward model to match)")
            forward = load_model(args.forward, ts=train_tests[0].ts)
            if not isinstance(forward, GatedModel):
                raise ValueError(
                    f"--forward {args.forward}: a gated inverse matches a gated forward model, got {forward!r}"
                )
        const_tr = [t for t in train_tests if is_constant_current(t)]
        inverse, rec = gated_fit.fit_inverse(forward, const_tr, progress=not args.quiet)
        rec.update({"data": desc, "split": split, "command": command, "forward": forward.source or "(fitted here)"})
        inverse.metadata["training"] = rec
        report = validation_report(inverse, train_tests, val_tests)
        inverse.metadata["validation"] = _validation_summary(report)
        path = out / "inverse.json" if args.model == "both" else out
        inverse.save(path)
        print(f"inverse: hold force {inverse.hold_force:g} N, {rec['time_s']:.0f} s -> {path}")
        print(format_table(report["validation"]["tests"], "A", "inverse model, validation tests:"))
        reports["inverse"] = {"model": str(path), "training": rec, **report}
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(reports, indent=1, default=float) + "\n")
        print(f"report -> {args.report}")
    return 0


def run(args: argparse.Namespace) -> int:
    """``mrdamper identify``: train, save, print the validation report."""
    from mr_env.identification import data

    if args.model == "both" and args.hidden:
        raise ValueError("--hidden sets one model's layers; identify forward and inverse separately to change them")
    tests, desc = load_tests(args.data, args.ts)
    tests = select_tests(tests, args.tests)
    train_tests, val_tests = data.split_train_validation(tests, fraction=args.fraction)
    if args.structure == "gated":
        return _run_gated(args, train_tests, val_tests, desc)
    kinds = KINDS if args.model == "both" else (args.model,)
    out = Path(args.output)
    # the command line, when run as `mrdamper identify ...` (not when called from Python)
    command = "mrdamper " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["identify"] else None
    reports = {}
    for kind in kinds:
        tr, va = train_tests, val_tests
        if kind == "inverse" and not args.inverse_varying:
            tr, va = [t for t in tr if is_constant_current(t)], [t for t in va if is_constant_current(t)]
        config = TrainConfig(
            kind=kind, hidden=args.hidden if args.hidden and len(kinds) == 1 else None, max_iter=args.iterations,
            seed=args.seed, restarts=args.restarts, restart_iter=args.restart_iter, time_limit=args.time_limit,
            damping=args.damping, max_fail=args.max_fail,
            windows=WindowConfig(args.cycles or None, args.window, args.washout, args.stride, args.max_windows,
                                 args.varying_windows),
        )  # fmt: skip
        split = (
            f"data.split_train_validation(fraction={args.fraction:g}) with its defaults: whole tests, "
            f"{len(tr)} train / {len(va)} validation"
        )
        result = train_model(tr, va, config, not args.quiet, desc, print, split)
        result.model.metadata["training"]["command"] = command
        report = validation_report(result.model, tr, va)
        result.model.metadata["validation"] = _validation_summary(report)
        path = out / f"{kind}.json" if len(kinds) > 1 else out
        result.model.save(path)
        info = result.info
        print(
            f"{kind}: {info['iterations']} LM iterations ({info['stop_reason']}), best at {info['best_iteration']}, "
            f"train MSE {info['train_mse']:.4g}, validation MSE {info['val_mse'] or float('nan'):.4g} "
            f"{info['mse_unit']}, {info['time_s']} s -> {path}"
        )
        print(format_table(report["validation"]["tests"], result.model.output.unit, f"{kind} model, validation tests:"))
        reports[kind] = {"model": str(path), "training": info, **report}
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(reports, indent=1, default=float) + "\n")
        print(f"report -> {args.report}")
    return 0
