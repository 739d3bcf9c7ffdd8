"""The identification data set, recorded from the virtual rig (RIG.md); the command line, ``mrdamper generate-data``,
is :mod:`mr_env.identification.generate_cli` and the current profiles :mod:`mr_env.identification.current_profiles`.

Two families of tests, all under x = X sin(2π f t), X = 20.85 mm, f = 0.4, 1, 2, 4 Hz (maximum piston
velocities 0.052, 0.131, 0.262, 0.524 m/s):

- :func:`paper_protocol` — the paper's 44 constant-current tests: 0, 0.1, ..., 1.0 A at each velocity.
- :func:`varying_current_tests` — tests whose current changes, so that a model can learn the current
  dynamics (the constant-current tests say nothing about them): ``steps`` (a fixed staircase of levels
  between 0 and 1 A), ``random`` (random piecewise-constant levels and hold times) and ``bandlimited``
  (low-pass filtered Gaussian noise around 0.5 A, clipped to 0-1 A), at each velocity.

Every test first runs ``settle_cycles`` excitation cycles that are discarded (the rig starts from rest;
its start-up transient is not data), then records; recorded time starts at 0 (``meta["settle_time"]``
says how much ran before). Force goes through the load-cell noise model (white Gaussian, ``noise_std``
N). All tests are simulated as one batch of the vectorised rig (RK4, step ≤ 100 µs), so generating the
whole set costs about as much as its longest test.

Reproducible: each test's random current profile and noise come from generators seeded by
``(seed, crc32(test name))``, so a test is the same whichever other tests are generated with it.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from mr_env.identification.current_profiles import (
    PROFILES,
    chirp_profile,
    levels_profile,
    prbs_profile,
    switching_profile,
)
from mr_env.identification.data import DamperTest
from mr_env.plants.rig import BoucWenParams
from mr_env.plants.rig_simulation import simulate
from mr_env.signals.excitation import PAPER_AMPLITUDE, PAPER_MAX_VELOCITIES, Excitation, NoExcitation, SineExcitation
from mr_env.signals.road import RoadExcitation

#: The paper's currents: 0 to 1 A in 0.1 A steps.
PAPER_CURRENTS = tuple(round(0.1 * k, 1) for k in range(11))
VARYING_KINDS = ("steps", "random", "bandlimited")
DEFAULT_NOISE_STD = 2.0
DEFAULT_CYCLES = 3
DEFAULT_VARYING_DURATION = 5.0
SOURCE = "virtual rig: modified Bouc-Wen, RIG.md parameters (mr_env.plants.rig)"


class _BurstExcitation(Excitation):
    """Sine bursts that come to rest at mid-stroke: x = X s(t) sin(2π f t), where the envelope s rises
    over one period, holds, falls over one period and then stays 0 for ``rest`` s, repeatedly.
    The damper must then settle to the force at rest (0 N at mid-stroke with k1 (x − x0), x0 = 0)."""

    def __init__(self, amplitude: float, frequency: float, cycles: int = 3, rest: float = 0.3) -> None:
        self.amplitude, self.frequency, self.cycles, self.rest = amplitude, frequency, cycles, rest
        self.burst = (cycles + 2) / frequency
        self.cycle = self.burst + rest

    def _envelope(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau = np.mod(t, self.cycle)
        p = 1.0 / self.frequency
        up, down = np.clip(tau / p, 0, 1), np.clip((self.burst - tau) / p, 0, 1)
        r = np.minimum(up, down)
        dr = np.where((tau < p) & (r == up), 1 / p, 0.0) - np.where(
            (tau > self.burst - p) & (r == down) & (r > 0), 1 / p, 0.0
        )
        s = 0.5 * (1 - np.cos(math.pi * r))
        return s, 0.5 * math.pi * np.sin(math.pi * r) * dr

    def __call__(self, t: float) -> tuple[float, float]:
        x, v = self.evaluate(np.array([t]))
        return float(x[0]), float(v[0])

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        s, ds = self._envelope(t)
        om = 2 * math.pi * self.frequency
        sn, cs = np.sin(om * t), np.cos(om * t)
        return self.amplitude * s * sn, self.amplitude * (ds * sn + s * om * cs)

    @property
    def max_velocity(self) -> float:
        return 2 * math.pi * self.frequency * self.amplitude * 1.2

    def __repr__(self) -> str:
        return f"BurstExcitation(amplitude={self.amplitude!r}, frequency={self.frequency!r}, rest={self.rest!r})"


#: Current profiles of the controller-like tests: name -> (profile, kwargs). ``top`` is the upper current.
CONTROLLER_KINDS: dict[str, tuple[Callable[..., np.ndarray], dict]] = {
    "switch1": (switching_profile, {"hold": 1}),
    "switch10": (switching_profile, {"hold": 10}),
    "switch100": (switching_profile, {"hold": 100}),
    "switch1000": (switching_profile, {"hold": 1000}),
    "levels": (levels_profile, {}),
    "prbs": (prbs_profile, {}),
    "chirp": (chirp_profile, {}),
}
#: Motions of the controller-like tests: the paper's four sines, two road profiles, slow motion and
#: bursts that come to rest, and a piston at rest.
CONTROLLER_MOTIONS = (
    "sine0.052",
    "sine0.131",
    "sine0.262",
    "sine0.524",
    "road0.1",
    "road0.25",
    "slow",
    "burst",
    "rest",
)
DEFAULT_CONTROLLER_DURATION = 1.0
DEFAULT_HIGH_CURRENTS = (1.2, 1.4, 1.6, 1.8, 2.0)


def _motion(name: str, horizon: float, rng: np.random.Generator) -> Excitation:
    if name.startswith("sine"):
        return SineExcitation.paper_preset(float(name[4:]))
    if name.startswith("road"):
        road = RoadExcitation(rms_velocity=float(name[4:]), band=(0.5, 12.0), peak_displacement=0.03, horizon=horizon)
        road.reset(rng)
        return road
    if name == "slow":
        return SineExcitation(0.002, 0.8)  # 0.01 m/s peak: the whole cycle near velocity reversal
    if name == "burst":
        return _BurstExcitation(0.01, 2.0)  # 0.126 m/s bursts, then 0.3 s at rest
    if name == "rest":
        return NoExcitation()
    raise ValueError(f"unknown controller-test motion {name!r}; choose from {CONTROLLER_MOTIONS}")


def _controller_specs(duration: float, top: float, motions, kinds, seed: int | None) -> list[_Spec]:
    unknown = [k for k in kinds if k not in CONTROLLER_KINDS]
    if unknown:
        raise ValueError(f"unknown controller-test kind(s) {unknown}; choose from {list(CONTROLLER_KINDS)}")
    specs = []
    settle = 0.3
    for motion in motions:
        for kind in kinds:
            if motion == "rest" and kind not in ("levels", "switch100"):
                continue  # at rest every profile gives the same (zero) force: two suffice
            fn, kw = CONTROLLER_KINDS[kind]
            tops = (1.0, top) if kind.startswith("switch") else (top,)
            for hi in tops:
                name = f"ctl_{kind}_{motion}_top{hi:g}"
                exc = _motion(motion, settle + duration, _rng(seed, name, 2))
                kw2 = {**kw, **({"levels": (0.0, hi)} if kind.startswith("switch") else {"top": hi})}
                specs.append(
                    _Spec(
                        name, exc, duration, 0.0, lambda t, rng, fn=fn, kw2=kw2: fn(t, rng, **kw2),
                        {"kind": kind, "family": "controller", "motion": motion, "top_current": hi},
                        settle_time=settle,
                    )
                )  # fmt: skip
    return specs


# --------------------------------------------------------------------------------------------------------
# Test specifications and the batched run


@dataclass
class _Spec:
    """One test to record: its excitation, recorded duration (s), current profile and metadata.

    ``settle_cycles`` counts excitation periods for a periodic excitation and seconds for any other
    (``settle_time``); either way that much runs and is discarded before recording.
    """

    name: str
    excitation: Excitation
    duration: float
    settle_cycles: float
    profile: Callable[[np.ndarray, np.random.Generator], np.ndarray]
    meta: dict = field(default_factory=dict)
    settle_time: float | None = None

    @property
    def settle(self) -> float:
        if self.settle_time is not None:
            return self.settle_time
        return self.settle_cycles * self.excitation.period


def _rng(seed: int | None, name: str, stream: int) -> np.random.Generator:
    """Per-test generator: independent of the other tests in the run (``stream`` 0: profile, 1: noise)."""
    key = [zlib.crc32(name.encode()), stream]
    return np.random.default_rng(key if seed is None else [int(seed), *key])


def _paper_specs(
    cycles: float, settle_cycles: float, velocities, currents, amplitude: float, family: str = "paper"
) -> list[_Spec]:
    specs = []
    for v in velocities:
        exc = _excitation(v, amplitude)
        for i in currents:
            specs.append(
                _Spec(
                    f"sine_v{v:g}_i{i:g}", exc, cycles * exc.period, settle_cycles,
                    lambda t, rng, i=float(i): np.full(np.shape(t), i),
                    {"kind": "constant", "family": family, "nominal_current": float(i), "cycles": cycles},
                )
            )  # fmt: skip
    return specs


def _varying_specs(duration: float, settle_cycles: float, velocities, kinds, amplitude: float) -> list[_Spec]:
    unknown = [k for k in kinds if k not in PROFILES]
    if unknown:
        raise ValueError(f"unknown varying-current kind(s) {unknown}; choose from {list(PROFILES)}")
    specs = []
    for v in velocities:
        exc = _excitation(v, amplitude)
        for kind in kinds:
            specs.append(
                _Spec(
                    f"{kind}_v{v:g}", exc, duration, settle_cycles, PROFILES[kind], {"kind": kind, "family": "varying"}
                )
            )
    return specs


def _excitation(v_max: float, amplitude: float) -> SineExcitation:
    """The paper's test for a paper velocity at the paper's amplitude, else the exact sine for ``v_max``."""
    if amplitude == PAPER_AMPLITUDE and any(abs(v_max - p) < 5e-4 for p in PAPER_MAX_VELOCITIES):
        return SineExcitation.paper_preset(v_max)
    return SineExcitation.from_max_velocity(v_max, amplitude)


def _run(
    specs: list[_Spec],
    ts: float,
    noise_std: float,
    seed: int | None,
    params: BoucWenParams | None,
    progress: bool,
    method: str = "rk4",
) -> list[DamperTest]:
    """Simulate every spec in one batch; cut, noise and label each recorded part."""
    if not specs:
        return []
    if not (math.isfinite(ts) and ts > 0):
        raise ValueError(f"ts must be a positive number of seconds, got {ts!r}")
    if not (math.isfinite(noise_std) and noise_std >= 0):
        raise ValueError(f"noise_std must be a non-negative number of newtons, got {noise_std!r}")
    params = BoucWenParams() if params is None else params
    starts = [int(round(s.settle / ts)) for s in specs]
    lengths = [int(round(s.duration / ts)) for s in specs]
    if min(lengths) < 2:
        raise ValueError("every test must record at least two samples (increase cycles or duration)")
    T = max(a + b for a, b in zip(starts, lengths, strict=True))
    t = ts * np.arange(T)
    current = np.empty((T, len(specs)))
    for j, (s, k0, n) in enumerate(zip(specs, starts, lengths, strict=True)):
        prof = s.profile(ts * np.arange(n), _rng(seed, s.name, 0))
        current[:k0, j] = prof[0]  # settle on the first level
        current[k0 : k0 + n, j] = prof
        current[k0 + n :, j] = prof[-1]
    x_of, v_of = _batched_motion([s.excitation for s in specs])

    from tqdm import tqdm

    with tqdm(total=T, unit="sample", desc=f"rig, {len(specs)} tests", disable=not progress, leave=False) as bar:
        force = simulate(t, x_of, v_of, current, params, method, u0=current[0], progress=bar.update)
    xs, vs = x_of(t), v_of(t)
    tests = []
    for j, (s, k0, n) in enumerate(zip(specs, starts, lengths, strict=True)):
        sl = slice(k0, k0 + n)
        f = force[sl, j]
        if noise_std > 0:
            f = f + _rng(seed, s.name, 1).normal(0.0, noise_std, n)
        exc = s.excitation
        motion = (
            {"amplitude": exc.amplitude, "frequency": exc.frequency, "max_velocity": _paper_velocity(exc)}
            if isinstance(exc, SineExcitation)
            else {"max_velocity": round(float(np.max(np.abs(vs[sl, j]))), 3), "excitation": repr(exc)}
        )
        meta = {
            **s.meta,
            **motion,
            "settle_time": k0 * ts,
            "noise_std": noise_std,
            "ts": ts,
            "seed": seed,
            "source": SOURCE,
            "rig_params": asdict(params),
        }
        tests.append(DamperTest(s.name, ts * np.arange(n), current[sl, j], xs[sl, j], vs[sl, j], f, meta))
    return tests


def _batched_motion(excitations: Sequence[Excitation]) -> tuple[Callable, Callable]:
    """x(t), ẋ(t) of a batch of tests as functions of a time array (shape S -> S + (n,)).

    Sines (most tests) are evaluated together in one expression; any other excitation on its own.
    """
    sines = [j for j, e in enumerate(excitations) if isinstance(e, SineExcitation)]
    others = [j for j, e in enumerate(excitations) if not isinstance(e, SineExcitation)]
    amp = np.array([excitations[j].amplitude for j in sines])
    om = np.array([2 * math.pi * excitations[j].frequency for j in sines])
    ph = np.array([excitations[j].phase for j in sines])

    def both(tq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.empty((*tq.shape, len(excitations)))
        v = np.empty_like(x)
        arg = om * tq[..., None] + ph
        x[..., sines] = amp * np.sin(arg)
        v[..., sines] = (amp * om) * np.cos(arg)
        for j in others:
            x[..., j], v[..., j] = excitations[j].evaluate(tq)
        return x, v

    return (lambda tq: both(tq)[0]), (lambda tq: both(tq)[1])


def _paper_velocity(exc: SineExcitation) -> float:
    """The paper's rounded velocity label for its tests, else the exact peak velocity (m/s)."""
    for v in PAPER_MAX_VELOCITIES:
        if abs(exc.max_velocity - v) < 5e-4:
            return v
    return exc.max_velocity


