"""The identified Hammerstein model, offline: forward RNN (nonlinear block) -> linear block G(s).

    current, x, v ──► RNN forward model ──► w (N) ──► G(s) = K / (s² + a1 s + a0) ──► F (N)

Paper Sec. II-B, Fig. 6. This module only simulates whole sequences (identification, validation,
figures); the batched per-step plant for the environment is built on the same two blocks elsewhere.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mr_env.plants.linear_block import LinearBlock, LinearBlockParams
from mr_env.plants.rnn import RNNModel, load_model


class HammersteinModel:
    """Forward RNN followed by the linear block, both at the forward model's sample time.

    Args:
        forward: a forward :class:`RNNModel` (inputs current A, displacement m, velocity m/s).
        linear: coefficients of G(s); default: the ones recorded in the model file (the paper's eq. 1).
    """

    def __init__(self, forward: RNNModel, linear: LinearBlockParams | None = None) -> None:
        if len(forward.inputs) != 3:
            raise ValueError(f"a forward model has 3 inputs (current, x, v); got {forward!r}")
        if linear is None:
            linear = LinearBlockParams(**forward.linear_block) if forward.linear_block else LinearBlockParams()
        self.forward = forward
        self.linear = LinearBlock(forward.ts, linear)
        self.ts = forward.ts

    @classmethod
    def load(cls, path_or_name: str | Path = "forward", ts: float | None = None) -> HammersteinModel:
        """From a forward model file or shipped name (see :func:`mr_env.plants.rnn.load_model`)."""
        return cls(load_model(path_or_name, ts=ts))

    def nonlinear_force(self, current: np.ndarray, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The RNN's output w (N) for sequences sampled at ``ts``: (T,) or (T, n) arrays (A, m, m/s)."""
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
