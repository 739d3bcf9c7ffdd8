"""Sums of sinusoids on a uniform time grid, for many signals at once: y = Σ_i a_i sin(ω_i t + φ_i) and its
time derivatives.

Evaluating Σ_i a_i sin(ω_i t_k + φ_i) directly costs two transcendental functions per sample and component
(the road excitation's 24 components over a 1.5 s episode at 0.1 ms: 720 000 per row). On a uniform grid
the samples of a block of :data:`BLOCK` samples starting at t_j are rotations of the block's start,

    e^{i(ω (t_j + τ h) + φ)} = e^{i(ω t_j + φ)} · e^{iωτh},   τ = 0 … BLOCK - 1,

so a window needs the phasors of its block starts and one table of BLOCK rotations per component, and the
sums are one real matrix product per signal (BLAS). The numbers agree with the direct evaluation to a few
units in the last place of the amplitudes (tested), not bitwise.

Bitwise reproducibility is kept where the env needs it: a sample's value depends only on its own block's
start time t_j (read from the grid, not accumulated), on τ, and on the grid step h, which is snapped to its
10-significant-digit value (0.1 ms) so that every window of one grid gets the same rotation table. Windows of
a grid that start on multiples of BLOCK samples therefore give every sample the whole grid's number. The
product is arranged so that the count of blocks is the matrix dimension that varies (BLOCK rows of rotations
times one column per block): OpenBLAS computes a column the same at any count of columns, which it does not
for rows (``tests/test_sinusoids.py`` checks this on the machine it runs on). Each signal is its own product
(and its own row sums elsewhere), so a signal's numbers do not depend on how many are evaluated together:
row i of a vector env stays the single env seeded s + i, bitwise.
"""

from __future__ import annotations

import math

import numpy as np

from mr_env.signals.kernels import rotate_levels

#: Samples per block: the rotation table's length. The env's windows start on multiples of it
#: (:data:`mr_env.episode.WINDOW_ALIGN` is a multiple).
BLOCK = 64
#: Relative spread of a grid's steps below which it is treated as uniform (else: the direct evaluation).
UNIFORM_RTOL = 1e-9
#: A step estimated within this of a 10-digit number is snapped to it (the estimate from a window of k ts
#: is off by about ulp(t) / (window span): 1e-14 relative for a 256-sample window at 1.5 s).
SNAP_RTOL = 1e-12


def grid_step(t: np.ndarray) -> float | None:
    """The step h (s) of a uniform 1-D grid ``t``, or None for a grid that is not uniform, not increasing, or
    shorter than 2 samples. A step within :data:`SNAP_RTOL` of a number of 10 significant digits (0.1 ms,
    0.25 ms, …) is that number, whatever the window of the grid it is estimated from."""
    if t.ndim != 1 or t.size < 2:
        return None
    step = (float(t[-1]) - float(t[0])) / (t.size - 1)
    if not (math.isfinite(step) and step > 0.0):
        return None
    d = np.diff(t)
    if float(np.max(np.abs(d - step))) > UNIFORM_RTOL * step:
        return None
    short = round(step, 9 - math.floor(math.log10(step)))
    return short if abs(short - step) <= SNAP_RTOL * step else step


def rotation_table(omega: np.ndarray, step: float) -> np.ndarray:
    """[cos | sin] of ω τ h for τ = 0 … BLOCK - 1: (BLOCK, m, 2K) for ω (m, K) rad/s and the step h (s). By
    doubling, e^{iω(τ + n)h} = e^{iωτh} e^{iωnh} with e^{iωnh} from cos and sin themselves (six levels, error a few
    units in the last place): it depends only on ω and h, so every window of a grid gets the same table. τ is the
    outer axis, so each level is one loop over whole (m, K) planes."""
    m, K = omega.shape
    table = np.empty((BLOCK, m, 2 * K))
    c, s = table[:, :, :K], table[:, :, K:]
    c[0], s[0] = 1.0, 0.0
    _rotate_by_doubling(c, s, omega, step)
    return table


def _rotate_by_doubling(c: np.ndarray, s: np.ndarray, omega: np.ndarray, step: float) -> None:
    """Fill c[τ], s[τ] (τ ≥ 1, the first axis) with the rotations of c[0] + i s[0] by ω τ h (h = ``step``):
    e^{iω(τ + n)h} = e^{iωτh} e^{iωnh}, the cos and sin of ω n h for n = 1, 2, 4, … only."""
    levels = max(len(c) - 1, 0).bit_length()
    cos_levels, sin_levels = np.empty((levels, *omega.shape)), np.empty((levels, *omega.shape))
    for level in range(levels):
        angle = ((1 << level) * step) * omega
        cos_levels[level], sin_levels[level] = np.cos(angle), np.sin(angle)
    rotate_levels(c, s, cos_levels, sin_levels)  # the products, one compiled pass


#: Signals evaluated together per matrix product batch (bounds the scratch arrays' memory).
ROW_CHUNK = 128


