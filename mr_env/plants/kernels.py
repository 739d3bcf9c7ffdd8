"""The force-tracking env's per-sample plant recurrences, compiled (Numba ``njit``, cached on disk).

Issue 26's decision: the recurrences NumPy cannot vectorise over time run as compiled kernels. These carry the
Hammerstein plant's two that an episode runs a window at a time (:mod:`mr_env.episode`):

* :func:`hysteresis_pre` and :func:`hysteresis_post` — one sample of the gated model's hysteresis units
  (:func:`mr_env.plants.hysteresis.hysteresis_step`) around NumPy's ``tanh``;
* :func:`forced_window` — the coil lag, the gated output, the plant variation's scales, δ and G(s) along a
  window of the memory's coefficients (:meth:`HammersteinPlant.forced_from_memory
  <mr_env.plants.hammerstein.HammersteinPlant.forced_from_memory>`), one pass and no temporaries.

They are **bitwise** the NumPy code they replace (kept in ``tests/plant_oracle.py``, which the tests compare):
every operation is the same IEEE operation in the same order (Numba emits no fused multiply-adds without
``fastmath``), the filters are :func:`scipy.signal.lfilter`'s direct form II transposed, and the one
transcendental function, ``tanh``, stays NumPy's: libm's differs from it in the last bits and is many times
slower than NumPy's SIMD loop (``benchmarks/plant_kernels.py`` measures both), so the units' step is two kernels with
``np.tanh`` between them. Trajectories therefore stay those of ``MRDamperForceTracking-v1``.

The closed-loop env's kernels (:mod:`mr_env.structures.kernels`) are another matter: one row per call, libm's
``tanh``, equal to rounding only. Every kernel here is self-contained (no call into another module's compiled
function: Numba's cache checks only the file of the function it compiled).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def hysteresis_pre(z, v, k_ts, kb_ts, s, arg):  # pragma: no cover - compiled (the tests run it)
    """First half of a sample of the units: for states ``z`` (n, H) under the velocity ``v`` (n,) (m/s) held,
    ``s`` (n, H) ← κ Ts (ẋ − β z) and ``arg`` (n, H) ← the argument of the tanh: s where |z| grows (z s ≥ 0),
    z + s where it shrinks. ``k_ts``, ``kb_ts`` (H,): κ Ts (s/m) and κ β Ts."""
    n, H = z.shape
    for r in range(n):
        vr = v[r]
        for j in range(H):
            zj = z[r, j]
            sj = vr * k_ts[j] - zj * kb_ts[j]
            s[r, j] = sj
            grow = 1.0 if zj * sj >= 0.0 else 0.0
            arg[r, j] = (zj + sj) - grow * zj


@njit(cache=True)
def hysteresis_post(z, s, t, out, limit):  # pragma: no cover - compiled (the tests run it)
    """Second half: the new states ``out`` (n, H) from ``z``, ``s`` (:func:`hysteresis_pre`) and ``t`` = tanh(arg):
    (z + t)/(1 + z t) where |z| grows (tanh(atanh z + s)), z + s where it shrinks, or t once z + s has crossed 0;
    clipped to ±``limit``. ``out`` may be ``t``."""
    n, H = z.shape
    for r in range(n):
        for j in range(H):
            zj = z[r, j]
            sj = s[r, j]
            tj = t[r, j]
            lin = zj + sj
            grow = 1.0 if zj * sj >= 0.0 else 0.0
            cross = 1.0 if lin * zj < 0.0 else 0.0
            g = (zj + tj) / (zj * tj + 1.0)
            shrink = (tj - lin) * cross + lin
            g = shrink + (g - shrink) * grow
            out[r, j] = min(max(g, -limit), limit)


@njit(cache=True)
def forced_window(coef, u_fixed, current, lag, rho_b, i_s, scales, delta, b, a, block, out):  # pragma: no cover
    """Forces F_{k+1} ``out`` (T, m) (N) along a window of the memory's coefficients ``coef`` (T, m, 3) (N).

    The effective current u (A) is ``u_fixed`` (T,) (a constant current's closed form, the same for every row)
    when ``current`` has no rows, else the coil lag filtered along ``current`` (T, m) (A) from the state ``lag``
    (m,) (updated): y = lag + (1 − ρ) i, lag ← i·0 − y·(−ρ) (``rho_b`` = (1 − ρ, −ρ), lfilter's order). Then
    w = a0 + c (a1 + c a2) with c = u / ``i_s`` (A); where ``scales`` (m, 2) has rows, w ← s1 a0 +
    s0 (w − a0); and G(s) on w + δ (``delta`` (T, m), N) with ``b`` (3,), ``a`` (3,) (a0 = 1) from the state
    ``block`` (2, m) (updated). Time outer, rows inner: each row's sums in lfilter's order."""
    T, m = out.shape
    has_current = current.shape[1] > 0
    has_scales = scales.shape[0] > 0
    for k in range(T):
        for r in range(m):
            if has_current:
                x = current[k, r]
                u = lag[r] + rho_b[0] * x
                lag[r] = x * 0.0 - u * rho_b[1]
            else:
                u = u_fixed[k]
            c = u / i_s
            a0 = coef[k, r, 0]
            w = a0 + c * (coef[k, r, 1] + c * coef[k, r, 2])
            if has_scales:
                w = scales[r, 1] * a0 + scales[r, 0] * (w - a0)
            x = w + delta[k, r]
            y = block[0, r] + b[0] * x
            block[0, r] = block[1, r] + x * b[1] - y * a[1]
            block[1, r] = x * b[2] - y * a[2]
            out[k, r] = y
