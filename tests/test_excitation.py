"""Piston excitations: the road-like excitation, motion checks and the excitation registry."""

import math

import numpy as np
import pytest

from mr_env.signals import (
    EXCITATIONS,
    CallableExcitation,
    MixedExcitation,
    RoadExcitation,
    check_motion,
    make_excitation,
    register_excitation,
    sine_excitation,
)
from mr_env.signals.excitation import STROKE_HALF, NoExcitation, SineExcitation


def _vrms(exc):
    _, v = exc.evaluate(exc.horizon_grid())
    return math.sqrt(np.mean(v * v))


# --- RoadExcitation ---------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(8))
def test_road_rms_velocity_matches_when_not_peak_limited(seed):
    road = RoadExcitation(peak_displacement=STROKE_HALF)
    road.reset(seed)
    assert not road.peak_limited
    np.testing.assert_allclose(_vrms(road), 0.1, rtol=1e-6)
    np.testing.assert_allclose(road.realised_rms_velocity, 0.1, rtol=1e-6)
    road = RoadExcitation(rms_velocity=0.03, band=(1.0, 5.0), n_components=5, horizon=4.0)
    road.reset(seed)
    np.testing.assert_allclose(_vrms(road), 0.03, rtol=1e-6)


@pytest.mark.parametrize("seed", range(8))
def test_road_stays_within_peak_and_stroke(seed):
    # 0.3 m/s RMS would reach ~7 cm: every realisation is scaled down to the 20 mm limit
    road = RoadExcitation(rms_velocity=0.3, peak_displacement=0.02)
    road.reset(seed)
    x, v = road.evaluate(road.horizon_grid())
    assert road.peak_limited
    assert np.max(np.abs(x)) <= 0.02
    np.testing.assert_allclose(road.peak, 0.02, rtol=1e-9)
    assert road.realised_rms_velocity < 0.3
    np.testing.assert_allclose(road.realised_rms_velocity, _vrms(road), rtol=1e-12)
    np.testing.assert_allclose(road.max_velocity, np.max(np.abs(v)), rtol=1e-12)
    # at the full-stroke limit the peak between the 1 ms grid points stays within the stroke too
    full = RoadExcitation(rms_velocity=0.5, peak_displacement=STROKE_HALF)
    full.reset(seed)
    grid = full.horizon_grid()
    t_peak = grid[np.argmax(np.abs(full.evaluate(grid)[0]))]
    xf, _ = full.evaluate(np.clip(t_peak + np.linspace(-2e-3, 2e-3, 40001), 0.0, full.horizon))
    assert np.max(np.abs(xf)) <= full.peak <= STROKE_HALF
    np.testing.assert_allclose(np.max(np.abs(xf)), STROKE_HALF, rtol=1e-9)
    check_motion(*full.evaluate(full.horizon_grid()))


def test_road_velocity_is_the_derivative_of_displacement():
    road = RoadExcitation(band=(0.5, 20.0), n_components=12)
    road.reset(3)
    h = 1e-5
    t = np.linspace(0.0, 2.0, 2001)
    xp, _ = road.evaluate(t + h)
    xm, _ = road.evaluate(t - h)
    _, v = road.evaluate(t)
    # central difference error ~ h² x'''/6 ≈ 1e-10 · (2π·20)³ · 3 cm ≈ 1e-4 m/s relative to |v| ~ 0.3 m/s
    np.testing.assert_allclose((xp - xm) / (2 * h), v, atol=1e-6 * road.max_velocity)


def test_road_scalar_call_matches_evaluate_and_shape():
    road = RoadExcitation()
    t = np.array([[0.0, 0.37], [1.5, 9.99]])
    x, v = road.evaluate(t)
    assert x.shape == v.shape == t.shape
    for ti, xi, vi in zip(t.ravel(), x.ravel(), v.ravel(), strict=True):
        xs, vs = road(ti)
        assert isinstance(xs, float) and isinstance(vs, float)
        assert xs == pytest.approx(xi, rel=1e-12, abs=1e-15) and vs == pytest.approx(vi, rel=1e-12, abs=1e-15)
    # the chunked path (more rows than one chunk) agrees with the pointwise one
    long_t = np.linspace(0.0, 100.0, RoadExcitation._CHUNK + 17)
    xl, _ = road.evaluate(long_t)
    assert xl[-1] == pytest.approx(road(long_t[-1])[0], rel=1e-12, abs=1e-15)


