"""The Elman network in normalised units: the ``mapminmax`` normalisation that takes signals to [-1, 1]
(:class:`Normalization`) and the network itself (:class:`ElmanNet`: parameter layout, initialisation, batched
sequence evaluation and the exact Jacobian). The model in physical units, its stepping and its file format are
:mod:`mr_env.plants.rnn`.

Structure (paper Sec. II-B, Fig. 7, and Sec. III-A). Every hidden layer ``l`` is fed by its input (the
normalised model inputs for layer 1, the present output of layer ``l-1`` otherwise) *and its own output at
the previous sample* (Elman context units)::

    h_l[t] = tanh(W_l in_l[t] + U_l h_l[t-1] + b_l),     in_1[t] = normalised inputs,  in_l = h_{l-1}[t]
    y_n[t] = w_o . h_L[t] + b_o                          (purelin output)

Inputs and output are normalised with MATLAB's ``mapminmax`` to [-1, 1] over the training data (Remark 1).

Parameters are packed into one vector ``theta`` (layer by layer: ``W_l`` row-major, ``U_l`` row-major,
``b_l``; then ``w_o``, ``b_o``), which is what identification (``mr_env.identification``) optimises.
:meth:`ElmanNet.jacobian` gives the exact Jacobian of the output sequence with respect to ``theta`` by
forward-mode sensitivities through the recurrence (real-time recurrent learning), optionally through the
linear block.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided


# --------------------------------------------------------------------------------------------------------
# normalisation
@dataclass(frozen=True)
class Normalization:
    """``mapminmax``-style affine maps of inputs and output to [-1, 1] (units of the signals).

    ``xn = 2 (x - in_min) / (in_max - in_min) - 1``; the output is mapped the same way with
    ``out_min``/``out_max`` and mapped back by :meth:`denorm_output`.
    """

    in_min: tuple[float, ...]
    in_max: tuple[float, ...]
    out_min: float
    out_max: float

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.in_min, float), np.asarray(self.in_max, float)
        if lo.shape != hi.shape or lo.ndim != 1:
            raise ValueError(f"normalisation in_min/in_max must be equal-length lists, got {lo.shape}, {hi.shape}")
        vals = np.concatenate([lo, hi, [self.out_min, self.out_max]])
        if not np.all(np.isfinite(vals)):
            raise ValueError("normalisation ranges must be finite")
        if np.any(hi <= lo) or self.out_max <= self.out_min:
            raise ValueError(
                f"normalisation needs max > min for every signal, got inputs {list(lo)}..{list(hi)}, "
                f"output {self.out_min}..{self.out_max}"
            )

    @classmethod
    def from_data(cls, inputs: np.ndarray, output: np.ndarray) -> Normalization:
        """Ranges of training data: ``inputs`` (N, k), ``output`` (N,). A constant signal gets a unit range."""
        x = np.asarray(inputs, float).reshape(-1, np.shape(inputs)[-1])
        y = np.asarray(output, float).ravel()
        lo, hi = x.min(axis=0), x.max(axis=0)
        flat = hi - lo <= 0
        lo, hi = np.where(flat, lo - 0.5, lo), np.where(flat, hi + 0.5, hi)
        ylo, yhi = float(y.min()), float(y.max())
        if yhi <= ylo:
            ylo, yhi = ylo - 0.5, yhi + 0.5
        return cls(tuple(map(float, lo)), tuple(map(float, hi)), ylo, yhi)

    @property
    def in_scale(self) -> np.ndarray:
        """Per-input gain 2 / (max - min) (1/unit)."""
        return 2.0 / (np.asarray(self.in_max) - np.asarray(self.in_min))

    @property
    def in_offset(self) -> np.ndarray:
        """Per-input offset so that ``xn = x * in_scale + in_offset``."""
        return -1.0 - np.asarray(self.in_min) * self.in_scale

    @property
    def out_scale(self) -> float:
        """Output unit per normalised unit, (max - min) / 2."""
        return 0.5 * (self.out_max - self.out_min)

    @property
    def out_offset(self) -> float:
        """Output value at normalised 0."""
        return 0.5 * (self.out_max + self.out_min)

    def norm_inputs(self, x: np.ndarray) -> np.ndarray:
        """Inputs (..., k) in their units -> normalised."""
        return np.asarray(x, float) * self.in_scale + self.in_offset

    def norm_output(self, y: np.ndarray) -> np.ndarray:
        """Output in its unit -> normalised."""
        return (np.asarray(y, float) - self.out_offset) / self.out_scale

    def denorm_output(self, yn: np.ndarray) -> np.ndarray:
        """Normalised output -> its unit."""
        return np.asarray(yn, float) * self.out_scale + self.out_offset


# --------------------------------------------------------------------------------------------------------
# the network in normalised units: parameter layout, simulation, Jacobian
@dataclass(frozen=True)
class LayerSlices:
    """Offsets of one hidden layer's blocks in ``theta``: W (H, I), U (H, H), b (H)."""

    n_in: int
    n_hidden: int
    w: int
    u: int
    b: int
    end: int


