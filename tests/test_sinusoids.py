"""Sums of sinusoids on a uniform grid (mr_env.signals.sinusoids): the direct numbers to rounding, bitwise the
same at any window of a grid and any count of signals, and the road's scale from closed forms."""

import importlib
import math

import numpy as np
import pytest

import mr_env.signals.road as road_module
import mr_env.signals.sinusoids as sinusoids_module
from mr_env.signals.random_signals import RandomMultisine, RandomSteps, ReachableReference
from mr_env.signals.road import RoadExcitation
from mr_env.signals.shapes import Multisine
from mr_env.signals.sinusoids import BLOCK, grid_step, rotation_table, sinusoid_sums

T = np.arange(15001) * 1e-4  # the env's default grid


def components(m, k, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(1e-3, 1e-2, (m, k)), 2 * np.pi * rng.uniform(0.5, 8.0, (m, k)), rng.uniform(0, 2 * np.pi, (m, k))


def direct(a, w, p, t):
    th = t[None, :, None] * w[:, None, :] + p[:, None, :]
    s, c = np.sin(th), np.cos(th)
    return np.stack([(s * a[:, None]).sum(-1), (c * (a * w)[:, None]).sum(-1), -(s * (a * w * w)[:, None]).sum(-1)])


@pytest.mark.parametrize("k", [1, 3, 24])
def test_block_sums_are_the_direct_ones_to_rounding(k):
    a, w, p = components(3, k)
    out, ref = sinusoid_sums(a, w, p, T, 3), direct(a, w, p, T)
    for d in range(3):
        scale = np.abs(ref[d]).max()
        assert np.abs(out[d] - ref[d]).max() <= 1e-13 * scale
    assert np.array_equal(sinusoid_sums(a, w, p, T, 1), out[:1])


@pytest.mark.parametrize("window", [(0, 64), (0, 256), (64, 128), (256, 512), (1024, 15001), (12288, 15001), (0, 10)])
def test_windows_on_block_boundaries_are_the_whole_grids_numbers(window):
    a, w, p = components(4, 24)
    whole = sinusoid_sums(a, w, p, T, 3)
    lo, hi = window
    np.testing.assert_array_equal(sinusoid_sums(a, w, p, T[lo:hi], 3), whole[:, :, lo:hi])


def test_a_signals_numbers_do_not_depend_on_the_others():
    a, w, p = components(300, 24)  # more than one chunk of rows
    together = sinusoid_sums(a, w, p, T[:4096], 2)
    for i in (0, 1, 127, 128, 299):
        np.testing.assert_array_equal(
            sinusoid_sums(a[i : i + 1], w[i : i + 1], p[i : i + 1], T[:4096], 2), together[:, i : i + 1]
        )


def test_grid_step_snaps_and_refuses_irregular_grids():
    assert grid_step(T[12288:12544]) == 1e-4 == grid_step(T[:2])
    assert grid_step(np.linspace(0.0, 100.0, 65553)) == pytest.approx(100.0 / 65552, rel=1e-15)
    assert grid_step(np.array([0.0, 1.0, 3.0])) is None
    assert grid_step(np.array([0.5])) is None and grid_step(np.zeros((2, 2))) is None
    assert grid_step(np.array([1.0, 0.0])) is None


def test_irregular_times_take_the_direct_path():
    a, w, p = components(2, 5)
    t = np.sort(np.random.default_rng(1).uniform(0, 1.5, 300))
    np.testing.assert_allclose(sinusoid_sums(a, w, p, t, 3), direct(a, w, p, t), rtol=1e-12, atol=1e-15)


def test_rotation_table_is_cos_and_sin():
    _, w, _ = components(2, 6)
    table = rotation_table(w, 1e-4)
    angle = (np.arange(BLOCK) * 1e-4)[:, None, None] * w
    assert table.shape == (BLOCK, 2, 12)
    np.testing.assert_allclose(table[:, :, :6], np.cos(angle), atol=1e-15)
    np.testing.assert_allclose(table[:, :, 6:], np.sin(angle), atol=1e-15)


def numpy_doubling(first_c, first_s, omega, step, size):
    """The rotation by doubling as NumPy products (the code the compiled kernel replaced): the oracle."""
    c, s = np.empty((size, *omega.shape)), np.empty((size, *omega.shape))
    c[0], s[0] = first_c, first_s
    n = 1
    while n < size:
        k = min(n, size - n)
        angle = (n * step) * omega
        cn, sn = np.cos(angle), np.sin(angle)
        c0, s0 = c[:k], s[:k]
        c[n : n + k] = c0 * cn - s0 * sn
        s[n : n + k] = s0 * cn + c0 * sn
        n *= 2
    return c, s


@pytest.mark.parametrize("size", [1, 2, 21, BLOCK])
def test_rotation_by_doubling_is_the_numpy_products(size):
    """The compiled rotation (the rotation table, and the block starts of exact_starts=False) is bitwise the NumPy
    products it replaced, on contiguous and strided arrays."""
    _, w, p = components(5, 24, seed=3)
    c, s = numpy_doubling(np.cos(p), np.sin(p), w, 64e-4, size)
    got_c, got_s = np.empty((size, 5, 24)), np.empty((size, 5, 24))
    got_c[0], got_s[0] = np.cos(p), np.sin(p)
    sinusoids_module._rotate_by_doubling(got_c, got_s, w, 64e-4)
    np.testing.assert_array_equal(got_c, c)
    np.testing.assert_array_equal(got_s, s)
    table = rotation_table(w, 1e-4)  # c and s: strided views of one array
    c, s = numpy_doubling(1.0, 0.0, w, 1e-4, BLOCK)
    np.testing.assert_array_equal(table, np.concatenate([c, s], axis=-1))


def test_bad_arguments():
    a, w, p = components(2, 3)
    with pytest.raises(ValueError, match="orders must be 1, 2 or 3"):
        sinusoid_sums(a, w, p, T, 4)
    with pytest.raises(ValueError, match=r"one shape \(m, K\)"):
        sinusoid_sums(a, w[:, :2], p, T)


def test_multisine_rows_are_each_signals_own_numbers():
    sigs = [RandomMultisine() for _ in range(5)]
    rng = np.random.default_rng(2)
    for s in sigs:
        s.reset(rng)
    rows = Multisine.evaluate_rows(sigs, T[:1000])
    for j, s in enumerate(sigs):
        for d in range(3):
            np.testing.assert_array_equal(rows[d][j], s.evaluate(T[:1000])[d])
    late = Multisine(start_time=0.05)
    np.testing.assert_array_equal(
        np.stack(Multisine.evaluate_rows([late, late], T[:1000])[0]), np.stack([late.evaluate(T[:1000])[0]] * 2)
    )


# --- the road's scale without evaluating its horizon ---------------------------------------------------------
@pytest.mark.parametrize("seed", range(6))
def test_road_peak_is_the_continuous_maximum(seed):
    road = RoadExcitation(rms_velocity=0.3, peak_displacement=0.02)
    road.reset(seed)
    x, _ = road.evaluate(np.linspace(0.0, road.horizon, 200_001))  # 50 µs: within 1e-7 relative of the maximum
    assert np.max(np.abs(x)) <= road.peak <= 0.02
    assert road.peak <= np.max(np.abs(x)) * (1 + 1e-7)


def test_rotated_block_starts_are_the_sums_to_rounding_and_the_peak_screen_changes_no_row():
    """exact_starts=False (the block starts by rotation) gives the sums to a few units in the last place; the peak
    search's screen built on it leaves every row's value what the search gives without it, bitwise (NaN: below its
    limit, the rest refined), on limits at, below and above the rows' maxima."""
    roads = [RoadExcitation() for _ in range(300)]
    for seed, r in enumerate(roads):
        r.reset(seed)
    unit, omega, phases = (np.stack([getattr(r, k) for r in roads]) for k in ("_shape", "_omega", "phases"))
    grid = np.linspace(0.0, 10.0, 1281)
    exact = sinusoid_sums(unit, omega, phases, grid, 2)
    rotated = sinusoid_sums(unit, omega, phases, grid, 2, exact_starts=False)
    assert not np.array_equal(rotated, exact)  # another computation
    assert np.max(np.abs(rotated - exact)[0].max(axis=1) / unit.sum(axis=1)) < 1e-13
    r = roads[0]
    args = (r.horizon, r.band[1], r.PEAK_SAMPLES_PER_PERIOD, r.PEAK_NEWTON_STEPS)
    peak = np.abs(exact[0]).max(axis=1)
    margin = 0.5 * (unit * omega**2).sum(axis=1) * (grid[1] - grid[0]) ** 2
    below = []
    for limit in (peak * np.random.default_rng(0).uniform(0.9, 1.3, peak.size), peak + margin, peak + margin * 1.01):
        screened = road_module._continuous_peak(unit, omega, phases, *args, limit)
        alone = road_module._continuous_peak(unit, omega, phases, *args, limit, screen=False)
        np.testing.assert_array_equal(screened, alone)
        below.append(int(np.isnan(screened).sum()))
    assert 0 < below[0] < peak.size and below[2] == peak.size  # both paths taken; at the margin, the exact path decides


def test_roads_reset_together_are_each_reset_alone():
    """Many RoadExcitations reset in one pass get the realisation and generator state of their own resets, bitwise,
    and the same scale; a subclass that draws otherwise resets on its own."""

    class Drawn(RoadExcitation):
        def reset(self, rng=None):
            super().reset(rng)
            self.phases = np.zeros(self.n_components)

    kinds = [{}, {"band": (1.0, 20.0), "n_components": 5}]
    together = [RoadExcitation(**kinds[j % 2]) for j in range(30)] + [Drawn()]
    alone = [RoadExcitation(**kinds[j % 2]) for j in range(30)] + [Drawn()]
    rngs, own = ([np.random.default_rng(s) for s in range(31)] for _ in range(2))
    RoadExcitation.reset_many(together, rngs)
    for a, b, rng, ref in zip(together, alone, rngs, own, strict=True):
        b.reset(ref)
        for key in ("frequencies", "phases", "_omega", "_shape", "amplitudes"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        np.testing.assert_array_equal(rng.random(8), ref.random(8))
    assert not together[-1].phases.any()


def test_road_rows_are_each_realisations_own_and_scaled_alike():
    rng = np.random.default_rng(4)
    roads = [RoadExcitation() for _ in range(6)]
    for r in roads:
        r.reset(rng)
    alone = []
    for r in roads:  # each scaled on its own, then together
        copy = RoadExcitation()
        copy.frequencies, copy.phases, copy._omega, copy._shape = r.frequencies, r.phases, r._omega, r._shape
        copy._amplitudes = None
        alone.append(copy.evaluate(T[:500]))
    x, v = RoadExcitation.evaluate_rows(roads, T[:500])
    for j in range(6):
        np.testing.assert_array_equal(x[j], alone[j][0])
        np.testing.assert_array_equal(v[j], alone[j][1])


def test_road_scale_matches_the_horizon_evaluation_of_version_1():
    """The scale from closed forms equals the one the road had from its evaluated 1 ms horizon (the
    package's signals version 1) to rounding: same realisations, same peaks."""
    for seed in range(20):
        road = RoadExcitation(rms_velocity=0.3 if seed % 2 else 0.1, peak_displacement=0.02 if seed % 2 else 0.03)
        road.reset(seed)
        grid = road.horizon_grid()
        x, v = road.evaluate(grid)
        assert math.sqrt(float(np.mean(v * v))) == pytest.approx(road.realised_rms_velocity, rel=1e-13)
        assert np.max(np.abs(x)) <= road.peak * (1 + 1e-13)


# --- random steps: bulk draws, the one-by-one numbers ---------------------------------------------------------
@pytest.mark.parametrize("kwargs", [{}, {"ramp_probability": 0.0}, {"ramp_probability": 1.0, "horizon": 0.01}])
def test_random_steps_bulk_draws_are_the_one_by_one_draws(kwargs):
    for seed in range(40):
        bulk, single = np.random.default_rng(seed), np.random.default_rng(seed)
        a, b = RandomSteps(**kwargs), RandomSteps(**kwargs)
        a.reset(bulk)
        b._draw(single.random)  # the draws one by one
        for key in ("_starts", "_y0", "_slopes", "_durations"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        assert bulk.bit_generator.state == single.bit_generator.state
        assert bulk.standard_normal() == single.standard_normal()


def test_random_steps_other_generators_draw_one_by_one():
    a, b = RandomSteps(), RandomSteps()
    a.reset(np.random.Generator(np.random.MT19937(3)))
    b._draw(np.random.Generator(np.random.MT19937(3)).random)
    np.testing.assert_array_equal(a._starts, b._starts)


@pytest.mark.parametrize(
    "kwargs", [{}, {"ramp_probability": 0.0}, {"ramp_probability": 1.0}, {"horizon": 0.01}, {"start_time": 0.3}]
)
def test_random_steps_evaluated_together_are_each_alone(kwargs, monkeypatch):
    """Rows of RandomSteps evaluated in one pass (the env's windows, in chunks of rows) give each row's own
    evaluate, bitwise: on the grid from 0, on a later window, past the horizon, and on times out of order (where
    it falls back to one row at a time)."""
    monkeypatch.setattr(RandomSteps, "_ROWS", 7)  # several chunks
    steps = [RandomSteps(**kwargs) for _ in range(20)]
    for seed, s in enumerate(steps):
        s.reset(np.random.default_rng(seed))
    t = np.arange(15001) * 1e-4
    for times in (t[:66], t[4094:8192], np.linspace(9.0, 12.0, 301), t[[5, 3, 9]], np.array([0.2])):
        together = RandomSteps.evaluate_rows(steps, times)
        for j, s in enumerate(steps):
            for q_rows, q in zip(together, s.evaluate(times), strict=True):
                np.testing.assert_array_equal(q_rows[j], q)
    reach = [ReachableReference() for _ in range(5)]
    for seed, r in enumerate(reach):
        r.reset(np.random.default_rng(seed))
    rows = ReachableReference.current_rows(reach, t[:4096], 2.5)
    np.testing.assert_array_equal(rows, np.stack([r.current(t[:4096], 2.5) for r in reach]))


@pytest.mark.parametrize("kwargs", [{}, {"n_components": 1, "offset_range": (-50.0, 80.0)}, {"n_components": 7}])
def test_random_multisines_reset_together_are_each_reset_alone(kwargs):
    """Many RandomMultisines reset in one pass get the components, offset and generator state of their own resets,
    bitwise (a subclass that draws otherwise, and one object given twice, reset one by one)."""

    class Drawn(RandomMultisine):
        def reset(self, rng):
            super().reset(rng)
            self.offset = 5.0

    together = [RandomMultisine(**kwargs) for _ in range(30)] + [Drawn(**kwargs)]
    alone = [RandomMultisine(**kwargs) for _ in range(30)] + [Drawn(**kwargs)]
    rngs, own = ([np.random.default_rng(s) for s in range(31)] for _ in range(2))
    RandomMultisine.reset_many(together, rngs)
    for a, b, rng, ref in zip(together, alone, rngs, own, strict=True):
        b.reset(ref)
        for key in ("amplitudes", "frequencies", "phases"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        assert a.offset == b.offset and type(a.offset) is float
        np.testing.assert_array_equal(rng.random(8), ref.random(8))  # the generators left where alone leaves them
    assert together[-1].offset == 5.0
    shared, ref = RandomMultisine(**kwargs), RandomMultisine(**kwargs)
    RandomMultisine.reset_many([shared, shared], [np.random.default_rng(1), np.random.default_rng(2)])
    ref.reset(np.random.default_rng(1))
    ref.reset(np.random.default_rng(2))
    np.testing.assert_array_equal(shared.phases, ref.phases)


def test_signals_version_is_recorded():
    mr_env = importlib.import_module("mr_env")
    assert mr_env.SIGNALS_VERSION == 2


@pytest.mark.parametrize(
    "kwargs", [{}, {"ramp_probability": 0.0}, {"ramp_probability": 1.0}, {"horizon": 0.01}, {"hold_range": (0.01, 2.0)}]
)
def test_random_steps_reset_together_is_each_reset_alone(kwargs, monkeypatch):
    """Many RandomSteps reset in one pass (the env's rows, in chunks of rows) get the breakpoints and generator
    states of their own resets, bitwise; other generators among them reset one by one."""
    monkeypatch.setattr(RandomSteps, "_ROWS", 7)  # several chunks
    seeds = list(range(30))
    together = [RandomSteps(**kwargs) for _ in seeds]
    alone = [RandomSteps(**kwargs) for _ in seeds]
    rngs = [np.random.default_rng(s) if s % 7 else np.random.Generator(np.random.MT19937(s)) for s in seeds]
    own = [np.random.default_rng(s) if s % 7 else np.random.Generator(np.random.MT19937(s)) for s in seeds]
    RandomSteps.reset_many(together, rngs)
    for a, b, rng, ref in zip(together, alone, rngs, own, strict=True):
        b.reset(ref)
        for key in ("_starts", "_y0", "_slopes", "_durations"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        np.testing.assert_array_equal(rng.random(8), ref.random(8))  # the generators left where alone leaves them
    shared = RandomSteps(**kwargs)  # one object given twice: reset in order, like one by one
    twice, ref = np.random.default_rng(1), np.random.default_rng(1)
    RandomSteps.reset_many([shared, shared], [twice, np.random.default_rng(2)])
    b = RandomSteps(**kwargs)
    b.reset(ref)
    b.reset(np.random.default_rng(2))
    np.testing.assert_array_equal(shared._starts, b._starts)
