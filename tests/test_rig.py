"""The virtual rig (RIG.md's modified Bouc–Wen model) and the piston excitations."""

import math

import numpy as np
import pytest

from mr_env.plants.rig import MAX_RK4_STEP, BoucWenParams, BoucWenRig
from mr_env.plants.rig_simulation import effective_current, simulate, simulate_sine
from mr_env.signals.excitation import PAPER_AMPLITUDE, PAPER_FREQUENCIES, NoExcitation, SineExcitation

# RIG.md, "Expected behaviour (X = 20.85 mm, steady state, RK4 at 100 µs)": per frequency (Hz),
# peak force (N) and energy per cycle (J) at 0, 0.5, 1 A.
RIG_TABLE = {
    0.4: ((173, 712, 1321), (13.1, 57.1, 106.7)),
    1.0: ((224, 831, 1507), (16.7, 65.4, 119.6)),
    2.0: ((314, 1033, 1818), (22.7, 78.6, 140.0)),
    4.0: ((496, 1438, 2441), (34.7, 105.1, 180.7)),
}
TABLE_CURRENTS = (0.0, 0.5, 1.0)
TABLE_RTOL = 0.01  # the table's figures are rounded to 3-4 digits; the rig matches them within 0.3 %


def _batched_sines(freqs, currents, cycles, ts=1e-4):
    """All (frequency, current) pairs as one batch for ``cycles`` periods of the slowest frequency."""
    pairs = [(f, i) for f in freqs for i in currents]
    amp = PAPER_AMPLITUDE
    om = np.array([2 * math.pi * f for f, _ in pairs])
    T = int(round(cycles / min(freqs) / ts)) + 1
    t = ts * np.arange(T)
    cur = np.array([i for _, i in pairs])
    force = simulate(
        t,
        lambda q: amp * np.sin(om * q[..., None]),
        lambda q: amp * om * np.cos(om * q[..., None]),
        np.broadcast_to(cur, (T, len(pairs))),
        u0=cur,
    )
    return pairs, t, force


def _cycle_figures(f, t, force_col, cycle):
    """Peak |F| (N) and dissipated energy ∮F dx (J) over cycle number ``cycle`` (0-based) of frequency f."""
    period = 1.0 / f
    m = (t >= cycle * period - 1e-9) & (t <= (cycle + 1) * period + 1e-9)
    v = PAPER_AMPLITUDE * 2 * math.pi * f * np.cos(2 * math.pi * f * t[m])
    return np.max(np.abs(force_col[m])), np.trapezoid(force_col[m] * v, t[m])


@pytest.fixture(scope="module")
def table_run():
    # Two cycles of 0.4 Hz (5 s); the faster tests run more cycles in the same batch.
    return _batched_sines(tuple(RIG_TABLE), TABLE_CURRENTS, cycles=2)


def test_expected_behaviour_table(table_run):
    pairs, t, force = table_run
    for j, (f, i) in enumerate(pairs):
        k = TABLE_CURRENTS.index(i)
        peak, energy = _cycle_figures(f, t, force[:, j], cycle=1)  # second cycle: steady state
        assert peak == pytest.approx(RIG_TABLE[f][0][k], rel=TABLE_RTOL), (f, i, "peak")
        assert energy == pytest.approx(RIG_TABLE[f][1][k], rel=TABLE_RTOL), (f, i, "energy")


def test_loops_widen_with_current():
    currents = np.round(np.arange(11) * 0.1, 1)
    pairs, t, force = _batched_sines((1.0,), tuple(currents), cycles=2)
    energy, reversal = [], []
    for j in range(len(pairs)):
        energy.append(_cycle_figures(1.0, t, force[:, j], cycle=1)[1])
        k = int(round(1.25 / 1e-4))  # x at +X, velocity reversal (t = 1.25 s in cycle 2)
        reversal.append(force[k, j])
    assert np.all(np.diff(energy) > 0)
    assert np.all(np.diff(reversal) > 0)  # force at reversal: the loop's width grows with current
    assert energy[-1] > 5 * energy[0]


