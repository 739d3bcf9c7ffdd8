"""The signals' loops, compiled (Numba ``njit``, cached on disk): NumPy runs one as strided temporaries, not the other.

* :func:`rotate_levels` — the products of the sums of sinusoids' rotation by doubling
  (:func:`mr_env.signals.sinusoids._rotate_by_doubling`; its sines and cosines stay NumPy's);
* :func:`steps_breakpoints` — the breakpoints of random steps and ramps (:class:`mr_env.signals.random_signals.
  RandomSteps`) from each row's doubles: a data-dependent count of draws per row, one breakpoint after another.

Bitwise the NumPy and Python code they replace (``RandomSteps._draw``, one row at a time, is the tests' oracle; the
rotation's NumPy products are ``tests/test_sinusoids.py``'s): the same IEEE operations in the same order (Numba emits
no fused multiply-adds without ``fastmath``), no transcendental function. Self-contained (Numba's cache checks only
the file of the function it compiled).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def rotate_levels(c, s, cos_levels, sin_levels):  # pragma: no cover - compiled (the tests run it)
    """c[n + τ] = c[τ] cos_l − s[τ] sin_l and s[n + τ] = s[τ] cos_l + c[τ] sin_l for τ < min(n, len − n), level
    l = 0, 1, … with n = 2^l: ``c``, ``s`` (len, m, K) with their first row given, ``cos_levels``, ``sin_levels``
    (levels, m, K) the cos and sin of the rotation by n samples."""
    size, m, K = c.shape
    n, level = 1, 0
    while n < size:
        k = min(n, size - n)
        for tau in range(k):
            for i in range(m):
                for j in range(K):
                    cn, sn = cos_levels[level, i, j], sin_levels[level, i, j]
                    c0, s0 = c[tau, i, j], s[tau, i, j]
                    c[n + tau, i, j] = c0 * cn - s0 * sn
                    s[n + tau, i, j] = s0 * cn + c0 * sn
        n *= 2
        level += 1


@njit(cache=True)
def steps_breakpoints(
    doubles, l0, lspan, h0, hspan, r0, rspan, prob, horizon, starts, y0, slopes, durations, count, used
):  # pragma: no cover - compiled (the tests run it)
    """For each row j, the breakpoints ``RandomSteps._draw`` makes from the uniform doubles ``doubles[j]`` in
    order: starts, levels at the start, slopes (1/s) and ramp durations (s) into ``starts[j]``, ``y0[j]``,
    ``slopes[j]``, ``durations[j]`` (zero-filled, width ≥ the most breakpoints), their count into ``count[j]`` and
    the doubles taken into ``used[j]``. Levels ``l0 + lspan u``, holds ``h0 + hspan u``, ramps ``r0 + rspan u``
    (``uniform(a, b)`` is ``a + (b - a) u``); a ramp where ``u < prob``; breakpoints until ``horizon`` (s)."""
    m = doubles.shape[0]
    for j in range(m):
        p = 0
        y0[j, 0] = l0 + lspan * doubles[j, p]
        p += 1
        t = h0 + hspan * doubles[j, p]
        p += 1
        c = 1
        while t < horizon:
            target = l0 + lspan * doubles[j, p]
            p += 1
            prev_end = y0[j, c - 1] + slopes[j, c - 1] * durations[j, c - 1]
            ramp = doubles[j, p] < prob
            p += 1
            starts[j, c] = t
            if ramp:
                d = r0 + rspan * doubles[j, p]
                p += 1
                y0[j, c] = prev_end
                slopes[j, c] = (target - prev_end) / d
                durations[j, c] = d
                t += d
            else:
                y0[j, c] = target
            t += h0 + hspan * doubles[j, p]
            p += 1
            c += 1
        count[j] = c
        used[j] = p
