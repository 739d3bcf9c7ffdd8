"""Elman-type recurrent networks in physical units: the paper's structure for the Hammerstein model's nonlinear
block and the inverse model (shipped as ``forward-elman`` / ``inverse-elman``; the default models are the gated
hysteretic RNN of :mod:`mr_env.plants.gated`, which :func:`load_model` also loads).

The network in normalised units (its structure, the parameter vector ``theta``, the RTRL Jacobian) and the
``mapminmax`` normalisation are :mod:`mr_env.plants.elman_net`; this module holds the model in physical units
(:class:`RNNModel`), its fused batched stepping (:class:`RNNStepper`) and its file format.

* forward model: inputs (current A, displacement m, velocity m/s), one hidden layer of 10, output the
  nonlinear block's force (N), which feeds the linear block G(s) (``mr_env.plants.linear_block``);
* inverse model: inputs (force N, displacement m, velocity m/s), two hidden layers of 10 (each fed back its
  own previous output, the same recurrent structure as the forward model), output the coil current (A).

The recurrent state is per sample, so a model only runs at the sample time it was identified at; the state
starts at ``h = 0`` (``reset``).

Model files are JSON (one small file: weights, normalisation, sample time, signal names and units,
training description, validation metrics, seed, format version); see :func:`load_model`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mr_env.plants.elman_net import ElmanNet, Normalization
from mr_env.plants.model_file import TS_RTOL, SignalSpec, file_header, register_format

#: Identifier and versions of the model file format.
FORMAT = "mrdamper-rnn"
FORMAT_VERSION = 1
SUPPORTED_VERSIONS = (1,)

FORWARD_INPUTS = (("current", "A"), ("displacement", "m"), ("velocity", "m/s"))
FORWARD_OUTPUT = ("force_nl", "N")
INVERSE_INPUTS = (("force", "N"), ("displacement", "m"), ("velocity", "m/s"))
INVERSE_OUTPUT = ("current", "A")


# --------------------------------------------------------------------------------------------------------
# fused one-sample stepping for the hot paths (env plant, controllers)
class RNNStepper:
    """Batched one-sample stepping of an :class:`RNNModel`, built for the env's and controllers' hot paths.

    Per hidden layer the normalisation, input, context and bias weights are fused into one matrix
    ``M_l = [W_l diag(in_scale), U_l, b_l + W_l in_offset]`` applied to a buffer column ``[in_l; h_l; 1]``,
    so a step is one GEMM and one ``tanh`` per layer, with no allocation. Buffers are feature-major
    (features × copies): every signal of the batch is one contiguous row, and the output layer is a sum of
    ``H`` contiguous rows. The context state ``h`` lives in those buffers (:meth:`get_state`/:meth:`set_state`
    copy it to/from a caller's ``(n, state_dim)`` array, e.g. a policy's SB3 state).

    Copies are independent, and made as reproducible across batch sizes as BLAS allows: the buffers have
    at least two columns (BLAS takes a different, differently-rounded matrix-vector path for one) and the
    output layer is an elementwise product and sum rather than a matrix-vector product. For the shipped
    forward model (one layer, 14 fused inputs) a copy then gives bitwise the same numbers at any batch
    size, which makes a single env and row ``i`` of a vector env identical (``tests/test_vector_env.py``); a
    deeper network (the inverse model) may differ in the last bits between batch sizes.

    Args:
        model: the identified network (physical units).
        n: number of independent copies.
    """

    def __init__(self, model: RNNModel, n: int) -> None:
        if int(n) != n or n < 1:
            raise ValueError(f"batch size n must be a positive integer, got {n!r}")
        self.model = model
        self.n = int(n)
        cols = max(self.n, 2)
        layers, wo, bo = model.net.unpack(model.theta)
        nz = model.normalization
        self.n_inputs = len(model.inputs)
        self._plan = []  # (M, buffer, activation, context rows, next layer's input rows or None) per layer
        bufs, acts, mats = [], [], []
        for li, (w, u, b) in enumerate(layers):
            if li == 0:
                w, b = w * nz.in_scale[None, :], b + w @ nz.in_offset
            h, i = u.shape[0], w.shape[1]
            mats.append(np.ascontiguousarray(np.hstack([w, u, b[:, None]])))
            buf = np.zeros((i + h + 1, cols))
            buf[-1] = 1.0
            bufs.append(buf)
            acts.append(np.zeros((h, cols)))
        self._ctx = [buf[m.shape[1] - 1 - a.shape[0] : -1] for buf, m, a in zip(bufs, mats, acts, strict=True)]
        nxt = [bufs[li + 1][: a.shape[0]] for li, a in enumerate(acts[:-1])] + [None]
        self._plan = list(zip(mats, bufs, acts, self._ctx, nxt, strict=True))
        self._last = acts[-1]
        self._wo = (wo * nz.out_scale)[:, None].copy()
        self._bo = bo * nz.out_scale + nz.out_offset
        self._tmp = np.zeros_like(self._last)
        self._y = np.zeros(cols)
        self._out = self._y[: self.n]
        #: writable view of the physical inputs of the next step, shape ``(n, k)`` (fill, then :meth:`step`)
        self.inputs = bufs[0][: self.n_inputs, : self.n].T
        self.state_dim = int(sum(model.hidden))

    def reset(self, rows: np.ndarray | slice = slice(None)) -> None:
        """Zero the context state of copies ``rows`` (default all)."""
        for ctx in self._ctx:
            ctx[:, rows] = 0.0

    def step(self) -> np.ndarray:
        """Advance every copy one sample on :attr:`inputs`; the output (n,) in the model's output unit.

        The returned array is an internal buffer, overwritten by the next call.
        """
        for m, buf, a, ctx, nxt in self._plan:
            np.matmul(m, buf, out=a)
            np.tanh(a, out=a)
            ctx[...] = a
            if nxt is not None:
                nxt[...] = a
        np.multiply(self._last, self._wo, out=self._tmp)
        np.add.reduce(self._tmp, 0, None, self._y)
        self._y += self._bo
        return self._out

    def get_state(self, out: np.ndarray, rows: slice | None = None) -> None:
        """Copy the context state of copies ``rows`` (default all) into ``out`` (rows, state_dim), layers side
        by side."""
        rows = slice(0, self.n) if rows is None else rows
        off = 0
        for ctx in self._ctx:
            h = ctx.shape[0]
            out[:, off : off + h] = ctx[:, rows].T
            off += h

    def set_state(self, state: np.ndarray, rows: slice | None = None) -> None:
        """Load the context state of copies ``rows`` (default all) from ``state`` (rows, state_dim)."""
        rows = slice(0, self.n) if rows is None else rows
        off = 0
        for ctx in self._ctx:
            h = ctx.shape[0]
            ctx[:, rows] = state[:, off : off + h].T
            off += h

    def simulate(self, inputs: np.ndarray) -> np.ndarray:
        """Run sequences ``inputs`` (T, n, k) from the zero state through this stepper; output (T, n).

        Numerically the same as stepping (so an offline response equals the plant's own stepping).
        """
        x = np.asarray(inputs, dtype=float)
        if x.ndim != 3 or x.shape[1:] != (self.n, self.n_inputs):
            raise ValueError(f"inputs must have shape (T, {self.n}, {self.n_inputs}), got {x.shape}")
        self.reset()
        out = np.empty(x.shape[:2])
        for t in range(x.shape[0]):
            self.inputs[...] = x[t]
            out[t] = self.step()
        return out


# --------------------------------------------------------------------------------------------------------
# the model in physical units
class RNNModel:
    """An identified Elman network in physical units, with batched stepping and metadata.

    Args:
        kind: ``"forward"`` (current, x, v -> nonlinear-block force) or ``"inverse"``
            (force, x, v -> current); free text is allowed for other uses.
        hidden: hidden layer sizes.
        theta: packed parameters (normalised units, see :class:`ElmanNet`).
        normalization: input/output ranges.
        ts: sample time in s the model was identified at (the recurrence is per sample).
        inputs, output: names and units.
        metadata: free JSON-serialisable information (training data, metrics, seed, ...).
        linear_block: for a forward model, the G(s) coefficients its output feeds
            (``{"gain", "a0", "a1"}``), or None.
    """

    def __init__(
        self,
        kind: str,
        hidden: Sequence[int],
        theta: np.ndarray,
        normalization: Normalization,
        ts: float,
        inputs: Sequence[SignalSpec | tuple[str, str]],
        output: SignalSpec | tuple[str, str],
        metadata: Mapping[str, Any] | None = None,
        linear_block: Mapping[str, float] | None = None,
    ) -> None:
        self.kind = str(kind)
        self.inputs = tuple(s if isinstance(s, SignalSpec) else SignalSpec(*s) for s in inputs)
        self.output = output if isinstance(output, SignalSpec) else SignalSpec(*output)
        self.net = ElmanNet(len(self.inputs), hidden)
        self.theta = np.array(theta, dtype=float)
        self.net.unpack(self.theta)  # shape check
        if not np.all(np.isfinite(self.theta)):
            raise ValueError("model weights contain NaN or infinite values")
        if len(normalization.in_min) != len(self.inputs):
            raise ValueError(f"normalisation has {len(normalization.in_min)} inputs, model has {len(self.inputs)}")
        self.normalization = normalization
        if not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
            raise ValueError(f"sample time ts must be a positive number of seconds, got {ts!r}")
        self.ts = float(ts)
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.linear_block = dict(linear_block) if linear_block is not None else None
        self.source: str | None = None
        self.reset(1)

    @property
    def hidden(self) -> tuple[int, ...]:
        """Hidden layer sizes."""
        return self.net.hidden

    @property
    def n_params(self) -> int:
        """Number of weights and biases."""
        return self.net.n_params

    @property
    def state_dim(self) -> int:
        """Context units per copy."""
        return int(sum(self.hidden))

    @property
    def current_range(self) -> tuple[float, float]:
        """Currents (A) the model was identified on: the normalisation range of its current signal."""
        nz = self.normalization
        if self.kind == "inverse":
            return float(nz.out_min), float(nz.out_max)
        return float(nz.in_min[0]), float(nz.in_max[0])

    def stepper(self, n: int) -> RNNStepper:
        """A batched :class:`RNNStepper` of ``n`` copies."""
        return RNNStepper(self, n)

    def set_theta(self, theta: np.ndarray) -> None:
        """Replace the parameters (same structure); resets the state."""
        theta = np.array(theta, dtype=float)
        self.net.unpack(theta)
        self.theta = theta
        self.reset(self.n)

    # -- stepping ----------------------------------------------------------------------------------------
    def reset(self, n: int = 1) -> None:
        """Reset ``n`` independent copies to the zero context state (a fresh :class:`RNNStepper`)."""
        self._stepper = RNNStepper(self, n)
        self.n = self._stepper.n

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """Advance all copies one sample; ``inputs`` (n, k) in the input units, returns the output (n,).

        The returned array is an internal buffer, overwritten by the next call (copy it to keep it).
        """
        x = np.asarray(inputs, dtype=float)
        shape = self._stepper.inputs.shape
        if x.shape != shape and not (x.shape == shape[1:] and self.n == 1):
            raise ValueError(f"inputs must have shape {shape}, got {x.shape}")
        self._stepper.inputs[...] = x
        return self._stepper.step()

    def simulate(self, inputs: np.ndarray) -> np.ndarray:
        """Run whole sequences from the zero state, offline; ``inputs`` (T, k) -> (T,), (T, n, k) -> (T, n).

        Does not touch the stepping state.
        """
        x = np.asarray(inputs, dtype=float)
        if x.ndim not in (2, 3) or x.shape[-1] != len(self.inputs):
            k = len(self.inputs)
            raise ValueError(f"inputs must have shape (T, {k}) or (T, n, {k}), got {x.shape}")
        yn = self.net.outputs(self.theta, self.normalization.norm_inputs(x))
        return self.normalization.denorm_output(yn)

    # -- files -------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The JSON-serialisable file content (format version :data:`FORMAT_VERSION`)."""
        layers, wo, bo = self.net.unpack(self.theta)
        nz = self.normalization
        return {
            **file_header(FORMAT, FORMAT_VERSION, self),
            "hidden": list(self.hidden),
            "structure": (
                "Elman: h_l[t] = tanh(W_l in_l[t] + U_l h_l[t-1] + b_l), in_1 = mapminmax(inputs), "
                "in_l = h_(l-1)[t]; y = out_min + (w_o.h_L[t] + b_o + 1)(out_max - out_min)/2; h = 0 at reset"
            ),
            "normalization": {
                "method": "mapminmax [-1, 1]",
                "input_min": list(nz.in_min),
                "input_max": list(nz.in_max),
                "output_min": nz.out_min,
                "output_max": nz.out_max,
            },
            "layers": [{"W": w.tolist(), "U": u.tolist(), "b": b.tolist()} for w, u, b in layers],
            "output_layer": {"w": wo.tolist(), "b": bo},
            "linear_block": self.linear_block,
            "metadata": self.metadata,
        }

    def save(self, path: str | Path) -> Path:
        """Write the model as JSON to ``path`` (``.json``); returns the path."""
        path = Path(path)
        if path.suffix != ".json":
            raise ValueError(f"model files are JSON; give a path ending in .json, got {str(path)!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")
        return path

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>", ts: float | None = None) -> RNNModel:
        """Build and check a model from file content; every problem raises ValueError naming ``source``."""
        try:
            model = _model_from_dict(d, ts)
        except (KeyError, TypeError, ValueError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            raise ValueError(f"model file {source}: {msg}") from None
        model.source = source
        return model

    def __repr__(self) -> str:
        ins = ", ".join(f"{s.name} [{s.unit}]" for s in self.inputs)
        return (
            f"RNNModel(kind={self.kind!r}, inputs=({ins}), output={self.output.name} [{self.output.unit}], "
            f"hidden={self.hidden}, ts={self.ts:g} s, n_params={self.n_params})"
        )


def _require(d: Mapping[str, Any], key: str, where: str = "") -> Any:
    if not isinstance(d, Mapping) or key not in d:
        raise KeyError(f"missing field {where + key!r}")
    return d[key]


def _array(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} is not a numeric array") from None
    if a.shape != shape:
        raise ValueError(f"{what} has shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} contains NaN or infinite values")
    return a


def _model_from_dict(d: Mapping[str, Any], ts: float | None) -> RNNModel:
    if not isinstance(d, Mapping):
        raise ValueError("content is not a JSON object")
    if d.get("format") != FORMAT:
        raise ValueError(f"not an {FORMAT!r} file (format field is {d.get('format')!r})")
    version = _require(d, "format_version")
    if version not in SUPPORTED_VERSIONS:
        raise ValueError(f"unknown format_version {version!r} (this version reads {list(SUPPORTED_VERSIONS)})")
    file_ts = _require(d, "ts")
    if not isinstance(file_ts, (int, float)) or not math.isfinite(file_ts) or file_ts <= 0:
        raise ValueError(f"ts must be a positive number of seconds, got {file_ts!r}")
    if ts is not None and not math.isclose(float(ts), float(file_ts), rel_tol=TS_RTOL, abs_tol=0.0):
        raise ValueError(
            f"identified at ts = {file_ts:g} s but ts = {ts:g} s was requested; a recurrent model only runs at "
            "the sample time it was identified at (identify a model at the requested ts, or run at its ts)"
        )
    inputs = [
        (str(_require(s, "name", "inputs[].")), str(_require(s, "unit", "inputs[]."))) for s in _require(d, "inputs")
    ]
    out = _require(d, "output")
    output = (str(_require(out, "name", "output.")), str(_require(out, "unit", "output.")))
    hidden = _require(d, "hidden")
    if not isinstance(hidden, list) or not hidden or not all(isinstance(h, int) and h > 0 for h in hidden):
        raise ValueError(f"hidden must be a non-empty list of positive integers, got {hidden!r}")
    k = len(inputs)
    if k < 1:
        raise ValueError("inputs is empty")
    nz = _require(d, "normalization")
    normalization = Normalization(
        tuple(_array(_require(nz, "input_min", "normalization."), (k,), "normalization.input_min")),
        tuple(_array(_require(nz, "input_max", "normalization."), (k,), "normalization.input_max")),
        float(_array(_require(nz, "output_min", "normalization."), (), "normalization.output_min")),
        float(_array(_require(nz, "output_max", "normalization."), (), "normalization.output_max")),
    )
    layers_d = _require(d, "layers")
    if not isinstance(layers_d, list) or len(layers_d) != len(hidden):
        raise ValueError(f"layers must list {len(hidden)} hidden layers, got {type(layers_d).__name__}")
    net = ElmanNet(k, hidden)
    layers = []
    for i, (s, ld) in enumerate(zip(net.layers, layers_d, strict=True)):
        layers.append(
            (
                _array(_require(ld, "W", f"layers[{i}]."), (s.n_hidden, s.n_in), f"layers[{i}].W"),
                _array(_require(ld, "U", f"layers[{i}]."), (s.n_hidden, s.n_hidden), f"layers[{i}].U"),
                _array(_require(ld, "b", f"layers[{i}]."), (s.n_hidden,), f"layers[{i}].b"),
            )
        )
    od = _require(d, "output_layer")
    wo = _array(_require(od, "w", "output_layer."), (hidden[-1],), "output_layer.w")
    bo = float(_array(_require(od, "b", "output_layer."), (), "output_layer.b"))
    lb = d.get("linear_block")
    if lb is not None:
        for key in ("gain", "a0", "a1"):
            v = _require(lb, key, "linear_block.")
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"linear_block.{key} must be a positive number, got {v!r}")
    return RNNModel(
        kind=str(_require(d, "kind")),
        hidden=hidden,
        theta=net.pack(layers, wo, bo),
        normalization=normalization,
        ts=float(file_ts),
        inputs=inputs,
        output=output,
        metadata=d.get("metadata") or {},
        linear_block=lb,
    )


def _load(d: Mapping[str, Any], path: Path) -> RNNModel:
    return RNNModel.from_dict(d, source=str(path))


register_format(FORMAT, _load)
