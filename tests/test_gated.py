"""The current-gated hysteretic RNN (mr_env.plants.gated), its inverse and its least-squares identification."""

import json

import numpy as np
import pytest

from mr_env.identification.gated_fit import DEFAULT_SCALES, default_bank, fit_gated, fit_inverse, inverse_errors
from mr_env.identification.generate import generate_dataset
from mr_env.plants import HammersteinPlant
from mr_env.plants.gated import GatedModel
from mr_env.plants.gated_inverse import GatedInverse
from mr_env.plants.hysteresis import hysteresis_step
from mr_env.plants.linear_block import LinearBlock
from mr_env.plants.model_file import load_model
from mr_env.signals.excitation import SineExcitation

TS = 1e-4


def small_model(seed: int = 0, current_range=(0.0, 2.0)) -> GatedModel:
    k, b = default_bank((2000.0, 8000.0), (0.005, 0.012))
    P = np.random.default_rng(seed).normal(0.0, 0.5, (3, 2 * k.size + 2))
    linear = {"gain": 579800.0, "a0": 579900.0, "a1": 671.5}
    return GatedModel(k, b, P, 190.0, TS, DEFAULT_SCALES, current_range, linear)


def motion(v_max: float = 0.262, steps: int = 3000):
    return SineExcitation.paper_preset(v_max).evaluate(np.arange(steps + 1) * TS)


# ---- the hysteresis units ------------------------------------------------------------------------------------
def test_units_stay_inside_and_relax_at_rest():
    k, b = default_bank()
    rng = np.random.default_rng(0)
    z = np.zeros((4, k.size))
    for _ in range(2000):  # violent random velocities up to 5 m/s
        z = hysteresis_step(z, rng.uniform(-5, 5, (4, 1)), k, b, TS)
        assert np.all(np.abs(z) < 1.0)
    # then at rest: every unit relaxes towards 0 at its own rate κ β (the slowest, 4.5 1/s, in ~1 s)
    for _ in range(15000):
        prev = np.abs(z)
        z = hysteresis_step(z, np.zeros((4, 1)), k, b, TS)
        assert np.all(np.abs(z) <= prev)
    assert np.abs(z).max() < 1e-2


def test_units_are_odd_in_the_motion():
    k, b = default_bank()
    _, v = motion()
    zp = zm = np.zeros((1, k.size))
    for vk in v:
        zp = hysteresis_step(zp, np.array([[vk]]), k, b, TS)
        zm = hysteresis_step(zm, np.array([[-vk]]), k, b, TS)
    np.testing.assert_allclose(zm, -zp, atol=1e-12)


def test_unit_shows_hysteresis():
    """Over a cycle, z at mid-stroke differs between the outward and the return stroke."""
    k, b = np.array([8000.0]), np.array([0.012])
    x, v = motion(0.131, 20000)
    z, zs = np.zeros((1, 1)), []
    for vk in v[1:]:
        z = hysteresis_step(z, np.array([[vk]]), k, b, TS)
        zs.append(z[0, 0])
    zs = np.array(zs)
    mid = np.abs(x[1:]) < 1e-4
    assert zs[mid & (v[1:] > 0)][-1] > 0.9 and zs[mid & (v[1:] < 0)][-1] < -0.9


# ---- stepping vs offline --------------------------------------------------------------------------------------
def test_stepper_matches_the_offline_data_convention():
    model = small_model()
    x, v = motion()
    rng = np.random.default_rng(1)
    cur = np.repeat(rng.uniform(0, 2, 31), 100)[:3001]
    offline = model.nonlinear_force(cur, x, v)  # w_k from u_k (currents before t_k) and x_k, v_k
    st = model.stepper(1)
    st.reset()
    st.set_state(np.r_[np.zeros(model.n_hidden), cur[0]][None])  # a test settled at its first current
    stepped = []
    for k in range(3000):
        st.inputs[0] = (cur[k], x[k + 1], v[k + 1])
        stepped.append(float(st.step()[0]))
    np.testing.assert_allclose(stepped, offline[1:], rtol=1e-10, atol=1e-8)


def test_stepper_rows_are_bitwise_equal_across_batch_sizes():
    model = small_model()
    rng = np.random.default_rng(2)
    steps = 400
    inputs = np.stack([rng.uniform(0, 2, (steps, 64)), rng.uniform(-0.03, 0.03, (steps, 64)),
                       rng.uniform(-0.5, 0.5, (steps, 64))], axis=-1)  # fmt: skip
    full = model.stepper(64).simulate(inputs)
    for n in (1, 2, 5):
        np.testing.assert_array_equal(model.stepper(n).simulate(inputs[:, :n]), full[:, :n])
        np.testing.assert_array_equal(model.stepper(n).simulate(inputs[:, -n:]), full[:, -n:])