class ElmanNet:
    """Parameter layout and batched sequence evaluation of an Elman network (normalised units).

    Args:
        n_inputs: number of network inputs ``k``.
        hidden: sizes of the hidden layers, e.g. ``(10,)`` or ``(10, 10)``.
    """

    def __init__(self, n_inputs: int, hidden: Sequence[int]) -> None:
        hidden = tuple(int(h) for h in hidden)
        if n_inputs < 1 or not hidden or min(hidden) < 1:
            raise ValueError(f"need >= 1 input and >= 1 hidden layer of >= 1 unit, got {n_inputs}, {hidden}")
        self.n_inputs = int(n_inputs)
        self.hidden = hidden
        layers, off, n_in = [], 0, self.n_inputs
        for h in hidden:
            w, u, b = off, off + h * n_in, off + h * n_in + h * h
            off = b + h
            layers.append(LayerSlices(n_in, h, w, u, b, off))
            n_in = h
        self.layers: tuple[LayerSlices, ...] = tuple(layers)
        self.out_w = off  # offset of w_o (H_L values), then b_o
        self.n_params = off + hidden[-1] + 1

    # -- packing -----------------------------------------------------------------------------------------
    def unpack(self, theta: np.ndarray) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], np.ndarray, float]:
        """``theta`` -> ([(W_l, U_l, b_l), ...], w_o, b_o) as views into ``theta``."""
        theta = np.asarray(theta, float)
        if theta.shape != (self.n_params,):
            raise ValueError(f"theta must have shape ({self.n_params},) for {self}, got {theta.shape}")
        layers = []
        for s in self.layers:
            layers.append(
                (
                    theta[s.w : s.u].reshape(s.n_hidden, s.n_in),
                    theta[s.u : s.b].reshape(s.n_hidden, s.n_hidden),
                    theta[s.b : s.end],
                )
            )
        return layers, theta[self.out_w : self.out_w + self.hidden[-1]], float(theta[-1])

    def pack(self, layers: Sequence[tuple[Any, Any, Any]], w_out: Any, b_out: float) -> np.ndarray:
        """Inverse of :meth:`unpack`; checks every block's shape."""
        if len(layers) != len(self.layers):
            raise ValueError(f"expected {len(self.layers)} hidden layers, got {len(layers)}")
        parts = []
        for i, (s, (w, u, b)) in enumerate(zip(self.layers, layers, strict=True)):
            blocks = (("W", w, (s.n_hidden, s.n_in)), ("U", u, (s.n_hidden,) * 2), ("b", b, (s.n_hidden,)))
            for name, arr, shape in blocks:
                a = np.asarray(arr, float)
                if a.shape != shape:
                    raise ValueError(f"hidden layer {i + 1} {name} must have shape {shape}, got {a.shape}")
                parts.append(a.ravel())
        wo = np.asarray(w_out, float)
        if wo.shape != (self.hidden[-1],):
            raise ValueError(f"output weights must have shape ({self.hidden[-1]},), got {wo.shape}")
        return np.concatenate(parts + [wo, [float(b_out)]])

    def init_params(self, rng: np.random.Generator, recurrent_scale: float = 0.1) -> np.ndarray:
        """Nguyen–Widrow input weights and biases, small random recurrent and output weights.

        Nguyen–Widrow spreads the tanh units' active regions over the normalised input range [-1, 1]
        (weights of norm 0.7 H^(1/I), biases uniformly across it), so training does not start with
        saturated or redundant units. ``recurrent_scale`` is the standard deviation of ``U`` times
        sqrt(H): a weak context, so the untrained network is stable and close to a static map and LM
        grows the recurrence it needs. (Starting units as slow lags of the current, with large context
        weights, was tried and is worse: the loss surface becomes so steep that LM stalls.)
        """
        layers = []
        for s in self.layers:
            beta = 0.7 * s.n_hidden ** (1.0 / s.n_in)
            w = rng.uniform(-1, 1, (s.n_hidden, s.n_in))
            w *= beta / np.linalg.norm(w, axis=1, keepdims=True)
            b = beta * np.linspace(-1, 1, s.n_hidden) * rng.choice([-1.0, 1.0], s.n_hidden) if s.n_hidden > 1 else [0.0]
            u = rng.normal(0.0, recurrent_scale / math.sqrt(s.n_hidden), (s.n_hidden, s.n_hidden))
            layers.append((w, u, b))
        wo = rng.uniform(-0.5, 0.5, self.hidden[-1]) / math.sqrt(self.hidden[-1])
        return self.pack(layers, wo, 0.0)

    # -- evaluation --------------------------------------------------------------------------------------
    @staticmethod
    def _as_batch(xn: np.ndarray) -> tuple[np.ndarray, bool]:
        xn = np.asarray(xn, float)
        if xn.ndim == 2:
            return xn[:, None, :], True
        if xn.ndim != 3:
            raise ValueError(f"inputs must have shape (T, k) or (T, n, k), got {xn.shape}")
        return xn, False

    def outputs(self, theta: np.ndarray, xn: np.ndarray) -> np.ndarray:
        """Normalised output sequence for normalised inputs ``xn`` (T, k) or (T, n, k), from h = 0."""
        xb, single = self._as_batch(xn)
        T, n, k = xb.shape
        if k != self.n_inputs:
            raise ValueError(f"inputs have {k} channels, the network has {self.n_inputs}")
        layers, wo, bo = self.unpack(theta)
        wt = [(w.T.copy(), u.T.copy(), b) for w, u, b in layers]
        h = [np.zeros((n, s)) for s in self.hidden]
        y = np.empty((T, n))
        for t in range(T):
            inp = xb[t]
            for i, (w, u, b) in enumerate(wt):
                a = inp @ w
                a += h[i] @ u
                a += b
                np.tanh(a, out=h[i])
                inp = h[i]
            np.dot(inp, wo, out=y[t])
        y += bo
        return y[:, 0] if single else y

    def jacobian(
        self,
        theta: np.ndarray,
        xn: np.ndarray,
        keep: np.ndarray | None = None,
        out_scale: float = 1.0,
        out_offset: float = 0.0,
        linear: tuple[np.ndarray, np.ndarray, float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Output sequence and its exact Jacobian w.r.t. ``theta`` by forward sensitivities (RTRL).

        The output is ``y = out_scale * y_n + out_offset``, passed, if ``linear = (Ad, Bd, gain)`` is
        given, through the discrete linear block ``z[t+1] = Ad z[t] + Bd y[t]``, ``F[t] = gain z1[t+1]``
        from rest (the same convention as ``LinearBlock.step``). The block is linear, so the Jacobian of
        its output is the block applied to the Jacobian of ``y``; it is run inside the time loop so only
        the kept samples are stored.

        Sensitivities ``dh_l[t]/dtheta = (1 - h_l[t]^2) * (da_l/dtheta|direct + W_l d in_l/dtheta
        + U_l dh_l[t-1]/dtheta)`` are propagated for all ``n`` sequences at once; the time loop is the only
        Python loop. Layer ``l`` depends only on the parameters of layers ``<= l``, so its sensitivity has
        only those columns.

        Args:
            theta: parameters (P,).
            xn: normalised inputs (T, n, k) (or (T, k)).
            keep: sorted time indices whose outputs/Jacobian rows are returned (default all).
            out_scale, out_offset: affine map of the normalised output (e.g. to newtons).
            linear: optional linear block (Ad (2, 2), Bd (2,), gain).

        Returns:
            ``y`` (K, n) and ``J`` (K, n, P) at the kept samples (squeezed to (K,), (K, P) for 2-D input).
        """
        xb, single = self._as_batch(xn)
        T, n, k = xb.shape
        if k != self.n_inputs:
            raise ValueError(f"inputs have {k} channels, the network has {self.n_inputs}")
        keep_idx = np.arange(T) if keep is None else np.asarray(keep, dtype=int)
        if keep_idx.size and (keep_idx.min() < 0 or keep_idx.max() >= T or np.any(np.diff(keep_idx) <= 0)):
            raise ValueError("keep must be sorted, unique time indices within the sequence")
        keep_pos = np.full(T, -1)
        keep_pos[keep_idx] = np.arange(keep_idx.size)
        layers, wo, bo = self.unpack(theta)
        P = self.n_params
        y_out = np.empty((keep_idx.size, n))
        j_out = np.empty((keep_idx.size, n, P))

        # Hidden-first layouts (H, n) / (H, n, P_l) turn every weight product into one GEMM.
        h = [np.zeros((s.n_hidden, n)) for s in self.layers]
        sens, work, diags = [], [], []
        for s in self.layers:
            pair = [np.zeros((s.n_hidden, n, s.end)) for _ in range(2)]
            sens.append(pair[0])
            work.append(pair[1])
            diags.append({id(buf): self._direct_views(buf, s) for buf in pair})
        dy = np.zeros((n, P))
        dy_net = np.empty(n * self.layers[-1].end)
        lin = None
        if linear is not None:
            ad, bd, gain = linear
            (a11, a12), (a21, a22) = np.asarray(ad, float).tolist()
            b1, b2 = np.asarray(bd, float).reshape(2).tolist()
            lin = (a11, a12, a21, a22, b1, b2, float(gain))
            z = np.zeros((2, n))
            dz = np.zeros((2, n, P))
            tmp = np.empty((n, P))
        ho = self.hidden[-1]
        for t in range(T):
            inp_t = xb[t].T  # (I, n)
            for li, (s, (w, u, b)) in enumerate(zip(self.layers, layers, strict=True)):
                h_prev = h[li]
                a = w @ inp_t
                a += u @ h_prev
                a += b[:, None]
                g = work[li]
                np.matmul(u, sens[li].reshape(s.n_hidden, -1), out=g.reshape(s.n_hidden, -1))
                if li > 0:
                    prev = self.layers[li - 1]
                    g[:, :, : prev.end] += (w @ sens[li - 1].reshape(prev.n_hidden, -1)).reshape(
                        s.n_hidden, n, prev.end
                    )
                dw, du, db = diags[li][id(g)]
                dw += inp_t.T[None, :, :]
                du += h_prev.T[None, :, :]
                db += 1.0
                h_new = np.tanh(a)
                g *= (1.0 - h_new * h_new)[:, :, None]
                work[li], sens[li] = sens[li], g
                h[li] = h_new
                inp_t = h_new
            s_last = self.layers[-1]
            np.matmul(wo, sens[-1].reshape(ho, -1), out=dy_net)
            dy[:, : s_last.end] = dy_net.reshape(n, s_last.end)
            dy[:, s_last.end : s_last.end + ho] = h[-1].T
            dy[:, -1] = 1.0
            yt = (wo @ h[-1] + bo) * out_scale + out_offset
            dy *= out_scale
            if lin is not None:
                a11, a12, a21, a22, b1, b2, gain = lin
                z0 = a11 * z[0] + a12 * z[1] + b1 * yt
                z[1] = a21 * z[0] + a22 * z[1] + b2 * yt
                z[0] = z0
                yt = gain * z0
                np.multiply(dz[0], a11, out=tmp)
                tmp += a12 * dz[1]
                tmp += b1 * dy
                dz[1] *= a22
                dz[1] += a21 * dz[0]
                dz[1] += b2 * dy
                dz[0] = tmp
            pos = keep_pos[t]
            if pos >= 0:
                y_out[pos] = yt
                if lin is None:
                    j_out[pos] = dy
                else:
                    np.multiply(dz[0], lin[6], out=j_out[pos])
        if single:
            return y_out[:, 0], j_out[:, 0]
        return y_out, j_out

    @staticmethod
    def _direct_views(buf: np.ndarray, s: LayerSlices) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Writable views of the 'diagonal' entries d a_i / d(W_ij, U_ij, b_i) of a (H, n, P) buffer.

        Unit ``i``'s pre-activation depends directly only on row ``i`` of W and U and on b_i: the views
        have shapes (H, n, I), (H, n, H), (H, n) and address ``buf[i, :, w + i*I + j]`` etc.
        """
        st0, st1, st2 = buf.strides
        H, n = s.n_hidden, buf.shape[1]
        base = buf[:, :, s.w :]
        dw = as_strided(base, shape=(H, n, s.n_in), strides=(st0 + s.n_in * st2, st1, st2))
        base = buf[:, :, s.u :]
        du = as_strided(base, shape=(H, n, H), strides=(st0 + H * st2, st1, st2))
        base = buf[:, :, s.b :]
        db = as_strided(base, shape=(H, n), strides=(st0 + st2, st1))
        return dw, du, db

    def __repr__(self) -> str:
        return f"ElmanNet(n_inputs={self.n_inputs}, hidden={self.hidden}, n_params={self.n_params})"
