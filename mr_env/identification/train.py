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

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from mr_env.identification.data import DamperTest
from mr_env.identification.lm import LMResult, levenberg_marquardt
from mr_env.identification.properties import KINDS
from mr_env.identification.windows import WindowConfig, Windows, make_windows
from mr_env.plants.elman_net import ElmanNet, Normalization
from mr_env.plants.linear_block import LinearBlock, LinearBlockParams
from mr_env.plants.rnn import (
    FORWARD_INPUTS,
    FORWARD_OUTPUT,
    INVERSE_INPUTS,
    INVERSE_OUTPUT,
    RNNModel,
)

DEFAULT_HIDDEN = {"forward": (10,), "inverse": (10, 10)}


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