def test_rk4_matches_lsoda():
    kw = dict(amplitude=PAPER_AMPLITUDE, frequency=4.0, current=np.array([0.0, 1.0]), duration=0.4)
    rk4 = simulate_sine(**kw, method="rk4")
    lsoda = simulate_sine(**kw, method="lsoda")
    err = np.abs(rk4.force - lsoda.force).max(axis=0)
    assert np.all(err < 2.0)  # RIG.md: about 1 N at 100 µs, 4 Hz, 0.524 m/s
    assert np.all(err / np.abs(lsoda.force).max(axis=0) < 1e-3)


def test_current_step_response_time():
    # 0 -> 1 A at a constant 0.05 m/s: 90 % of the force change in about 13 ms (RIG.md).
    ts = 1e-4
    t = np.arange(0.0, 0.3, ts)
    current = np.where(t >= 0.15, 1.0, 0.0)
    force = simulate(t, lambda q: 0.05 * q - 0.01, lambda q: np.full_like(q, 0.05), current)
    f0, f1 = force[t < 0.15][-1], force[-1]
    t90 = t[np.argmax(force >= f0 + 0.9 * (f1 - f0))] - 0.15
    assert 0.011 < t90 < 0.015


def test_step_matches_simulate_and_batch_equals_single():
    ts, currents = 1e-4, np.array([0.0, 0.4, 1.0])
    exc = SineExcitation(PAPER_AMPLITUDE, 2.0)
    ref = simulate_sine(PAPER_AMPLITUDE, 2.0, currents, duration=0.1, ts=ts).force
    rig = BoucWenRig(ts, n=3)
    rig.reset(current=currents)
    singles = [BoucWenRig(ts) for _ in currents]
    for r, i in zip(singles, currents, strict=True):
        r.reset(current=i)
    for k in range(len(ref) - 1):
        x, v = exc(k * ts)
        x1, v1 = exc((k + 1) * ts)
        f = rig.step(currents, x, v, x1, v1)
        fs = [r.step_scalar(i, x, v, x1, v1) for r, i in zip(singles, currents, strict=True)]
        np.testing.assert_allclose(f, fs, rtol=1e-12, atol=1e-9)
    # Linear interpolation of the motion across a 100 µs sample vs analytic motion: far below 0.01 N.
    np.testing.assert_allclose(f, ref[-1], atol=1e-2)


def test_per_damper_params_equal_separate_rigs():
    p = BoucWenParams()
    plist = [p, p.scaled(yield_scale=0.8, viscosity_scale=1.2)]
    t = np.arange(2000) * 1e-4
    exc = SineExcitation(PAPER_AMPLITUDE, 2.0)
    xf, vf = (lambda q: exc.evaluate(q)[0]), (lambda q: exc.evaluate(q)[1])
    both = simulate(t, xf, vf, np.full((t.size, 2), 0.5), params=plist, u0=0.5)
    for j, pj in enumerate(plist):
        np.testing.assert_allclose(both[:, j], simulate(t, xf, vf, 0.5, params=pj, u0=0.5), rtol=1e-12, atol=1e-9)


def test_scaled_params():
    p = BoucWenParams()
    s = p.scaled(yield_scale=0.5, viscosity_scale=2.0)
    assert s.alpha(1.0) == pytest.approx(0.5 * p.alpha(1.0))
    assert s.c0(0.3) == pytest.approx(2.0 * p.c0(0.3)) and s.c1(0.3) == pytest.approx(2.0 * p.c1(0.3))
    assert (s.beta, s.gamma, s.A, s.n, s.eta, s.k1) == (p.beta, p.gamma, p.A, p.n, p.eta, p.k1)
    weak = simulate_sine(PAPER_AMPLITUDE, 1.0, 1.0, 1.0, params=p.scaled(yield_scale=0.7)).force
    full = simulate_sine(PAPER_AMPLITUDE, 1.0, 1.0, 1.0).force
    assert np.abs(weak).max() < 0.85 * np.abs(full).max()
    with pytest.raises(ValueError, match="positive"):
        p.scaled(yield_scale=0.0)
    with pytest.raises(ValueError, match="eta"):
        BoucWenParams(eta=-1.0)


