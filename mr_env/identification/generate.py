"""``mrdamper generate-data``: the identification data set, recorded from the virtual rig (RIG.md).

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

import argparse
import math
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from mr_env.identification.data import DamperTest, write_dataset
from mr_env.plants.rig import BoucWenParams, simulate
from mr_env.signals.excitation import PAPER_AMPLITUDE, PAPER_MAX_VELOCITIES, SineExcitation

#: The paper's currents: 0 to 1 A in 0.1 A steps.
PAPER_CURRENTS = tuple(round(0.1 * k, 1) for k in range(11))
VARYING_KINDS = ("steps", "random", "bandlimited")
#: The staircase of the ``steps`` profile (A), repeated: large and small steps, up and down.
STEP_LEVELS = (0.0, 1.0, 0.0, 0.5, 1.0, 0.2, 0.8, 0.4, 0.0, 0.6, 0.1, 0.9, 0.3, 0.7)
DEFAULT_NOISE_STD = 2.0
DEFAULT_CYCLES = 3
DEFAULT_VARYING_DURATION = 5.0
SOURCE = "virtual rig: modified Bouc-Wen, RIG.md parameters (mr_env.plants.rig)"


# --------------------------------------------------------------------------------------------------------
# Current profiles: functions of (time array in s, generator) -> current in A, held per sample.


def step_profile(t: np.ndarray, rng: np.random.Generator | None = None, hold: float = 0.3) -> np.ndarray:
    """The fixed staircase :data:`STEP_LEVELS`, each level held ``hold`` s (0.3 s is no multiple of any
    test period, so the steps fall at varied phases of the motion)."""
    k = np.floor(np.asarray(t) / hold + 1e-9).astype(int) % len(STEP_LEVELS)
    return np.asarray(STEP_LEVELS)[k]


def random_profile(
    t: np.ndarray,
    rng: np.random.Generator,
    hold: tuple[float, float] = (0.02, 0.4),
    levels: tuple[float, float] = (0.0, 1.0),
) -> np.ndarray:
    """Random piecewise-constant current: levels uniform in ``levels`` (A), holds uniform in ``hold`` (s)."""
    t = np.asarray(t, dtype=float)
    span = t[-1] - t[0]
    holds = rng.uniform(*hold, size=int(span / hold[0]) + 2)
    edges = t[0] + np.concatenate([[0.0], np.cumsum(holds)])
    values = rng.uniform(*levels, size=holds.size)
    return values[np.searchsorted(edges, t, side="right") - 1]


def bandlimited_profile(
    t: np.ndarray, rng: np.random.Generator, bandwidth: float = 5.0, mean: float = 0.5, std: float = 0.25
) -> np.ndarray:
    """Gaussian noise low-passed at ``bandwidth`` Hz (4th-order Butterworth, zero phase), scaled to ``mean``
    ± ``std`` A and clipped to 0-1 A."""
    from scipy.signal import butter, sosfiltfilt

    t = np.asarray(t, dtype=float)
    ts = float(t[1] - t[0])
    if not 0 < bandwidth < 0.5 / ts:
        raise ValueError(f"bandwidth {bandwidth} Hz must lie below the Nyquist frequency {0.5 / ts} Hz")
    sos = butter(4, bandwidth, fs=1.0 / ts, output="sos")
    w = sosfiltfilt(sos, rng.standard_normal(t.size + 2000))[1000:-1000]  # trim the filter's edges
    return np.clip(mean + std * (w - w.mean()) / w.std(), 0.0, 1.0)


PROFILES: dict[str, Callable[..., np.ndarray]] = {
    "steps": step_profile,
    "random": random_profile,
    "bandlimited": bandlimited_profile,
}


# --------------------------------------------------------------------------------------------------------
# Test specifications and the batched run


@dataclass
class _Spec:
    """One test to record: its excitation, recorded duration (s), current profile and metadata."""

    name: str
    excitation: SineExcitation
    duration: float
    settle_cycles: float
    profile: Callable[[np.ndarray, np.random.Generator], np.ndarray]
    meta: dict = field(default_factory=dict)

    @property
    def settle(self) -> float:
        return self.settle_cycles * self.excitation.period


def _rng(seed: int | None, name: str, stream: int) -> np.random.Generator:
    """Per-test generator: independent of the other tests in the run (``stream`` 0: profile, 1: noise)."""
    key = [zlib.crc32(name.encode()), stream]
    return np.random.default_rng(key if seed is None else [int(seed), *key])


def _paper_specs(cycles: float, settle_cycles: float, velocities, currents, amplitude: float) -> list[_Spec]:
    specs = []
    for v in velocities:
        exc = _excitation(v, amplitude)
        for i in currents:
            specs.append(
                _Spec(
                    f"sine_v{v:g}_i{i:g}", exc, cycles * exc.period, settle_cycles,
                    lambda t, rng, i=float(i): np.full(np.shape(t), i),
                    {"kind": "constant", "nominal_current": float(i), "cycles": cycles},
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
            specs.append(_Spec(f"{kind}_v{v:g}", exc, duration, settle_cycles, PROFILES[kind], {"kind": kind}))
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
    amp = np.array([s.excitation.amplitude for s in specs])
    om = np.array([2 * math.pi * s.excitation.frequency for s in specs])

    def x_of(tq: np.ndarray) -> np.ndarray:
        return amp * np.sin(om * tq[..., None])

    def v_of(tq: np.ndarray) -> np.ndarray:
        return (amp * om) * np.cos(om * tq[..., None])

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
        meta = {
            **s.meta,
            "amplitude": exc.amplitude,
            "frequency": exc.frequency,
            "max_velocity": _paper_velocity(exc),
            "settle_time": k0 * ts,
            "noise_std": noise_std,
            "ts": ts,
            "seed": seed,
            "source": SOURCE,
            "rig_params": asdict(params),
        }
        tests.append(DamperTest(s.name, ts * np.arange(n), current[sl, j], xs[sl, j], vs[sl, j], f, meta))
    return tests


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
) -> list[DamperTest]:
    """:func:`paper_protocol` followed by :func:`varying_current_tests` (``kinds=()`` for none), simulated as
    one batch; each test equals the one those functions give for the same arguments."""
    specs = _paper_specs(cycles, settle_cycles, velocities, currents, amplitude)
    specs += _varying_specs(varying_duration, settle_cycles, velocities, kinds, amplitude)
    return _run(specs, ts, noise_std, seed, params, progress)


# --------------------------------------------------------------------------------------------------------
# CLI


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``mrdamper generate-data``."""
    parser.description = (
        "Record the identification data set from the virtual rig (RIG.md): the paper's 44 constant-current "
        "sine tests (X = 20.85 mm; 0.052/0.131/0.262/0.524 m/s; 0-1 A in 0.1 A steps) plus time-varying-current "
        "tests (steps, random piecewise-constant, band-limited) at the same velocities, with load-cell noise."
    )
    parser.add_argument(
        "-o", "--output", type=Path, default=Path("rig_dataset.npz"),
        help="output file; .npz (compact, exact) or .csv (text; see mr_env.identification.data) (default: %(default)s)",
    )  # fmt: skip
    parser.add_argument("--ts", type=float, default=1e-4, help="sample time in s (default: %(default)g)")
    parser.add_argument(
        "--cycles",
        type=float,
        default=DEFAULT_CYCLES,
        help="recorded cycles per constant-current test (default: %(default)g)",
    )
    parser.add_argument(
        "--settle-cycles", type=float, default=1.0,
        help="cycles run and discarded before recording, the start-up transient (default: %(default)g)",
    )  # fmt: skip
    parser.add_argument(
        "--noise",
        type=float,
        default=DEFAULT_NOISE_STD,
        help="load-cell noise standard deviation in N (default: %(default)g)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the noise and random current profiles (default: %(default)s)"
    )
    parser.add_argument(
        "--velocities", type=_floats, default=list(PAPER_MAX_VELOCITIES),
        help="comma-separated maximum piston velocities in m/s (default: the paper's 0.052,0.131,0.262,0.524)",
    )  # fmt: skip
    parser.add_argument(
        "--currents", type=_floats, default=list(PAPER_CURRENTS),
        help="comma-separated constant currents in A (default: 0,0.1,...,1)",
    )  # fmt: skip
    parser.add_argument(
        "--varying", default=",".join(VARYING_KINDS),
        help="comma-separated time-varying-current kinds from steps,random,bandlimited, or 'none' (default: all)",
    )  # fmt: skip
    parser.add_argument(
        "--varying-duration", type=float, default=DEFAULT_VARYING_DURATION,
        help="recorded seconds per time-varying-current test (default: %(default)g)",
    )  # fmt: skip
    parser.add_argument(
        "--precision", type=int, default=10, help="significant digits in a CSV file (default: %(default)s)"
    )
    parser.add_argument(
        "--figures", type=Path, default=None, help="also plot Figs. 2-5 (force vs x and v) into this folder"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.epilog = (
        "With the defaults: 56 tests, 2.0 million samples, an 80 MB .npz, in about 5-10 s. Each test's noise and "
        "random current profile are seeded by (--seed, test name). Example: mrdamper generate-data -o data/rig.npz "
        "--figures figures/"
    )


def run(args: argparse.Namespace) -> int:
    """``mrdamper generate-data``: generate, write, summarise."""
    kinds = [] if args.varying.strip().lower() == "none" else [k.strip() for k in args.varying.split(",") if k.strip()]
    if args.output.suffix.lower() not in (".npz", ".csv"):
        raise SystemExit(f"generate-data: --output must end in .npz or .csv, got {args.output}")
    t0 = time.perf_counter()
    try:
        tests = generate_dataset(
            ts=args.ts, cycles=args.cycles, varying_duration=args.varying_duration, noise_std=args.noise,
            seed=args.seed, settle_cycles=args.settle_cycles, velocities=args.velocities, currents=args.currents,
            kinds=kinds, progress=not args.quiet,
        )  # fmt: skip
    except ValueError as exc:  # bad option values: a one-line error, not a traceback
        raise SystemExit(f"generate-data: {exc}") from None
    elapsed = time.perf_counter() - t0
    write_dataset(tests, args.output, precision=args.precision)
    n_const = sum(t.meta["kind"] == "constant" for t in tests)
    samples = sum(len(t) for t in tests)
    print(
        f"wrote {args.output}: {len(tests)} tests ({n_const} constant-current, {len(tests) - n_const} varying), "
        f"{samples} samples at ts = {args.ts:g} s, noise {args.noise:g} N, seed {args.seed}; "
        f"simulated in {elapsed:.1f} s"
    )
    if args.figures is not None:
        from mr_env.identification.figures import plot_characteristics

        for path in plot_characteristics(tests, args.figures):
            print(f"wrote {path}")
    return 0