# --------------------------------------------------------------------------------------------------------
# Public API


def paper_protocol(
    ts: float = 1e-4,
    cycles: float = DEFAULT_CYCLES,
    noise_std: float = DEFAULT_NOISE_STD,
    seed: int | None = 0,
    settle_cycles: float = 1.0,
    params: BoucWenParams | None = None,
    velocities: Sequence[float] = PAPER_MAX_VELOCITIES,
    currents: Sequence[float] = PAPER_CURRENTS,
    amplitude: float = PAPER_AMPLITUDE,
    progress: bool = False,
) -> list[DamperTest]:
    """The paper's constant-current tests (default 4 velocities × 11 currents = 44), recorded from the rig.

    ``ts`` sample time (s); ``cycles`` recorded excitation cycles per test after ``settle_cycles``
    discarded ones; ``noise_std`` load-cell noise (N); ``velocities`` maximum piston velocities (m/s;
    the paper's are 0.4/1/2/4 Hz at X = 20.85 mm); ``currents`` (A); ``params`` the rig's parameters.
    Tests are ordered velocity-major, current-minor and named ``sine_v<v>_i<current>``.
    """
    return _run(
        _paper_specs(cycles, settle_cycles, velocities, currents, amplitude), ts, noise_std, seed, params, progress
    )