def test_general_exponent_and_k0_paths():
    # n = 2 through the general |z|^n branch must equal the squared fast path; k0 > 0 must run and differ.
    t = np.arange(3000) * 1e-4
    exc = SineExcitation(PAPER_AMPLITUDE, 1.0)
    xf, vf = (lambda q: exc.evaluate(q)[0]), (lambda q: exc.evaluate(q)[1])
    base = simulate(t, xf, vf, 0.5, u0=0.5)
    general = simulate(t, xf, vf, 0.5, params=[BoucWenParams(), BoucWenParams(n=2.0000000001)], u0=0.5)
    np.testing.assert_allclose(general[:, 1], base, atol=1e-3)
    k0 = simulate(t, xf, vf, 0.5, params=BoucWenParams(k0=5e3), u0=0.5)
    k0_lsoda = simulate(t, xf, vf, 0.5, params=BoucWenParams(k0=5e3), u0=0.5, method="lsoda")
    assert np.abs(k0 - base).max() > 1.0
    np.testing.assert_allclose(k0, k0_lsoda, atol=0.5)


def test_substeps_and_validation():
    assert BoucWenRig(1e-4).substeps == 1
    assert BoucWenRig(1e-3).substeps == 10
    assert BoucWenRig(2.5e-4).h <= MAX_RK4_STEP
    with pytest.raises(ValueError, match="µs"):
        BoucWenRig(1e-3, substeps=2)
    with pytest.raises(ValueError, match="ts"):
        BoucWenRig(0.0)
    with pytest.raises(ValueError, match="batch size"):
        BoucWenRig(1e-4, n=0)
    with pytest.raises(ValueError, match="noise_std"):
        BoucWenRig(1e-4, noise_std=-1.0)
    with pytest.raises(ValueError, match="uniformly"):
        simulate(np.array([0.0, 1e-4, 3e-4]), np.zeros(3), np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="method"):
        simulate(np.arange(3) * 1e-4, np.zeros(3), np.zeros(3), 0.0, method="euler")
    with pytest.raises(ValueError, match="shape"):
        simulate(np.arange(3) * 1e-4, np.zeros(4), np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="step_scalar"):
        BoucWenRig(1e-4, n=2).step_scalar(0.0, 0.0, 0.0)


def test_sampled_motion_at_coarse_sample_time():
    # Motion given as samples at 1 ms (10 RK4 substeps, linear interpolation) vs analytic motion.
    ts = 1e-3
    t = np.arange(0, 1.0, ts)
    exc = SineExcitation(0.01, 1.0)
    x, v = exc.evaluate(t)
    sampled = simulate(t, x, v, 1.0, u0=1.0)
    analytic = simulate(t, lambda q: exc.evaluate(q)[0], lambda q: exc.evaluate(q)[1], 1.0, u0=1.0)
    assert np.abs(sampled - analytic).max() < 0.01 * np.abs(analytic).max()


def test_load_cell_noise_is_seeded():
    def run(seed):
        rig = BoucWenRig(1e-4, n=4, noise_std=3.0, rng=seed)
        rig.reset()
        out = np.array([rig.step(0.5, 0.0, 0.05) - rig.force_true for _ in range(500)])
        return out

    a, b = run(1), run(1)
    np.testing.assert_array_equal(a, b)
    assert np.std(a) == pytest.approx(3.0, rel=0.1)
    assert not np.array_equal(a, run(2))
    rig = BoucWenRig(1e-4, noise_std=3.0, rng=0)
    rig.reset(rng=5)
    first = rig.step(0.0, 0.0, 0.1)
    rig.reset(rng=5)
    np.testing.assert_array_equal(first, rig.step(0.0, 0.0, 0.1))