def test_road_seeding_and_rng_use():
    a, b, c = RoadExcitation(), RoadExcitation(), RoadExcitation()
    a.reset(42)
    b.reset(np.random.default_rng(42))
    c.reset(43)
    t = np.linspace(0.0, 5.0, 501)
    np.testing.assert_array_equal(a.evaluate(t)[0], b.evaluate(t)[0])
    np.testing.assert_array_equal(a.phases, b.phases)
    assert not np.allclose(a.evaluate(t)[0], c.evaluate(t)[0])
    # the default realisation is the one of default_rng(0), and reset fixes it until the next reset
    d = RoadExcitation()
    d.reset(0)
    np.testing.assert_array_equal(RoadExcitation().evaluate(t)[0], d.evaluate(t)[0])
    x1 = a.evaluate(t)[0]
    a.evaluate(t)
    np.testing.assert_array_equal(a.evaluate(t)[0], x1)
    # reset draws from the given generator only: the global state is untouched, the generator advances
    # by exactly 2 · n_components uniforms (jitters, then phases)
    state = np.random.get_state()[1].copy()  # noqa: NPY002 (checking the legacy global state)
    rng = np.random.default_rng(7)
    a.reset(rng)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # noqa: NPY002
    ref = np.random.default_rng(7)
    ref.uniform(size=2 * a.n_components)
    assert rng.uniform() == ref.uniform()
    # None: fresh entropy, a different realisation
    e = RoadExcitation()
    e.reset(None)
    assert not np.array_equal(e.phases, d.phases)


def test_road_frequencies_amplitudes_follow_the_spectrum():
    road = RoadExcitation(band=(0.5, 8.0), n_components=24, peak_displacement=STROKE_HALF)
    road.reset(5)
    f = road.frequencies
    assert np.all((f > 0.5) & (f < 8.0)) and np.all(np.diff(f) > 0)
    # log-spaced: each lies in its own bin of log f
    edges = np.exp(np.linspace(np.log(0.5), np.log(8.0), 25))
    assert np.all((f > edges[:-1]) & (f < edges[1:]))
    # A_i ∝ f_i^-1/2: flat velocity spectrum on the log grid
    np.testing.assert_allclose(road.amplitudes * np.sqrt(f), road.amplitudes[0] * np.sqrt(f[0]), rtol=1e-12)


def test_road_is_band_limited():
    road = RoadExcitation(band=(0.5, 8.0), horizon=20.0)
    road.reset(11)
    t = road.horizon_grid()
    x, _ = road.evaluate(t)
    spectrum = np.abs(np.fft.rfft(x * np.hanning(t.size))) ** 2
    freqs = np.fft.rfftfreq(t.size, t[1] - t[0])
    above = spectrum[freqs > 1.5 * 8.0].sum()
    assert above < 1e-8 * spectrum.sum()
    # while the band itself holds the energy, spread over it (not all in one line)
    inside = spectrum[(freqs >= 0.4) & (freqs <= 8.5)].sum()
    assert inside > 0.999 * spectrum.sum()
    assert spectrum[freqs > 2.0].sum() > 0.05 * spectrum.sum()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rms_velocity": 0.0}, r"rms_velocity must be a positive finite number \(m/s\)"),
        ({"rms_velocity": float("nan")}, "rms_velocity must be a positive finite"),
        ({"rms_velocity": "fast"}, "rms_velocity must be a positive finite"),
        ({"band": (8.0, 0.5)}, r"band must satisfy 0 < low < high"),
        ({"band": (2.0, 2.0)}, r"band must satisfy 0 < low < high"),
        ({"band": (0.0, 8.0)}, r"band must satisfy 0 < low < high"),
        ({"band": (0.5, float("inf"))}, r"band must satisfy"),
        ({"band": (0.5, 1000.0)}, r"high <= 250 Hz"),
        ({"band": (0.5,)}, r"band must be a \(low, high\) pair in Hz"),
        ({"band": 8.0}, r"band must be a \(low, high\) pair in Hz"),
        ({"n_components": 0}, "n_components must be an integer >= 1"),
        ({"n_components": 2.5}, "n_components must be an integer >= 1"),
        ({"n_components": True}, "n_components must be an integer >= 1"),
        ({"peak_displacement": 0.0}, r"peak_displacement must be a positive finite number \(m\)"),
        ({"peak_displacement": 30.0}, r"30000.00 mm exceeds the damper's ±37 mm stroke"),
        ({"peak_displacement": 0.038}, "exceeds the damper's ±37 mm stroke"),
        ({"horizon": -1.0}, r"horizon must be a positive finite number \(s\)"),
        ({"horizon": float("inf")}, "horizon must be a positive finite"),
    ],
)
def test_road_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RoadExcitation(**kwargs)


