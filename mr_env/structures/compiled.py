"""The closed loop of :mod:`mr_env.structures.coupling` stepped by the compiled kernels of
:mod:`mr_env.structures.kernels`: what ``MRDamperStructure-v1`` and ``MRDamperQuarterCar-v1`` run.

:class:`CompiledLoop` binds a structure's and a damper plant's own state arrays and constants to one kernel
(:func:`kernel_name` says which plants have one), so that a sample is a single compiled call that updates them
in place: ``structure.z``, ``structure.work`` (the energy balance), the plant's hysteresis units, coil lag and
G(s) (or the rig's y, z, u) stay those of the Python objects, which read as after a NumPy step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mr_env.plants.gated import GatedModel, GatedStepper
from mr_env.plants.hammerstein import HammersteinPlant
from mr_env.plants.hysteresis import _Z_LIMIT
from mr_env.plants.linear_block import LinearBlock
from mr_env.plants.rig_plant import RigPlant
from mr_env.structures import kernels
from mr_env.structures.linear import LinearStructure


def kernel_name(plant: Any) -> str | None:
    """``"gated"`` or ``"rig"``: the kernel of a plant stepped as a batch of one without plant variation and
    noise (a :class:`HammersteinPlant` on the gated forward model, a :class:`RigPlant`); None for any other
    plant (it steps through :class:`~mr_env.structures.coupling.ClosedLoop`'s NumPy path)."""
    if isinstance(plant, HammersteinPlant) and isinstance(plant.model, GatedModel):
        if plant.n == 1 and not plant._varied and isinstance(plant._rnn, GatedStepper):
            return "gated"
    elif isinstance(plant, RigPlant) and plant.n == 1 and plant.rig.noise_std == 0.0:
        return "rig"
    return None


def _block_consts(block: LinearBlock, head: tuple[float, ...]) -> np.ndarray:
    """:data:`~mr_env.structures.kernels.GATED_CONSTS` with G(s)'s discrete step from ``block``."""
    step = (block._a11, block._a12, block._a21, block._a22, block._b1, block._b2, block._gain)
    return np.array([*head, *step], dtype=float)


def _c(a: Any) -> np.ndarray:
    """A C-contiguous float64 copy (one compiled specialisation per kernel)."""
    return np.ascontiguousarray(a, dtype=float)


class CompiledLoop:
    """:class:`~mr_env.structures.coupling.ClosedLoop`'s sample and the env's outputs in one compiled call.

    Args:
        structure: the structure; plant: a damper plant with a kernel (:func:`kernel_name`).
        out_matrix: Y (p, 2n + 2): the outputs y = Y (z, F, e) after each sample (SI units).
        weights: (p,) the reward −Σ_j weights_j y_j² (1/unit²).
        inv: (m,) 1/scale of the observation's entries: the first m − 1 observe y[:m − 1], the last the previous
            action; bound: the observation's clip (±).

    Attributes:
        out: y (p,) now, a live buffer; obs: the observation (m,) float32 now, a live buffer.
    """

    def __init__(
        self,
        structure: LinearStructure,
        plant: Any,
        out_matrix: np.ndarray,
        weights: np.ndarray,
        inv: np.ndarray,
        bound: float,
    ) -> None:
        name = kernel_name(plant)
        if name is None:
            raise ValueError(
                f"no compiled kernel for plant {type(plant).__name__}; accepted: a HammersteinPlant on the gated "
                "forward model or a RigPlant, a batch of one, without plant variation or noise"
            )
        n2 = 2 * structure.n
        out_matrix = _c(out_matrix)
        if out_matrix.ndim != 2 or out_matrix.shape[1] != n2 + 2:
            raise ValueError(f"out_matrix must have shape (p, {n2 + 2}), got {out_matrix.shape}")
        weights, inv = _c(weights).reshape(-1), _c(inv).reshape(-1)
        if weights.shape != (out_matrix.shape[0],) or not 1 <= inv.size <= out_matrix.shape[0] + 1:
            raise ValueError(f"weights must have {out_matrix.shape[0]} entries and inv 1 to {out_matrix.shape[0] + 1}")
        self.structure, self.plant, self.kernel = structure, plant, name
        self._step = kernels.gated_loop_step if name == "gated" else kernels.rig_loop_step
        self._force = np.zeros(1)
        self.out = np.zeros(out_matrix.shape[0])
        self.obs = np.zeros(inv.size, dtype=np.float32)
        self._outputs = (out_matrix, weights, inv, float(bound), self.out, self.obs)
        self._structure = (
            _c(structure._step_matrix), _c(structure.Qd), _c(structure.E), _c(structure.b), np.zeros(2 * n2 + 2)
        )  # fmt: skip
        self._args: tuple = ()

    @property
    def force(self) -> float:
        """The damper's force now (N)."""
        return float(self._force[0])

    @property
    def x(self) -> float:
        """The piston's displacement now (m)."""
        return self.structure.damper_motion()[0]

    @property
    def v(self) -> float:
        """The piston's velocity now (m/s)."""
        return self.structure.damper_motion()[1]

    def _plant_args(self) -> tuple:
        """The plant's state arrays (live) and constants, in the kernel's order."""
        p = self.plant
        if self.kernel == "gated":
            st = p._rnn
            head = (st._rho, st._inv_is, _Z_LIMIT)
            return (st._zz, st._u, p.block.z, _c(st._work.k_ts), _c(st._work.kb_ts), _c(st._Q),
                    _c(st._Px), _c(st._Pv), _block_consts(p.block, head))  # fmt: skip
        rig, c = p.rig, p.rig._c
        params = [getattr(c, f) for f in kernels.RIG_PARAMS[:14]] + [rig.h, float(c.square), float(c.has_k0)]
        frac = _c(rig._frac)
        return (rig.y, rig.z, rig.u, rig.force_true, p.block.z, _c(params), frac, _c(rig._decay),
                np.zeros((frac.size, 5)), _block_consts(p.block, (0.0, 0.0, 0.0)))  # fmt: skip

    def reset(self, excitation: float, scales: np.ndarray | None = None) -> float:
        """Structure and damper at rest, the outputs at the excitation ``excitation`` (its value at t_0); returns
        the reward there. ``scales``: the plant's scales for this episode (``plant.reset``'s; None: keep them)."""
        s = self.structure
        s.reset()
        self.plant.reset(np.zeros(1, dtype=int), scales)
        self._force[0] = float(np.asarray(self.plant.force).reshape(-1)[0])
        # rebind every reset: the structure's reset makes a new state array
        self._args = (s.z, self._force, s.work, *self._structure, *self._plant_args(), *self._outputs)
        return kernels.loop_outputs(s.z, self._force[0], excitation, 0.0, *self._outputs)

    def step(self, current: float, excitation: float, next_excitation: float, prev_action: float) -> float:
        """Hold ``current`` (A) and ``excitation`` e_k over one sample; the outputs :attr:`out`, :attr:`obs` at
        e_{k+1} = ``next_excitation`` with the previous action ``prev_action``; returns the reward."""
        return self._step(current, excitation, next_excitation, prev_action, *self._args)
