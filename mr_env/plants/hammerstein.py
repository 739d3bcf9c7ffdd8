"""The identified Hammerstein model, offline: forward RNN (nonlinear block) -> linear block G(s).

    current, x, v ──► RNN forward model ──► w (N) ──► G(s) = K / (s² + a1 s + a0) ──► F (N)

Paper Sec. II-B, Fig. 6. This module only simulates whole sequences (identification, validation,
figures); :class:`HammersteinPlant` is the batched per-step plant the environment runs, on the same blocks.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from mr_env.plants.base import CURRENT_CONTINUOUS, CurrentPlant, ResponseCache
from mr_env.plants.gated import GatedModel
from mr_env.plants.kernels import forced_window
from mr_env.plants.linear_block import LinearBlock, LinearBlockParams, discrete_tf
from mr_env.plants.model_file import TS_RTOL, check_current_range, load_model
from mr_env.plants.rnn import RNNModel

#: Forward model types the Hammerstein plant runs (both have ``stepper(n)``).
ForwardModel = RNNModel | GatedModel


class HammersteinModel:
    """Forward RNN followed by the linear block, both at the forward model's sample time.

    Args:
        forward: a forward :class:`RNNModel` (inputs current A, displacement m, velocity m/s).
        linear: coefficients of G(s); default: the ones recorded in the model file (the paper's eq. 1).
    """

    def __init__(self, forward: ForwardModel, linear: LinearBlockParams | None = None) -> None:
        if len(forward.inputs) != 3:
            raise ValueError(f"a forward model has 3 inputs (current, x, v); got {forward!r}")
        if linear is None:
            linear = LinearBlockParams(**forward.linear_block) if forward.linear_block else LinearBlockParams()
        self.forward = forward
        self.linear = LinearBlock(forward.ts, linear)
        self.ts = forward.ts

    @classmethod
    def load(cls, path_or_name: str | Path = "forward", ts: float | None = None) -> HammersteinModel:
        """From a forward model file or shipped name (see :func:`mr_env.plants.model_file.load_model`)."""
        return cls(load_model(path_or_name, ts=ts))

    def nonlinear_force(self, current: np.ndarray, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The RNN's output w (N) for sequences sampled at ``ts``: (T,) or (T, n) arrays (A, m, m/s)."""
        if isinstance(self.forward, GatedModel):  # data-set convention: w_k from currents before t_k
            return self.forward.nonlinear_force(current, x, v)
        inputs = np.stack(np.broadcast_arrays(*(np.asarray(a, float) for a in (current, x, v))), axis=-1)
        return self.forward.simulate(inputs)

    def simulate(self, current: np.ndarray, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Damper force F (N) for sequences from rest (RNN state 0, linear block at rest).

        Both blocks start from rest, so the first few tens of milliseconds are a start-up transient;
        validation discards them.
        """
        return self.linear.simulate(self.nonlinear_force(current, x, v))

    def __repr__(self) -> str:
        return f"HammersteinModel({self.forward!r}, {self.linear.params})"


class HammersteinPlant(CurrentPlant):
    """The identified Hammerstein model as the env's plant (the default): action = coil current.

        i_k, x_{k+1}, ẋ_{k+1} ──► forward RNN ──► w_k (N) ──(+ δ_k)──► G(s) ──► F_{k+1} (N)

    The current ``i_k`` (A, in [0, ``current_max``]) is held over [t_k, t_{k+1}); the network sees it with
    the piston motion at the end of the sample, the convention it was identified with (a force sample
    depends on the current commanded before it, see :mod:`mr_env.plants.rig`). δ enters at the linear
    block's input (eq. 3). Both blocks start at rest.

    Args:
        ts: sample time (s); must equal the model file's (a recurrent model only runs at its own ts).
        model: a forward :class:`RNNModel`, a shipped model name or a ``.json`` path (default the shipped
            ``"forward"`` model, identified on the virtual rig at 0.1 ms).
        current_max: I_max in A, in (0, 2] (1 A continuous rating by default, 2 A intermittent).
        linear: G(s); default the model file's (eq. 1).
    """

    def __init__(
        self,
        ts: float,
        model: ForwardModel | str | Path = "forward",
        current_max: float = CURRENT_CONTINUOUS,
        linear: LinearBlockParams | None = None,
    ) -> None:
        super().__init__(ts, current_max)
        if not isinstance(model, (str, Path)):  # a model object (checked below)
            if not math.isclose(model.ts, self.ts, rel_tol=TS_RTOL):
                raise ValueError(
                    f"forward model identified at ts = {model.ts:g} s but the env runs at ts = {self.ts:g} s; "
                    "a recurrent model only runs at the sample time it was identified at"
                )
            forward = model
        else:
            forward = load_model(model, ts=self.ts)
        if len(forward.inputs) != 3 or forward.kind != "forward":
            raise ValueError(f"HammersteinPlant needs a forward model (current, x, v -> force); got {forward!r}")
        check_current_range(forward, self.current_max, "forward model")
        self.model = forward
        #: the largest piston velocity (m/s) in the model's training data, if its file records one: the env
        #: warns once when an episode's motion goes beyond it (extrapolation)
        training = forward.metadata.get("training") or {}
        vmax = training.get("max_velocity") if isinstance(training, dict) else None
        self.velocity_range = float(vmax) if isinstance(vmax, (int, float)) else None
        self.model_name = Path(forward.source).name if forward.source else repr(forward)
        if linear is None:
            linear = LinearBlockParams(**forward.linear_block) if forward.linear_block else LinearBlockParams()
        self.linear_params = linear
        self._cache = ResponseCache()
        #: the gated model's memory does not depend on the current: the env runs it over the whole episode at
        #: reset (:meth:`memory`) and each step needs only the coil lag and a quadratic (:meth:`step_memory`)
        self.has_memory = isinstance(forward, GatedModel)
        #: the memory's state per damper (the hysteresis units), for a memory run a window at a time
        self.memory_size = forward.n_hidden if self.has_memory else 0
        self._memory_cache = ResponseCache()
        self.configure(1)

    def configure(self, n: int) -> None:
        self.n = int(n)
        self._rnn = self.model.stepper(self.n)
        # w at 0 A for plant variation: the gated model gives it from its own memory (exact); an Elman
        # network needs a second copy run at 0 A, made only while plant variation is on
        self._zero = getattr(self._rnn, "w_zero", None)
        self._rnn0 = None
        self.block = LinearBlock(self.ts, self.linear_params, self.n)
        self._ys = np.ones(self.n)
        self._vs = np.ones(self.n)
        self._varied = False
        self._in = self._rnn.inputs

    def reset(self, rows: np.ndarray, scales: np.ndarray | None = None) -> None:
        self._rnn.reset(rows)
        self.block.z[rows] = 0.0
        if scales is None:
            return
        if self._zero is None:
            if self._rnn0 is None:
                self._rnn0 = self.model.stepper(self.n)
                self._rnn0.inputs[:, 0] = 0.0
            self._rnn0.reset(rows)
        self._varied = True
        scales = np.asarray(scales, dtype=float).reshape(-1, 2)
        self._ys[rows], self._vs[rows] = scales[:, 0], scales[:, 1]

    @property
    def force(self) -> np.ndarray:
        return self.block.force

    def step(self, action, delta, x0, v0, x1, v1) -> np.ndarray:
        inp = self._in
        inp[:, 0] = action
        inp[:, 1] = x1
        inp[:, 2] = v1
        w = self._rnn.step()
        if self._varied:
            w0 = self._zero if self._zero is not None else self._w0(x1, v1)
            w = self._vs * w0 + self._ys * (w - w0)
        return self.block.step(w, delta)

    def _w0(self, x1, v1) -> np.ndarray:
        i0 = self._rnn0.inputs
        i0[:, 1] = x1
        i0[:, 2] = v1
        return self._rnn0.step()

    def step_scalar(self, action: float, delta: float, x0: float, v0: float, x1: float, v1: float) -> float:
        inp = self._in
        inp[0, 0] = action
        inp[0, 1] = x1
        inp[0, 2] = v1
        w = float(self._rnn.step()[0])
        if self._varied:
            w0 = float((self._zero if self._zero is not None else self._w0(x1, v1))[0])
            w = float(self._vs[0]) * w0 + float(self._ys[0]) * (w - w0)
        return self.block.step_scalar(w, delta)

    def step_memory(self, action, delta, a0, a1, a2) -> np.ndarray:
        """:meth:`step` with the memory's coefficients ``a0, a1, a2`` (n,) (N) for this sample given (from
        :meth:`memory` on the motion at its end) instead of the motion: bitwise the same force (N)."""
        w = self._rnn.output(action, a0, a1, a2)
        if self._varied:
            w = self._vs * a0 + self._ys * (w - a0)
        return self.block.step(w, delta)

    def step_memory_scalar(self, action: float, delta: float, a0: float, a1: float, a2: float) -> float:
        """:meth:`step_memory` for a batch of one, in floats: bitwise the same force (N)."""
        w = self._rnn.output_one(action, a0, a1, a2)
        if self._varied:
            w = float(self._vs[0]) * a0 + float(self._ys[0]) * (w - a0)
        return self.block.step_scalar(w, delta)

    def memory(self, x1: np.ndarray, v1: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        """The gated model's coefficients (T, m, 3) (N) along the motion x_{k+1}, ẋ_{k+1} (T, m) (m, m/s), from
        rest (:meth:`GatedModel.memory`); columns of a motion seen before come from a small cache. With
        ``state`` (m, :attr:`memory_size`) the memory starts from it and leaves its final state there (a
        window of an episode; not cached)."""
        if not self.has_memory:
            raise ValueError(
                f"memory() needs the gated forward model; {self.model_name} is {type(self.model).__name__}"
            )
        x1, v1 = np.asarray(x1, dtype=float), np.asarray(v1, dtype=float)
        if state is not None:
            return self.model.memory(x1, v1, state)
        zero = np.zeros(x1.shape)  # the cache keys on a constant current: the memory has none
        return self._memory_cache.columns(zero, x1, v1, lambda _c, x, v: self.model.memory(x, v))

    def response_from_memory(
        self, coef: np.ndarray, current: np.ndarray | float, delta: np.ndarray, scales: np.ndarray | None = None
    ) -> np.ndarray:
        """Force (T + 1, m) (N) from rest for the memory ``coef`` (T, m, 3) (:meth:`memory`), the currents
        ``current`` (T, m) A (or one constant, A) and δ (T, m) N; ``scales`` (m, 2) as in :meth:`response`.
        A memory of one column (T, 1, 3) serves m columns of δ and scales (the rows share the motion)."""
        forced = self.forced_from_memory(coef, current, delta, scales)
        force = np.zeros((coef.shape[0] + 1, forced.shape[1]))
        force[1:] = forced
        return force

    def forced_from_memory(
        self,
        coef: np.ndarray,
        current: np.ndarray | float,
        delta: np.ndarray,
        scales: np.ndarray | None = None,
        start: int = 0,
        lag: np.ndarray | None = None,
        block: np.ndarray | None = None,
    ) -> np.ndarray:
        """Forces F_{k+1} (T', m) (N) for the samples k = ``start`` … ``start`` + T' - 1 of an episode from rest:
        :meth:`response_from_memory` without its leading rest sample, run a window at a time. ``lag`` (1, m)
        (the coil lag's filter state, for an array ``current``) and ``block`` (2, m) (G(s)'s) hold the states
        at ``start`` and receive those at its end; None: from rest (``start`` 0). Bitwise the whole episode's.
        A constant current's coil lag is the closed form from rest at t_0: u after step k is i (1 - ρ^(k+1))."""
        model = self.model
        rho = model.rho
        delta = np.asarray(delta, dtype=float)
        shapes = [coef.shape[:2], delta.shape]
        if np.ndim(current) != 0:
            current = np.asarray(current, dtype=float)
            shapes.append(current.shape)
        if scales is not None:
            scales = np.asarray(scales, dtype=float).reshape(-1, 2)
            shapes.append((1, scales.shape[0]))
        T, m = np.broadcast_shapes(*shapes)  # (T', m), or wider by broadcasting
        if np.ndim(current) == 0:
            u_fixed = float(current) * -np.expm1(np.arange(start + 1, start + T + 1) * math.log(rho))
            current, lag_state = np.empty((T, 0)), np.empty(0)
        else:
            u_fixed, current = np.empty(0), np.broadcast_to(current, (T, m))
            lag_state = np.zeros(m) if lag is None else lag.reshape(m)
        b, a = self._transfer_function
        out = np.empty((T, m))
        forced_window(
            np.broadcast_to(coef, (T, m, coef.shape[2])),
            u_fixed,
            current,
            lag_state,
            np.array([1.0 - rho, -rho]),
            model.scales["current"],
            np.empty((0, 2)) if scales is None else np.broadcast_to(scales, (m, 2)),
            np.broadcast_to(delta, (T, m)),
            b,
            a,
            np.zeros((2, m)) if block is None else block,
            out,
        )
        if lag is not None and current.shape[1] and not np.shares_memory(lag, lag_state):
            lag[...] = lag_state.reshape(lag.shape)
        return out

    @functools.cached_property
    def _transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """G(s)'s z-domain coefficients (b (3,), a (3,), a[0] = 1) as :func:`scipy.signal.lfilter` runs them:
        normalised by a[0], b padded to a's length (:meth:`LinearBlock.simulate`'s filter)."""
        block = LinearBlock(self.ts, self.linear_params)
        num, den = discrete_tf(block.Ad, block.Bd, block._gain)
        b = np.zeros(den.size)
        b[: num.size] = num
        return b / den[0], den / den[0]

    def _network(self, current: np.ndarray, x1: np.ndarray, v1: np.ndarray) -> np.ndarray:
        inputs = np.stack([current, x1, v1], axis=-1)
        return self.model.stepper(current.shape[1]).simulate(inputs)

    def response(
        self, current: np.ndarray, x: np.ndarray, v: np.ndarray, delta: np.ndarray, scales: np.ndarray | None = None
    ) -> np.ndarray:
        """Force (T + 1, m) from rest for currents (T, m), motion (T + 1, m) and δ (T, m); see :class:`Plant`."""
        current = np.asarray(current, dtype=float)
        x1, v1 = np.asarray(x, dtype=float)[1:], np.asarray(v, dtype=float)[1:]
        if self.has_memory:
            return self.response_from_memory(self.memory(x1, v1), current, np.asarray(delta, float), scales)
        w = self._cache.columns(current, x1, v1, self._network)
        if scales is not None:
            scales = np.asarray(scales, dtype=float).reshape(-1, 2)
            w0 = self._cache.columns(np.zeros_like(current), x1, v1, self._network)
            w = scales[:, 1] * w0 + scales[:, 0] * (w - w0)
        force = np.zeros((current.shape[0] + 1, current.shape[1]))
        force[1:] = LinearBlock(self.ts, self.linear_params).simulate(w + delta)
        return force