def test_road_repr_and_numpy_integer_components():
    road = RoadExcitation(n_components=np.int64(3), horizon=2.5)
    assert road.n_components == 3 and road.frequencies.shape == (3,)
    assert repr(road) == (
        "RoadExcitation(rms_velocity=0.1, band=(0.5, 8.0), n_components=3, peak_displacement=0.03, horizon=2.5)"
    )
    grid = road.horizon_grid()
    assert grid[0] == 0.0 and grid[-1] == 2.5 and np.max(np.diff(grid)) <= 1e-3 + 1e-12


# --- check_motion -----------------------------------------------------------------------------------


def test_check_motion():
    t = np.linspace(0.0, 1.0, 11)
    check_motion(0.02 * np.sin(t), 0.02 * np.cos(t))
    check_motion(np.array([]), np.array([]))
    with pytest.raises(ValueError, match=r"my rig: peak displacement 40.00 mm exceeds the damper's ±37 mm stroke"):
        check_motion(np.array([0.0, -0.04]), np.zeros(2), what="my rig")
    with pytest.raises(ValueError, match=r"excitation: displacement must be finite, got 1 NaN/inf value\(s\) of 3"):
        check_motion(np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(ValueError, match="excitation: velocity must be finite"):
        check_motion(np.zeros(3), np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ValueError, match="same shape"):
        check_motion(np.zeros(3), np.zeros(4))


# --- registry and sine factory ----------------------------------------------------------------------


def test_registry_names_and_make_by_name():
    assert {"none", "sine", "road"} <= set(EXCITATIONS.names())
    assert isinstance(make_excitation("none"), NoExcitation)
    assert isinstance(make_excitation(None), NoExcitation)
    road = make_excitation("road", rms_velocity=0.05, n_components=4, horizon=3.0)
    assert isinstance(road, RoadExcitation) and road.n_components == 4
    np.testing.assert_allclose(road.realised_rms_velocity, 0.05, rtol=1e-6)
    sine = make_excitation("sine", frequency=2.0, amplitude=0.01)
    assert isinstance(sine, SineExcitation) and (sine.frequency, sine.amplitude) == (2.0, 0.01)


def test_registry_instance_passthrough_and_errors():
    road = RoadExcitation()
    assert make_excitation(road) is road

    class Duck:  # an object with reset(rng) and evaluate(t), not an Excitation
        def reset(self, rng):
            pass

        def evaluate(self, t):
            return np.zeros_like(t), np.zeros_like(t)

    duck = Duck()
    assert make_excitation(duck) is duck
    with pytest.raises(ValueError, match=r"unknown excitation 'bump'; accepted names: .*none.*road.*sine"):
        make_excitation("bump")
    with pytest.raises(ValueError, match="only accepted with a excitation name"):
        make_excitation(road, rms_velocity=0.2)
    with pytest.raises(ValueError, match="only accepted with a excitation name"):
        make_excitation(lambda t: (t, t), rms_velocity=0.2)
    with pytest.raises(TypeError, match="excitation must be one of"):
        make_excitation(42)
    with pytest.raises(ValueError, match="amplitude must be positive"):
        make_excitation("sine", amplitude=-0.01)


def test_register_excitation(monkeypatch):
    monkeypatch.setattr(EXCITATIONS, "_entries", dict(EXCITATIONS._entries))
    register_excitation("slow_road", lambda **kw: RoadExcitation(band=(0.2, 2.0), **kw))
    assert "slow_road" in EXCITATIONS.names()
    assert make_excitation("slow_road", n_components=3).band == (0.2, 2.0)
    with pytest.raises(TypeError, match="must be callable"):
        register_excitation("broken", 3)


def test_callable_excitation_vectorised_and_scalar_only():
    calls = []

    def vectorised(t):
        calls.append(np.shape(t))
        return 0.01 * np.sin(t), 0.01 * np.cos(t)

    def scalar_only(t):
        return 0.01 * math.sin(t), 0.01 * math.cos(t)  # math.sin rejects arrays

    t = np.linspace(0.0, 3.0, 7).reshape(7, 1)
    exc = make_excitation(vectorised)
    assert isinstance(exc, CallableExcitation)
    x, v = exc.evaluate(t)
    assert calls == [(7, 1)] and x.shape == v.shape == (7, 1)
    np.testing.assert_allclose(x, 0.01 * np.sin(t))
    for fn in (scalar_only, lambda t: (0.005, 0.0)):  # the constant one returns the wrong shape for arrays
        exc = make_excitation(fn)
        x, v = exc.evaluate(t)
        assert x.shape == v.shape == (7, 1)
        np.testing.assert_allclose(x, np.vectorize(lambda s, fn=fn: fn(s)[0])(t))
    xs, vs = make_excitation(scalar_only)(0.5)
    assert (
        isinstance(xs, float)
        and xs == pytest.approx(0.01 * math.sin(0.5))
        and vs == pytest.approx(0.01 * math.cos(0.5))
    )
    with pytest.raises(ValueError, match=r"must return a pair \(x in m, v in m/s\)"):
        make_excitation(lambda t: 1.0).evaluate(t)
    with pytest.raises(TypeError, match="must be callable"):
        CallableExcitation(3.0)


def test_sine_factory_paper_presets_and_custom():
    s = sine_excitation()
    assert (s.frequency, s.amplitude) == (1.0, 0.02085)
    for v_max, f in ((0.052, 0.4), (0.262, 2.0), (0.524, 4.0)):
        assert sine_excitation(v_max).frequency == f  # exactly the paper's frequency, not v_max / (2π X)
    custom = sine_excitation(0.2)
    assert custom.max_velocity == pytest.approx(0.2, rel=1e-12) and custom.amplitude == 0.02085
    other = sine_excitation(0.131, amplitude=0.01)  # not the paper's amplitude: from v_max
    assert other.max_velocity == pytest.approx(0.131, rel=1e-12)
    given = sine_excitation(v_max=9.0, frequency=3.0, phase=0.5)
    assert (given.frequency, given.phase) == (3.0, 0.5)
    with pytest.raises(ValueError, match=r"v_max must be a positive finite number \(m/s\)"):
        sine_excitation(-0.1)
    with pytest.raises(ValueError, match="exceeds the damper's ±37 mm stroke"):
        sine_excitation(0.2, amplitude=0.05)


# ---- MixedExcitation ---------------------------------------------------------------------------------------------
def test_mixed_excitation_draws_each_member_and_is_that_member_until_the_next_reset():
    mixed = make_excitation("mixed")
    assert isinstance(mixed, MixedExcitation) and mixed.random and len(mixed.members) == 5
    t = np.linspace(0.0, 0.5, 501)
    rng = np.random.default_rng(0)
    counts = np.zeros(5, dtype=int)
    for _ in range(300):
        mixed.reset(rng)
        counts[mixed._index] += 1
        x, v = mixed.evaluate(t)
        xa, va = mixed.active.evaluate(t)
        np.testing.assert_array_equal(x, xa)
        np.testing.assert_array_equal(v, va)
        assert mixed(0.1) == mixed.active(0.1)
        assert mixed.max_velocity == mixed.active.max_velocity
    assert counts.min() > 30  # equal weights: 60 each expected
    velocities = sorted(m.max_velocity for m in mixed.members if isinstance(m, SineExcitation))
    np.testing.assert_allclose(velocities, [0.0524, 0.131, 0.262, 0.524], rtol=5e-3)


def test_mixed_excitation_is_reproducible_and_takes_weights_and_pairs():
    a, b = MixedExcitation(), MixedExcitation()
    for seed in range(5):
        a.reset(seed)
        b.reset(seed)
        np.testing.assert_array_equal(a.evaluate(np.arange(100) * 1e-3)[1], b.evaluate(np.arange(100) * 1e-3)[1])
    only_road = MixedExcitation([("sine", {"v_max": 0.262}), "road"], weights=[0.0, 1.0])
    for seed in range(5):
        only_road.reset(seed)
        assert isinstance(only_road.active, RoadExcitation)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"members": []}, "at least one"),
        ({"weights": [1.0, 1.0]}, "weights must be 5"),
        ({"weights": [1.0, -1.0, 1.0, 1.0, 1.0]}, "weights must be"),
        ({"weights": [0.0] * 5}, "positive sum"),
        ({"members": ["bogus"]}, "bogus"),
    ],
)
def test_mixed_excitation_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MixedExcitation(**kwargs)