def test_effective_current_is_exact():
    ts, eta = 1e-3, 190.0
    cur = np.r_[np.zeros(5), np.ones(20)]
    u = effective_current(cur, ts, eta, u0=0.0)
    k = np.arange(20)
    np.testing.assert_allclose(u[5:], 1.0 - np.exp(-eta * ts * k), rtol=1e-12, atol=1e-15)
    assert u.shape == cur.shape and u[0] == 0.0


def test_state_and_reset():
    rig = BoucWenRig(1e-4, n=2)
    for _ in range(100):
        rig.step(1.0, 0.0, 0.1)
    s = rig.state
    assert s.shape == (2, 3)
    assert np.all(s[:, 1] > 0) and np.all(s[:, 2] > 0)  # z and u have grown
    assert np.all(np.abs(s[:, 1]) <= BoucWenParams().z_max * (1 + 1e-9))
    rig.reset()
    assert not rig.state.any()


# ---------------------------------------------------------------------------------------------- excitation


def test_sine_excitation():
    exc = SineExcitation(0.02, 2.0, phase=0.3)
    t = np.linspace(0, 1, 11)
    x, v = exc.evaluate(t)
    for k, tk in enumerate(t):
        assert exc(tk) == pytest.approx((x[k], v[k]))
    assert exc.max_velocity == pytest.approx(2 * math.pi * 2.0 * 0.02)
    assert exc.period == 0.5
    # v is the analytic derivative of x
    h = 1e-6
    assert (exc(0.2 + h)[0] - exc(0.2 - h)[0]) / (2 * h) == pytest.approx(exc(0.2)[1], rel=1e-6)


def test_paper_presets():
    for v, f in zip((0.052, 0.131, 0.262, 0.524), PAPER_FREQUENCIES, strict=True):
        exc = SineExcitation.paper_preset(v)
        assert (exc.amplitude, exc.frequency) == (PAPER_AMPLITUDE, f)
        assert exc.max_velocity == pytest.approx(v, abs=5e-4)
        exact = SineExcitation.from_max_velocity(v)
        assert exact.max_velocity == pytest.approx(v)
        assert exact.frequency == pytest.approx(f, rel=0.01)
    with pytest.raises(ValueError, match="preset"):
        SineExcitation.paper_preset(0.3)


def test_stroke_and_argument_validation():
    with pytest.raises(ValueError, match="stroke"):
        SineExcitation(0.04, 1.0)
    with pytest.raises(ValueError, match="stroke"):
        SineExcitation(20.85, 1.0)  # millimetres by mistake
    with pytest.raises(ValueError, match="stroke"):
        SineExcitation.from_max_velocity(0.1, amplitude=0.05)
    with pytest.raises(ValueError, match="frequency"):
        SineExcitation(0.02, 0.0)
    with pytest.raises(ValueError, match="amplitude"):
        SineExcitation(-0.01, 1.0)
    SineExcitation(0.037, 1.0)  # the full stroke is allowed


def test_no_excitation():
    exc = NoExcitation()
    exc.reset(np.random.default_rng(0))
    assert exc(1.0) == (0.0, 0.0)
    x, v = exc.evaluate(np.arange(5.0))
    assert x.shape == (5,) and not x.any() and not v.any()
    assert exc.max_velocity == 0.0


# ---------------------------------------------------------------------------------------------- measured


def test_rig_against_measured_short_tests(load_benchmark):
    bench = load_benchmark("rig_vs_measured")
    if not bench.DEFAULT_DATA.is_dir():
        pytest.skip("measured data folder not present")
    from mr_env.identification.utfsm import read_utfsm

    tests = [t for t in read_utfsm(bench.DEFAULT_DATA) if t.name.startswith("2mm5Hz")]  # the 5 shortest
    res = bench.compare(tests, bench.rig_forces(tests))
    nrmse = [r["nrmse"] for r in res["tests"]]
    assert len(nrmse) == 5
    assert max(nrmse) < 0.22  # full benchmark: 0.12-0.20 for these, 0.12 mean over all 30 (RIG.md: 0.12)
    assert res["overall_nrmse"] == pytest.approx(np.mean(nrmse))