def sinusoid_sums(
    amplitudes: np.ndarray,
    omega: np.ndarray,
    phases: np.ndarray,
    t: np.ndarray,
    orders: int = 2,
    exact_starts: bool = True,
) -> np.ndarray:
    """Σ_i a_i sin(ω_i t + φ_i) and its first ``orders - 1`` time derivatives for ``m`` signals of K
    components each.

    Args:
        amplitudes, omega, phases: (m, K) arrays: a_i (signal unit), ω_i (rad/s), φ_i (rad).
        t: the times (w,), s; a uniform grid takes the block path (module docstring), any other the direct one.
        orders: 1 (the value), 2 (and its rate) or 3 (and its second derivative).
        exact_starts: False: on a uniform grid, the block starts' phasors are rotations of the first by
            ``BLOCK`` steps (:func:`_rotate_by_doubling`: the sin and cos of log2 of the blocks' count, not of
            every block) — the same sums to a few more units in the last place, not the grid's own numbers
            (for a screen with a margin, not for the env's series).

    Returns:
        (orders, m, w): y, y' (unit/s), y'' (unit/s²).
    """
    a, om, ph = (np.atleast_2d(np.asarray(q, dtype=float)) for q in (amplitudes, omega, phases))
    t = np.asarray(t, dtype=float).ravel()
    if not 1 <= orders <= 3:
        raise ValueError(f"orders must be 1, 2 or 3, got {orders!r}")
    if not a.shape == om.shape == ph.shape:
        raise ValueError(
            f"amplitudes, omega and phases must have one shape (m, K), got {a.shape}, {om.shape}, {ph.shape}"
        )
    m = a.shape[0]
    out = np.empty((orders, m, t.size))
    step = grid_step(t)
    for r0 in range(0, m, ROW_CHUNK):
        rows = slice(r0, min(r0 + ROW_CHUNK, m))
        # a_i ω_i^d multiplies sin(θ + dπ/2): d = 0 → Im e^{iθ}, 1 → Re e^{iθ}, 2 → -Im e^{iθ}
        coef = [a[rows], a[rows] * om[rows], -(a[rows] * om[rows] * om[rows])][:orders]
        if step is None:
            _direct(coef, om[rows], ph[rows], t, out[:, rows])
        else:
            _blocks(coef, om[rows], ph[rows], t, step, out[:, rows], exact_starts)
    return out


def _direct(coef: list[np.ndarray], om: np.ndarray, ph: np.ndarray, t: np.ndarray, out: np.ndarray) -> None:
    """The sums from sin and cos of every sample's phases (a single time, or an irregular grid)."""
    for r in range(om.shape[0]):  # one signal at a time: its numbers do not depend on the others
        theta = np.multiply.outer(t, om[r]) + ph[r]
        s = np.sin(theta)
        for d, cd in enumerate(coef):
            out[d, r] = (np.cos(theta) if d == 1 else s) @ cd[r]


def _blocks(
    coef: list[np.ndarray],
    om: np.ndarray,
    ph: np.ndarray,
    t: np.ndarray,
    step: float,
    out: np.ndarray,
    exact_starts: bool = True,
) -> None:
    """The sums on a uniform grid of step ``step``: block starts' phasors times the rotation table."""
    m, K = om.shape
    orders = len(coef)
    n_blocks = -(-t.size // BLOCK)
    if exact_starts:
        theta = t[::BLOCK][None, :, None] * om[:, None, :] + ph[:, None, :]  # (m, n_blocks, K): each block's start
        er, ei = np.cos(theta), np.sin(theta)
    else:  # e^{i(ω (t_0 + j BLOCK h) + φ)} by rotation from the first block's
        er, ei = np.empty((n_blocks, m, K)), np.empty((n_blocks, m, K))
        er[0], ei[0] = np.cos(float(t[0]) * om + ph), np.sin(float(t[0]) * om + ph)
        _rotate_by_doubling(er, ei, om, BLOCK * step)
        er, ei = er.transpose(1, 0, 2), ei.transpose(1, 0, 2)
    width = max(n_blocks, 2)  # at least two columns: one column would be a matrix-vector product (another kernel)
    right = np.zeros((m, 2 * K, orders * width))
    for d, cd in enumerate(coef):
        cols = slice(d * width, d * width + n_blocks)
        # Im(P e^{iωτh}) = Im P · cos ωτh + Re P · sin ωτh, with P = a ω^d i^d e^{iθ_j};
        # (Re, Im) of i^d e^{iθ_j}: d = 0, 2 → (er, ei) (the sign of d = 2 is in cd); d = 1 → (-ei, er)
        re, im = (er, ei) if d != 1 else (-ei, er)
        right[:, :K, cols] = (im * cd[:, None, :]).transpose(0, 2, 1)
        right[:, K:, cols] = (re * cd[:, None, :]).transpose(0, 2, 1)
    prod = np.matmul(rotation_table(om, step).transpose(1, 0, 2), right)  # (m, BLOCK, orders · width)
    blocks = prod.transpose(0, 2, 1).copy().reshape(m, orders, width * BLOCK)  # (m, orders, j τ): samples in order
    out[...] = blocks[:, :, : t.size].transpose(1, 0, 2)