def test_state_round_trip_and_band():
    model = small_model()
    x, v = motion()
    st = model.stepper(2)
    for k in range(500):
        st.inputs[:] = [(0.5, x[k + 1], v[k + 1]), (1.5, x[k + 1], v[k + 1])]
        st.step()
    state = np.empty((2, model.state_dim))
    st.get_state(state)
    other = model.stepper(2)
    other.set_state(state)
    st.inputs[:] = other.inputs[:] = [(1.0, x[501], v[501])] * 2
    np.testing.assert_array_equal(st.step(), other.step())
    lo, hi = st.band(2.0)
    # the band is the output at u = 0 and u = 2 A for the same memory, and the static inverse inverts it
    coef = st.basis_coefficients
    c = 2.0 / model.scales["current"]
    np.testing.assert_allclose(hi, coef[:, 0] + c * coef[:, 1] + c * c * coef[:, 2])
    np.testing.assert_allclose(lo, st.w_zero)
    np.testing.assert_allclose(st.current_for(hi, 2.0), 2.0)
    np.testing.assert_allclose(st.current_for(lo, 2.0), 0.0, atol=1e-12)
    u = st.current_for(0.5 * (lo + hi), 2.0)
    assert np.all((u >= 0) & (u <= 2.0))
    w_u = coef[:, 0] + (u / 2) * coef[:, 1] + (u / 2) ** 2 * coef[:, 2]
    assert np.all(np.abs(w_u - 0.5 * (lo + hi)) <= np.abs(hi - lo) / 2 + 1e-9)


def test_at_rest_the_output_is_exactly_zero_at_every_current():
    model = small_model()
    for current in (0.0, 0.7, 2.0):
        w = model.simulate(np.tile([current, 0.0, 0.0], (200, 1)))
        assert np.all(w == 0.0)


# ---- files ----------------------------------------------------------------------------------------------------
def test_save_load_round_trip(tmp_path):
    model = small_model()
    path = model.save(tmp_path / "g.json")
    loaded = load_model(path, ts=TS)
    assert isinstance(loaded, GatedModel) and loaded.current_range == (0.0, 2.0)
    np.testing.assert_array_equal(loaded.P, model.P)
    inv = GatedInverse(model, 80.0)
    loaded_inv = load_model(inv.save(tmp_path / "i.json"), ts=TS)
    assert isinstance(loaded_inv, GatedInverse) and loaded_inv.hold_force == 80.0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.pop("kappa"), "lacks the field 'kappa'"),
        (lambda d: d.__setitem__("P", [[1.0, 2.0]]), "shapes"),
        (lambda d: d["P"][0].__setitem__(0, float("nan")), "NaN"),
        (lambda d: d.__setitem__("format_version", 99), "format_version 99"),
        (lambda d: d.__setitem__("eta", -1.0), "coil-lag rate"),
        (lambda d: d.__setitem__("kappa", [-1.0] * len(d["kappa"])), "kappa > 0"),
        (lambda d: d.__setitem__("current_range", [1.0, 0.5]), "current_range"),
    ],
)
def test_corrupt_files_are_refused_with_a_clear_error(tmp_path, edit, message):
    d = small_model().to_dict()
    edit(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=message) as info:
        load_model(path)
    assert "bad.json" in str(info.value)


def test_wrong_sample_time_is_refused(tmp_path):
    path = small_model().save(tmp_path / "g.json")
    with pytest.raises(ValueError, match="sample time"):
        load_model(path, ts=1e-3)


def test_model_whose_range_does_not_cover_current_max_is_refused(tmp_path):
    path = small_model(current_range=(0.0, 1.0)).save(tmp_path / "one_amp.json")
    HammersteinPlant(TS, model=str(path), current_max=1.0)
    with pytest.raises(ValueError, match=r"0-1 A.*0-2 A") as info:
        HammersteinPlant(TS, model=str(path), current_max=2.0)
    assert "one_amp.json" in str(info.value)


# ---- identification -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rig_tests():
    return generate_dataset(
        cycles=1, varying_duration=0.6, velocities=(0.131, 0.262), currents=(0.0, 0.5, 1.0), high_currents=(2.0,),
        controller_kinds=("switch100", "levels"), controller_motions=("sine0.131", "rest"), controller_duration=0.4,
        seed=3,
    )  # fmt: skip


