"""The virtual test rig: a modified Bouc–Wen MR damper (Spencer, Dyke, Sain, Carlson 1997; RIG.md).

    F  = c1(u) ẏ + k1 (x - x0)
    ẏ  = [α(u) z + c0(u) ẋ + k0 (x - y)] / (c0(u) + c1(u))
    ż  = -γ |ẋ - ẏ| z |z|^(n-1) - β (ẋ - ẏ) |z|^n + A (ẋ - ẏ)
    u̇  = -η (u - i)
    α(u) = αa + αb u + αc u²,  c0(u) = c0a + c0b u,  c1(u) = c1a + c1b u

Units: x piston displacement (m), ẋ piston velocity (m/s), y internal displacement (m), z evolutionary
variable (m), i commanded coil current (A), u effective current (A), F damper force (N).

Numerics (RIG.md): the ż equation is stiff at high relative velocity (fastest mode ≈ 9000 s⁻¹), so the
rig uses classical fixed-step RK4 with an internal step of at most 100 µs (≈ 1 N error at 4 Hz,
0.524 m/s); explicit Euler is never used. The first-order current lag is linear and decoupled from
(y, z), so u is integrated *exactly* for a held current, u(t) = i + (u₀ - i) e^{-η t}, in both RK4 and
LSODA. Offline, :func:`~mr_env.plants.rig_simulation.simulate` also offers LSODA (``solve_ivp``, rtol 1e-6,
max_step 1 ms).

Sample convention (used by :class:`BoucWenRig`, :mod:`mr_env.plants.rig_simulation` and the data sets):
``force[k]`` is the force at ``t[k]``; ``current[k]`` is commanded at ``t[k]`` and held until ``t[k+1]``, so
``force[k]`` depends on ``current[:k]`` only (through u) and on ``x[k]``, ``v[k]`` directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

#: Largest internal RK4 step (s): RIG.md's accuracy figure (≈ 0.04 % force error at 4 Hz).
MAX_RK4_STEP = 1e-4


@dataclass(frozen=True)
class BoucWenParams:
    """Modified Bouc–Wen parameters, SI units; defaults are RIG.md's RD-8041-1-class set.

    Attributes:
        alpha_a, alpha_b, alpha_c: α(u) = αa + αb u + αc u² in N/m, N/(m·A), N/(m·A²).
        c0a, c0b: c0(u) = c0a + c0b u in N·s/m, N·s/(m·A).
        c1a, c1b: c1(u) = c1a + c1b u in N·s/m, N·s/(m·A).
        k0: N/m (0: y drops out of ẏ).  k1: accumulator stiffness, N/m.  x0: its offset, m.
        beta, gamma: m⁻ⁿ.  A: dimensionless.  n: Bouc–Wen exponent (dimensionless, ≥ 1).
        eta: current-lag rate, s⁻¹.
    """

    alpha_a: float = 3.92e3
    alpha_b: float = 2.69e4
    alpha_c: float = 4.02e3
    c0a: float = 744.0
    c0b: float = 1.69e3
    c1a: float = 1.14e4
    c1b: float = 8.83e4
    k0: float = 0.0
    k1: float = 1.11e3
    x0: float = 0.0
    beta: float = 1.22e5
    gamma: float = 1.22e5
    A: float = 301.0
    n: float = 2.0
    eta: float = 190.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"BoucWenParams.{f.name} must be a finite number, got {v!r}")
        if self.c0a + self.c1a <= 0:
            raise ValueError("BoucWenParams: c0a + c1a must be positive (ẏ divides by c0 + c1)")
        if self.n < 1:
            raise ValueError(f"BoucWenParams.n must be >= 1, got {self.n!r}")
        if self.eta <= 0:
            raise ValueError(f"BoucWenParams.eta must be positive (s^-1), got {self.eta!r}")

    def scaled(self, yield_scale: float = 1.0, viscosity_scale: float = 1.0) -> BoucWenParams:
        """A copy with α(u) multiplied by ``yield_scale`` and c0(u), c1(u) by ``viscosity_scale``.

        The knob for temperature and fluid degradation (both scales dimensionless, > 0).
        """
        if not (yield_scale > 0 and viscosity_scale > 0):
            raise ValueError(f"scales must be positive, got yield={yield_scale!r}, viscosity={viscosity_scale!r}")
        ys, vs = float(yield_scale), float(viscosity_scale)
        return replace(
            self,
            alpha_a=self.alpha_a * ys, alpha_b=self.alpha_b * ys, alpha_c=self.alpha_c * ys,
            c0a=self.c0a * vs, c0b=self.c0b * vs, c1a=self.c1a * vs, c1b=self.c1b * vs,
        )  # fmt: skip

    def perturbed(self, factors: Sequence[float] | np.ndarray) -> BoucWenParams:
        """A copy with each parameter of :data:`PERTURBABLE` multiplied by its factor (dimensionless, > 0,
        in that order): a rig whose parameters differ from the nominal (model mismatch).

        n (the exponent) and x0 (the accumulator offset, 0 m nominally) are not perturbed; a parameter that
        is 0 (k0 nominally) stays 0.
        """
        values = np.asarray(factors, dtype=float).ravel()
        if values.size != len(PERTURBABLE) or not np.all(np.isfinite(values) & (values > 0)):
            raise ValueError(
                f"perturbed() needs {len(PERTURBABLE)} positive finite factors ({', '.join(PERTURBABLE)}), "
                f"got {factors!r}"
            )
        pairs = zip(PERTURBABLE, values.tolist(), strict=True)
        return replace(self, **{name: getattr(self, name) * f for name, f in pairs})

    def alpha(self, u: float | np.ndarray) -> float | np.ndarray:
        """α(u) in N/m for effective current ``u`` (A)."""
        return self.alpha_a + u * (self.alpha_b + self.alpha_c * u)

    def c0(self, u: float | np.ndarray) -> float | np.ndarray:
        """c0(u) in N·s/m."""
        return self.c0a + self.c0b * u

    def c1(self, u: float | np.ndarray) -> float | np.ndarray:
        """c1(u) in N·s/m."""
        return self.c1a + self.c1b * u

    @property
    def z_max(self) -> float:
        """Steady-state |z| under sustained motion, (A / (β + γ))^(1/n) in m."""
        return (self.A / (self.beta + self.gamma)) ** (1.0 / self.n)


#: The parameters :meth:`BoucWenParams.perturbed` multiplies, in the order of its factors: α(u), c0(u), c1(u)
#: coefficients, the stiffnesses k0, k1, the hysteresis shape β, γ, A and the current-lag rate η.
PERTURBABLE = ("alpha_a", "alpha_b", "alpha_c", "c0a", "c0b", "c1a", "c1b", "k0", "k1", "beta", "gamma", "A", "eta")


class _Coef:
    """Parameters as plain floats (one set) or ``(n,)`` arrays (one set per damper), and the RK4 kernel.

    The kernel works on Python floats (``step_scalar``) and NumPy arrays alike. It is written in terms of
    the relative velocity r = ẋ - ẏ, which with k0 = 0 is affine in z:

        r = w - ga z - gk (x - y),   ga = α/(c0+c1),  w = ẋ (1 - c0/(c0+c1)),  gk = k0/(c0+c1)

    so one stage costs two operations plus ż. A "drive" is the tuple ``(ga, w, gk, x, v)`` at one
    stage time (u and the piston motion there); ``gk``, ``x``, ``v`` are only read when k0 ≠ 0.
    """

    __slots__ = [f.name for f in fields(BoucWenParams)] + ["square", "has_k0"]

    def __init__(self, params: BoucWenParams | Sequence[BoucWenParams], n: int) -> None:
        if isinstance(params, BoucWenParams):
            plist = [params]
            for f in fields(BoucWenParams):
                setattr(self, f.name, float(getattr(params, f.name)))
        else:
            plist = list(params)
            if len(plist) != n or not all(isinstance(p, BoucWenParams) for p in plist):
                raise ValueError(f"params must be one BoucWenParams or a sequence of {n} (one per damper)")
            for f in fields(BoucWenParams):
                setattr(self, f.name, np.array([getattr(p, f.name) for p in plist], dtype=float))
        self.square = all(p.n == 2.0 for p in plist)  # |z|^n = z² fast path
        self.has_k0 = any(p.k0 != 0.0 for p in plist)

    def at(self, u):
        """Coefficients at effective current ``u`` (A): ``(ga, gv, gk, c1)``, ẏ = ga z + gv ẋ + gk (x - y)."""
        inv = 1.0 / (self.c0a + self.c1a + (self.c0b + self.c1b) * u)
        return (
            (self.alpha_a + u * (self.alpha_b + self.alpha_c * u)) * inv,
            (self.c0a + self.c0b * u) * inv,
            self.k0 * inv,
            self.c1a + self.c1b * u,
        )

    @staticmethod
    def drive(g, x, v):
        """The stage drive ``(ga, w, gk, x, v)`` from coefficients ``g = at(u)`` and motion x (m), ẋ (m/s)."""
        return g[0], v - g[1] * v, g[2], x, v

    def rel(self, d, y, z):
        """Relative velocity r = ẋ - ẏ (m/s) under drive ``d``."""
        r = d[1] - d[0] * z
        if self.has_k0:
            r = r - d[2] * (d[3] - y)
        return r

    def zdot(self, r, z, copysign):
        """ż = r (A - |z|^n (β + γ sign(r z))) in m/s: the Bouc–Wen law with β, γ terms merged.

        sign(0) does not matter (then r = 0 or z = 0), so ``copysign`` (math's or NumPy's) serves.
        """
        zn = z * z if self.square else abs(z) ** self.n
        return r * (self.A - zn * (self.beta + copysign(self.gamma, r * z)))

    def rk4(self, h, y, z, d0, dm, d1, copysign):
        """One classical RK4 step of (y, z) over ``h`` s with drives at its start, middle and end.

        y is integrated only when k0 ≠ 0: otherwise it influences nothing and is returned unchanged.
        """
        k0, hh = self.has_k0, 0.5 * h
        r = self.rel(d0, y, z)
        zd1 = self.zdot(r, z, copysign)
        yd1 = d0[4] - r if k0 else 0.0
        z2, y2 = z + hh * zd1, (y + hh * yd1 if k0 else y)
        r = self.rel(dm, y2, z2)
        zd2 = self.zdot(r, z2, copysign)
        yd2 = dm[4] - r if k0 else 0.0
        z3, y3 = z + hh * zd2, (y + hh * yd2 if k0 else y)
        r = self.rel(dm, y3, z3)
        zd3 = self.zdot(r, z3, copysign)
        yd3 = dm[4] - r if k0 else 0.0
        z4, y4 = z + h * zd3, (y + h * yd3 if k0 else y)
        r = self.rel(d1, y4, z4)
        zd4 = self.zdot(r, z4, copysign)
        h6 = h / 6.0
        z = z + h6 * (zd1 + 2.0 * (zd2 + zd3) + zd4)
        if k0:
            y = y + h6 * (yd1 + 2.0 * (yd2 + yd3) + d1[4] - r)
        return y, z

    def force(self, g, y, z, x, v):
        """F = c1 ẏ + k1 (x - x0) in N, from coefficients ``g = at(u)``."""
        yd = g[0] * z + g[1] * v
        if self.has_k0:
            yd = yd + g[2] * (x - y)
        return g[3] * yd + self.k1 * (x - self.x0)


def _default_substeps(ts: float) -> int:
    """Smallest number of RK4 substeps per sample keeping the internal step ≤ 100 µs."""
    return max(1, math.ceil(ts / MAX_RK4_STEP - 1e-9))


def _check_substeps(ts: float, substeps: int | None) -> int:
    m = _default_substeps(ts) if substeps is None else int(substeps)
    if m < 1 or ts / m > MAX_RK4_STEP * (1 + 1e-9):
        raise ValueError(
            f"substeps={substeps!r} gives an RK4 step of {ts / max(m, 1) * 1e6:.0f} µs; at most "
            f"{MAX_RK4_STEP * 1e6:.0f} µs is allowed (use >= {_default_substeps(ts)})"
        )
    return m


class BoucWenRig:
    """The virtual rig as a plant component, batched over ``n`` independent dampers.

    State per damper: ``y`` (m), ``z`` (m), ``u`` (effective current, A), each an ``(n,)`` array (y stays
    0 when k0 = 0, where it affects nothing). :meth:`step` advances one sample ``ts`` with the commanded
    current held (zero-order hold; u follows it exactly) and returns the load-cell force at the end of
    the sample.

    Piston motion across the sample: ``step(current, x, v)`` takes the motion at the start of the
    interval; ``x_next``, ``v_next`` (the motion at its end) are optional. At the RK4 stage times x and ẋ
    are *linearly interpolated* between the two ends; without ``x_next``/``v_next`` the motion is held
    (zero-order hold) and the returned force uses the held x, ẋ. Pass both ends when you have them: the
    held-motion variant lags by half a sample. Offline, :func:`~mr_env.plants.rig_simulation.simulate` evaluates
    analytic motion at the stage times instead.

    Args:
        ts: sample time in s (> 0).
        params: one :class:`BoucWenParams` for every damper (default RIG.md's set), or a sequence of
            ``n`` (e.g. per-damper temperature scaling).
        n: batch size.
        substeps: RK4 steps per sample; default the smallest keeping the step ≤ 100 µs. A value giving a
            step above 100 µs is refused (RIG.md: 200 µs ≈ 1 % error, 500 µs diverges).
        noise_std: load-cell noise, standard deviation in N (Gaussian, white, added to the returned
            force only; the noise-free force after the last step is :attr:`force_true`, shape ``(n,)``,
            the force at rest after :meth:`reset`).
        rng: :class:`numpy.random.Generator` or seed for the noise.
    """

    def __init__(
        self,
        ts: float,
        params: BoucWenParams | Sequence[BoucWenParams] | None = None,
        n: int = 1,
        substeps: int | None = None,
        noise_std: float = 0.0,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        if not (math.isfinite(ts) and ts > 0):
            raise ValueError(f"sample time ts must be a positive finite number of seconds, got {ts!r}")
        if int(n) != n or n < 1:
            raise ValueError(f"batch size n must be a positive integer, got {n!r}")
        if not (math.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be a non-negative number of newtons, got {noise_std!r}")
        self.ts = float(ts)
        self.n = int(n)
        self.substeps = _check_substeps(self.ts, substeps)
        self.h = self.ts / self.substeps
        self.noise_std = float(noise_std)
        self.params = BoucWenParams() if params is None else params
        self._c = _Coef(self.params, self.n)
        self.rng = np.random.default_rng(rng)
        # Exact decay of u - i from the sample start to each half-substep j = 0..2m (held current).
        decay = np.exp(-np.multiply.outer(self._offsets(), self._c.eta))
        self._frac = [j / (2 * self.substeps) for j in range(2 * self.substeps + 1)]
        self._frac_col = np.array(self._frac)[:, None]
        self._set_decay(decay.tolist() if decay.ndim == 1 else list(decay))
        self.y = np.zeros(self.n)
        self.z = np.zeros(self.n)
        self.u = np.zeros(self.n)
        self.force_true = np.zeros(self.n)

    def reset(self, rng: np.random.Generator | int | None = None, current: float | np.ndarray = 0.0) -> None:
        """Rest state: y = z = 0, effective current ``current`` (A, default 0); re-seed the noise if ``rng``."""
        if rng is not None:
            self.rng = np.random.default_rng(rng)
        self.y[:] = 0.0
        self.z[:] = 0.0
        self.u[:] = current
        self.force_true[:] = self._c.k1 * (0.0 - self._c.x0)

    def _offsets(self) -> np.ndarray:
        """Times of the half-substeps j = 0..2m from the sample start (s)."""
        return np.arange(2 * self.substeps + 1) * (0.5 * self.h)

    def set_params(self, params: BoucWenParams | Sequence[BoucWenParams]) -> None:
        """Replace the parameters (one set, or one per damper) keeping the state.

        A new η recomputes the exact current-lag factors, each damper's as a rig of its own η alone would
        (so a batch row is bitwise a single rig with that row's parameters)."""
        coef = _Coef(params, self.n)
        if not np.array_equal(np.broadcast_to(coef.eta, (self.n,)), np.broadcast_to(self._c.eta, (self.n,))):
            offs = self._offsets()
            if isinstance(coef.eta, float):
                self._set_decay(np.exp(-np.multiply.outer(offs, coef.eta)).tolist())
            else:
                cols = [np.exp(-np.multiply.outer(offs, e)) for e in coef.eta.tolist()]
                self._set_decay(list(np.stack(cols, axis=1)))
        elif isinstance(coef.eta, np.ndarray) and isinstance(self._c.eta, float):
            self._set_decay([np.full(self.n, d) for d in self._decay])
        elif isinstance(coef.eta, float) and isinstance(self._c.eta, np.ndarray):
            self._set_decay([float(d[0]) for d in self._decay])
        self.params, self._c = params, coef

    def _set_decay(self, decay: list) -> None:
        """The current lag's decay factors at the half-substeps: a list (floats, or (n,) arrays with one η per
        damper) and the same stacked as a column (2m + 1, 1) or (2m + 1, n) for the batched drive."""
        self._decay = decay
        self._decay_col = np.array(decay, dtype=float).reshape(len(decay), -1)

    @property
    def state(self) -> np.ndarray:
        """A copy of the state, shape ``(n, 3)``: columns y (m), z (m), u (A)."""
        return np.stack([self.y, self.z, self.u], axis=1)

    def _advance(self, i, y, z, u, x, v, x1, v1, copysign):
        """One sample from (y, z, u) with current ``i`` held and motion interpolated (x, v) → (x1, v1)."""
        c, d_u = self._c, u - i
        if copysign is math.copysign:  # floats: the drive at each half-substep in turn
            drives, g = [], None
            for frac, dec in zip(self._frac, self._decay, strict=True):
                g = c.at(i + d_u * dec)
                drives.append(c.drive(g, x + frac * (x1 - x), v + frac * (v1 - v)))
        else:
            # arrays: every half-substep's drive at once, as (2m + 1, n) stacks (the same elementwise arithmetic
            # as one at a time, with a third of the NumPy calls: at this batch size a call costs more than its
            # values)
            frac = self._frac_col
            gs = c.at(i + d_u * self._decay_col)
            drives = list(zip(*c.drive(gs, x + frac * (x1 - x), v + frac * (v1 - v)), strict=True))
            g = tuple(q[-1] for q in gs)
        for s in range(self.substeps):
            y, z = c.rk4(self.h, y, z, drives[2 * s], drives[2 * s + 1], drives[2 * s + 2], copysign)
        return y, z, i + d_u * self._decay[-1], c.force(g, y, z, x1, v1)

    def step(
        self,
        current: float | np.ndarray,
        x: float | np.ndarray,
        v: float | np.ndarray,
        x_next: float | np.ndarray | None = None,
        v_next: float | np.ndarray | None = None,
    ) -> np.ndarray:
        """Advance one sample; return the measured force (N) at its end, shape ``(n,)``.

        ``current`` (A) is held over the sample; ``x``, ``v`` (m, m/s) is the piston motion at the start,
        ``x_next``, ``v_next`` at the end (default: held). Scalars or ``(n,)`` arrays.
        """
        x1 = x if x_next is None else x_next
        v1 = v if v_next is None else v_next
        y, z, u, f = self._advance(current, self.y, self.z, self.u, x, v, x1, v1, np.copysign)
        self.y[:], self.z[:], self.u[:], self.force_true[:] = y, z, u, f
        if self.noise_std > 0:
            return self.force_true + self.rng.normal(0.0, self.noise_std, self.n)
        return self.force_true.copy()

    def step_scalar(
        self, current: float, x: float, v: float, x_next: float | None = None, v_next: float | None = None
    ) -> float:
        """:meth:`step` on Python floats for ``n == 1`` and one parameter set: the measured force (N)."""
        if self.n != 1 or not isinstance(self._c.eta, float):
            raise ValueError("step_scalar needs a rig with n == 1 and a single BoucWenParams")
        x1 = x if x_next is None else x_next
        v1 = v if v_next is None else v_next
        y, z, u, f = self._advance(
            float(current), float(self.y[0]), float(self.z[0]), float(self.u[0]), x, v, x1, v1, math.copysign
        )
        self.y[0], self.z[0], self.u[0], self.force_true[0] = y, z, u, f
        if self.noise_std > 0:
            return f + self.noise_std * float(self.rng.standard_normal())
        return f