def varying_current_tests(
    ts: float = 1e-4,
    duration: float = DEFAULT_VARYING_DURATION,
    noise_std: float = DEFAULT_NOISE_STD,
    seed: int | None = 0,
    settle_cycles: float = 1.0,
    params: BoucWenParams | None = None,
    velocities: Sequence[float] = PAPER_MAX_VELOCITIES,
    kinds: Sequence[str] = VARYING_KINDS,
    amplitude: float = PAPER_AMPLITUDE,
    progress: bool = False,
) -> list[DamperTest]:
    """Time-varying-current tests (``kinds`` × ``velocities``, each ``duration`` s recorded), named
    ``<kind>_v<v>``; see the module docstring for the profiles."""
    return _run(
        _varying_specs(duration, settle_cycles, velocities, kinds, amplitude), ts, noise_std, seed, params, progress
    )


def generate_dataset(
    ts: float = 1e-4,
    cycles: float = DEFAULT_CYCLES,
    varying_duration: float = DEFAULT_VARYING_DURATION,
    noise_std: float = DEFAULT_NOISE_STD,
    seed: int | None = 0,
    settle_cycles: float = 1.0,
    params: BoucWenParams | None = None,
    velocities: Sequence[float] = PAPER_MAX_VELOCITIES,
    currents: Sequence[float] = PAPER_CURRENTS,
    kinds: Sequence[str] = VARYING_KINDS,
    amplitude: float = PAPER_AMPLITUDE,
    progress: bool = False,
    high_currents: Sequence[float] = DEFAULT_HIGH_CURRENTS,
    controller_kinds: Sequence[str] = tuple(CONTROLLER_KINDS),
    controller_motions: Sequence[str] = CONTROLLER_MOTIONS,
    controller_duration: float = DEFAULT_CONTROLLER_DURATION,
    top_current: float = 2.0,
) -> list[DamperTest]:
    """The whole identification set, simulated as one batch, in four families (``meta["family"]``):

    1. ``paper`` — :func:`paper_protocol`'s 44 constant-current sine tests (0-1 A), first and in the
       paper's order, so that :func:`~mr_env.identification.data.split_train_validation` on them gives the
       paper's split;
    2. ``varying`` — :func:`varying_current_tests` (``kinds=()`` for none);
    3. ``high-current`` — the same sines at constant ``high_currents`` (A; default 1.2-2 A: the
       RD-8041-1's intermittent range);
    4. ``controller`` — :func:`controller_tests`: what a controller or an agent commands (bang-bang
       switching every 1/10/100/1000 samples, random levels and holds, PRBS, chirps, up to ``top_current``
       A) under the four sines, road motion, slow motion, bursts that come to rest, and rest.

    Each test equals the one the family's own function gives for the same arguments."""
    specs = _paper_specs(cycles, settle_cycles, velocities, currents, amplitude)
    specs += _varying_specs(varying_duration, settle_cycles, velocities, kinds, amplitude)
    specs += _paper_specs(cycles, settle_cycles, velocities, high_currents, amplitude, family="high-current")
    specs += _controller_specs(controller_duration, top_current, controller_motions, controller_kinds, seed)
    return _run(specs, ts, noise_std, seed, params, progress)


def controller_tests(
    ts: float = 1e-4,
    duration: float = DEFAULT_CONTROLLER_DURATION,
    noise_std: float = DEFAULT_NOISE_STD,
    seed: int | None = 0,
    params: BoucWenParams | None = None,
    kinds: Sequence[str] = tuple(CONTROLLER_KINDS),
    motions: Sequence[str] = CONTROLLER_MOTIONS,
    top_current: float = 2.0,
    progress: bool = False,
) -> list[DamperTest]:
    """Tests with the currents a controller commands (:data:`CONTROLLER_KINDS`) under
    :data:`CONTROLLER_MOTIONS`, ``duration`` s each after 0.3 s discarded, named
    ``ctl_<kind>_<motion>_top<A>``; bang-bang kinds run at a top current of 1 A and of ``top_current``."""
    return _run(_controller_specs(duration, top_current, motions, kinds, seed), ts, noise_std, seed, params, progress)