def test_fit_recovers_the_rig_and_the_inverse_round_trips(rig_tests):
    train = [t for j, t in enumerate(rig_tests) if j % 4]
    val = [t for j, t in enumerate(rig_tests) if not j % 4]
    model, rec = fit_gated(train, val, kappa=(3000.0, 8000.0, 16000.0), beta=(0.006, 0.012), eta_grid=(150.0, 190.0),
                           progress=False)  # fmt: skip
    assert rec["eta"] in (150.0, 190.0) and len(rec["scan"]) == 2
    # a fit far better than the force scale (~1-3 kN) on tests it has not seen
    assert rec["val_rmse"] < 60.0, rec
    lb = LinearBlock(TS)
    for t in val:
        e = lb.simulate(model.nonlinear_force(t.current, t.x, t.v)) - t.force
        rmse = np.sqrt(np.mean(e[t.t > 0.05] ** 2))
        # constant current: the fit; switching currents (up to 2 A, forces ~3 kN): the memory does not
        # follow the rig's current-dependent knee (documented in mr_env/models/README.md)
        assert rmse < (60.0 if np.ptp(t.current) == 0 else 200.0), (t.name, rmse)
    const = [t for t in train if np.ptp(t.current) == 0]
    inverse, irec = fit_inverse(model, const, hold_grid=(50.0, 200.0), progress=False)
    errs = inverse_errors(inverse, const)
    assert np.sqrt(np.mean([e[0] ** 2 for e in errs])) < 0.15, irec


def test_env_refuses_a_model_whose_range_does_not_cover_current_max():
    """Through gym.make: the paper's Elman network was identified on 0-1 A."""
    import gymnasium as gym

    import mr_env  # noqa: F401

    with pytest.raises(ValueError, match=r"forward-elman\.json.*0-1 A.*0-2 A"):
        gym.make("MRDamperForceTracking-v0", current_max=2.0, plant_kwargs={"model": "forward-elman"})
    assert gym.make("MRDamperForceTracking-v0", current_max=2.0).unwrapped.current_max == 2.0


def test_inverse_state_round_trip_and_reset_rows():
    """The controllers keep the inverse's state in their SB3 state array: get/set_state must carry it."""
    inv = GatedInverse(small_model(), 100.0, current_max=2.0)
    x, v = motion(0.262, 600)
    rng = np.random.default_rng(4)
    f = rng.uniform(-1500, 1500, (600, 3))
    inputs = np.stack([f, np.tile(x[1:, None], 3), np.tile(v[1:, None], 3)], axis=-1)
    st = inv.stepper(3)
    for k in range(300):
        st.inputs[...] = inputs[k]
        st.step()
    state = np.empty((3, inv.state_dim))
    st.get_state(state)
    rest = []
    for k in range(300, 600):
        st.inputs[...] = inputs[k]
        rest.append(st.step().copy())
    other = inv.stepper(3)
    other.set_state(state)
    again = []
    for k in range(300, 600):
        other.inputs[...] = inputs[k]
        again.append(other.step().copy())
    np.testing.assert_array_equal(np.array(again), np.array(rest))
    assert np.all((np.array(rest) >= 0) & (np.array(rest) <= 2.0))
    other.reset(np.array([1]))
    after = np.empty_like(state)
    other.get_state(after)
    assert np.all(after[1] == 0.0) and np.any(after[0] != 0.0)


def test_scalar_step_matches_the_numpy_stepper():
    """The single-observation fast path (floats) follows the NumPy stepper to rounding, under switching
    currents and reversing motion, and its static inverse picks the same current."""
    from mr_env.plants.gated import _solve_current
    from mr_env.plants.gated_scalar import ScalarGatedStep, solve_current_scalar

    model = load_model("forward")
    st, sc = model.stepper(1), ScalarGatedStep(model)
    z, u = [0.0] * model.n_hidden, 0.0
    rng = np.random.default_rng(1)
    for k in range(2000):
        i = float(rng.integers(0, 2)) if k % 7 == 0 else float(rng.uniform(0.0, 1.0))
        x, v = 0.01 * np.sin(k / 150), 0.15 * np.cos(k / 150)
        st.inputs[0] = (i, x, v)
        w = st.step()[0]
        z, u, coef = sc.step(z, u, i, x, v)
        np.testing.assert_allclose(coef, st.basis_coefficients[0], rtol=1e-12, atol=1e-9)
        c = u * sc.inv_is
        assert coef[0] + c * (coef[1] + c * coef[2]) == pytest.approx(w, rel=1e-12, abs=1e-9)
        target = float(rng.uniform(-2000.0, 2000.0))
        a = st.basis_coefficients[0]
        assert solve_current_scalar(*a, target, sc.inv_is, 1.0) == pytest.approx(
            _solve_current(a[:, None], np.array([target]), sc.inv_is, 1.0)[0], abs=1e-12
        )
    state = np.zeros((1, model.state_dim))
    st.get_state(state)
    np.testing.assert_allclose(state[0], [*z, u], rtol=0, atol=1e-12)
