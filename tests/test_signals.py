"""References and disturbances: analytic derivatives against finite differences, seeding, bad input."""

import numpy as np
import pytest

from mr_env.signals import DISTURBANCES, REFERENCES, make_disturbance, make_reference, register_reference
from mr_env.signals.base import CallableSignal
from mr_env.signals.disturbances import PAPER_DISTURBANCE_AMPLITUDE
from mr_env.signals.shapes import Sine

T = np.arange(0.0, 1.0, 1e-5)


def _fd_check(sig, t=T, rtol=2e-3):
    y, dy, ddy = sig.evaluate(t)
    fd = np.gradient(y, t)
    fdd = np.gradient(dy, t)
    # away from corners/jumps of piecewise signals: compare where the derivative is smooth
    smooth = np.ones_like(t, dtype=bool)
    # corners (jumps in y') and steps (jumps in y) are excluded from the comparison
    jumps = (np.abs(np.diff(dy)) > 1e-6 * (np.abs(dy).max() + 1)) | (
        np.abs(np.diff(y)) > 10 * np.diff(t) * (np.abs(dy).max() + 1)
    )
    for i in np.flatnonzero(jumps):
        smooth[max(i - 2, 0) : i + 3] = False
    smooth[:2] = smooth[-2:] = False
    scale1 = max(np.abs(dy).max(), 1.0)
    scale2 = np.abs(ddy).max() + 1e-9
    assert np.max(np.abs(fd - dy)[smooth]) <= rtol * scale1
    if scale2 > 1e-6:
        smooth2 = smooth.copy()
        ddjumps = np.abs(np.diff(ddy)) > 0.05 * scale2
        for i in np.flatnonzero(ddjumps):
            smooth2[max(i - 2, 0) : i + 3] = False
        assert np.max(np.abs(fdd - ddy)[smooth2]) <= rtol * scale2


@pytest.mark.parametrize(
    "name", ["sine", "composite", "triangle", "step", "multisine", "random_multisine", "random_steps"]
)
def test_reference_derivatives_match_finite_differences(name):
    ref = make_reference(name)
    ref.reset(np.random.default_rng(3))
    _fd_check(ref)


def test_paper_signal_values():
    y, dy, _ = make_reference("sine").evaluate(np.array([1 / 32]))
    assert y[0] == pytest.approx(2500.0)  # quarter period of 8 Hz
    y, _, _ = make_reference("composite").evaluate(np.array([0.0]))
    assert y[0] == pytest.approx(1000 - 1500 * np.sin(-1.0))
    y, dy, _ = make_reference("triangle").evaluate(np.array([0.0, 0.125, 0.25, 0.375]))
    np.testing.assert_allclose(y, [0.0, 1000.0, 0.0, -1000.0], atol=1e-9)
    # at corners the slope is the coming interval's (right derivative)
    np.testing.assert_allclose(dy, [8000.0, -8000.0, -8000.0, 8000.0])
    y, _, _ = make_reference("step", start_time=0.1).evaluate(np.array([0.05, 0.1]))
    np.testing.assert_allclose(y, [0.0, 1000.0])


def test_paper_disturbance_is_eq22():
    d = make_disturbance("paper")
    t = np.linspace(0, 1, 101)
    np.testing.assert_allclose(d.evaluate(t)[0], -PAPER_DISTURBANCE_AMPLITUDE * np.cos(4 * np.pi * t), atol=1e-9)
    assert PAPER_DISTURBANCE_AMPLITUDE == pytest.approx(79.577, abs=1e-3)
    np.testing.assert_allclose(make_disturbance(None).evaluate(t)[0], 0.0)


@pytest.mark.parametrize("name", ["random_multisine", "random_steps"])
def test_random_signals_are_seeded_and_bounded(name):
    a, b = make_reference(name), make_reference(name)
    a.reset(np.random.default_rng(7))
    b.reset(np.random.default_rng(7))
    np.testing.assert_array_equal(a.evaluate(T)[0], b.evaluate(T)[0])
    b.reset(np.random.default_rng(8))
    assert not np.array_equal(a.evaluate(T)[0], b.evaluate(T)[0])
    bound = 2000.0
    assert np.abs(a.evaluate(T)[0]).max() <= bound + 1e-9


@pytest.mark.parametrize("name", ["random_multisine", "random_steps"])
def test_random_disturbances_bounded(name):
    d = make_disturbance(name)
    for seed in range(5):
        d.reset(np.random.default_rng(seed))
        assert np.abs(d.evaluate(T)[0]).max() <= 150.0 + 1e-9


def test_user_instance_function_and_registry():
    user = Sine(amplitude=10.0, frequency=1.0)
    assert make_reference(user) is user
    f = make_reference(lambda t: 5.0 * t)
    assert isinstance(f, CallableSignal)
    np.testing.assert_allclose(f.evaluate(np.array([0.0, 2.0]))[0], [0.0, 10.0])
    scalar_only = make_disturbance(lambda t: float(t > 0.5))  # not vectorised: falls back per sample
    np.testing.assert_allclose(scalar_only.evaluate(np.array([0.0, 1.0]))[0], [0.0, 1.0])
    register_reference("my_sine", lambda **kw: Sine(amplitude=1.0, **kw))
    assert "my_sine" in REFERENCES.names()
    assert make_reference("my_sine", frequency=3.0).frequency == 3.0


def test_bad_signal_input_raises_clearly():
    with pytest.raises(ValueError, match="unknown reference 'nope'; accepted names: .*sine"):
        make_reference("nope")
    with pytest.raises(ValueError, match="unknown disturbance 'x'; accepted names: .*paper"):
        make_disturbance("x")
    with pytest.raises(ValueError, match="frequency"):
        make_reference("sine", frequency=0.0)
    with pytest.raises(ValueError, match="amplitude"):
        make_reference("sine", amplitude=float("nan"))
    with pytest.raises(ValueError, match="start_time"):
        make_reference("step", start_time=-1.0)
    with pytest.raises(TypeError, match="reference must be one of"):
        make_reference(42)
    with pytest.raises(ValueError, match="kwargs"):
        make_reference(Sine(), amplitude=1.0)
    with pytest.raises(ValueError, match="NaN or inf"):
        make_reference(lambda t: np.full_like(t, np.nan)).evaluate(T[:3])
    with pytest.raises(ValueError, match="level_range"):
        make_reference("random_steps", level_range=(1.0, -1.0))
    assert "none" in DISTURBANCES.names()
