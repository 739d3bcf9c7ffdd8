"""The compiled plant kernels (mr_env.plants.kernels): bitwise the NumPy code they replaced (tests/plant_oracle.py)."""

import numpy as np
import pytest
from plant_oracle import forced_from_memory as oracle_forced
from plant_oracle import hysteresis_step as oracle_step

from mr_env.plants import HammersteinPlant
from mr_env.plants.hysteresis import _Z_LIMIT, HysteresisWork, hysteresis_step

TS = 1e-4


@pytest.fixture(scope="module")
def plant():
    return HammersteinPlant(TS)


def hard_states(rng, n, H):
    """Random states with the edge cases mixed in: 0, ±the limit, tiny values (the branches' boundaries)."""
    z = rng.uniform(-1, 1, (n, H))
    special = np.array([0.0, -0.0, _Z_LIMIT, -_Z_LIMIT, 1e-300, -1e-300, 0.5, -0.5])
    pick = rng.random((n, H)) < 0.3
    z[pick] = rng.choice(special, pick.sum())
    return z


def test_hysteresis_step_is_the_numpy_step_bitwise(plant):
    model = plant.model
    k, b, H = model.kappa, model.beta, model.n_hidden
    rng = np.random.default_rng(0)
    for n in (1, 7, 256):
        work = HysteresisWork((n, H), k, b, TS)
        for _ in range(50):
            z = hard_states(rng, n, H)
            v = rng.choice([0.0, 1e-9, 0.05, -0.3, 5.0, -5.0], (n, 1)) * rng.uniform(0.5, 1.5, (n, 1))
            np.testing.assert_array_equal(hysteresis_step(z, v, k, b, TS, work=work), oracle_step(z, v, k, b, TS))


def test_hysteresis_step_runs_on_views_and_flat_velocities(plant):
    """The stepper passes halves of one [z_new | z_old] buffer (non-contiguous views); ``v`` may be (n,)."""
    model = plant.model
    k, b, H = model.kappa, model.beta, model.n_hidden
    rng = np.random.default_rng(1)
    zz = np.zeros((5, 2 * H))
    zz[:, H:] = hard_states(rng, 5, H)
    v = rng.normal(0, 0.3, 5)
    expected = oracle_step(zz[:, H:].copy(), v[:, None], k, b, TS)
    out = hysteresis_step(zz[:, H:], v, k, b, TS, out=zz[:, :H])
    assert out.base is zz.base or out.base is zz
    np.testing.assert_array_equal(zz[:, :H], expected)
    # in place (out is z): each value is read before it is written
    z = hard_states(rng, 5, H)
    expected = oracle_step(z.copy(), v[:, None], k, b, TS)
    np.testing.assert_array_equal(hysteresis_step(z, v, k, b, TS, out=z), expected)
    # a trajectory: 3000 samples of random motion
    z1 = z2 = np.zeros((3, H))
    for vk in rng.normal(0, 0.4, (3000, 3, 1)):
        z1, z2 = hysteresis_step(z1, vk, k, b, TS), oracle_step(z2, vk, k, b, TS)
    np.testing.assert_array_equal(z1, z2)


@pytest.mark.parametrize("current", [0.0, 2.0, "array"])
@pytest.mark.parametrize("scaled", [False, True])
def test_forced_from_memory_is_the_lfilter_version_bitwise(plant, current, scaled):
    """Constant and filtered currents, with and without the plant variation's scales, from rest and a window at
    a time with the states carried: bitwise the NumPy/SciPy version's forces and states."""
    rng = np.random.default_rng(2)
    T, m = 700, 6
    x = np.cumsum(rng.normal(0, 2e-4, (T, m)), axis=0)
    v = np.gradient(x, TS, axis=0)
    coef = plant.memory(x, v)
    delta = rng.normal(0, 20, (T, m))
    cur = rng.uniform(0, 2, (T, m)) if current == "array" else current
    scales = rng.uniform(0.8, 1.2, (m, 2)) if scaled else None
    np.testing.assert_array_equal(
        plant.forced_from_memory(coef, cur, delta, scales), oracle_forced(plant, coef, cur, delta, scales)
    )
    # windows of 250 samples, states carried (the episode's use)
    lag_k, lag_o = np.zeros((1, m)), np.zeros((1, m))
    block_k, block_o = np.zeros((2, m)), np.zeros((2, m))
    for a in range(0, T, 250):
        sl = slice(a, a + 250)
        c = cur[sl] if current == "array" else cur
        got = plant.forced_from_memory(coef[sl], c, delta[sl], scales, a, lag_k, block_k)
        want = oracle_forced(plant, coef[sl], c, delta[sl], scales, a, lag_o, block_o)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(block_k, block_o)
        np.testing.assert_array_equal(lag_k, lag_o)


def test_forced_from_memory_broadcasts_one_memory_over_rows(plant):
    """A memory of one column (the rows share the motion) serves m columns of δ and scales, as before."""
    rng = np.random.default_rng(3)
    T, m = 400, 4
    x = 0.01 * np.sin(np.linspace(0, 20, T))[:, None]
    coef = plant.memory(x, np.gradient(x, TS, axis=0))
    delta, scales = rng.normal(0, 10, (T, m)), rng.uniform(0.9, 1.1, (m, 2))
    got = plant.forced_from_memory(coef, 2.0, delta, scales)
    assert got.shape == (T, m)
    np.testing.assert_array_equal(got, oracle_forced(plant, coef, 2.0, delta, scales))
    with pytest.raises(ValueError, match="broadcast"):
        plant.forced_from_memory(coef, 2.0, delta[:, :3], scales)
