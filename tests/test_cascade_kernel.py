"""The cascade's compiled single-observation step (controllers.kernels.cascade_one): bitwise the plain-float path it
replaced (tests/cascade_oracle.py) over whole episodes, with the same errors."""

import sys

import gymnasium as gym
import numpy as np
import pytest
from cascade_oracle import predict_one

import mr_env
from controllers.cascade import CascadePolicy
from controllers.kernels import CASCADE_CONSTS, cascade_constants

# Python 3.12's sum() of floats compensates: the oracle's three sums then round another way
bitwise = sys.version_info < (3, 12)


@pytest.mark.parametrize(
    "kwargs, gains",
    [
        ({}, {}),
        ({"plant": "rig", "reference": "reachable", "excitation": "road"}, {}),
        ({"disturbance": "random_multisine", "plant_variation": "random"}, {"switching": "sign"}),
    ],
)
def test_the_kernel_is_the_float_path_over_an_episode(kwargs, gains):
    env = gym.make(mr_env.ENV_ID, duration=0.3, **kwargs)
    policy = CascadePolicy.from_env(env, **gains)
    obs, _ = env.reset(seed=4)
    state_k = state_o = None
    actions = []
    for k in range(env.unwrapped.n_steps):
        start = np.array([k == 0])
        a_k, state_k = policy.predict(obs, state_k, start)
        a_o, state_o = predict_one(policy, obs, state_o, start)
        if bitwise:
            np.testing.assert_array_equal(a_k, a_o)
            np.testing.assert_array_equal(state_k, state_o)
        else:
            np.testing.assert_allclose(state_k, state_o, rtol=1e-12, atol=1e-12)
        assert a_k.dtype == np.float32 and a_k.shape == (1,)
        actions.append(float(a_k[0]))
        obs, *_ = env.step(a_k)
    assert np.ptp(actions) > 0.1  # it did control: the comparison is not of idle commands


def test_episode_start_forms_and_dtypes():
    """episode_start as None, a bool, a (1,) array; a float64 or float32 observation: the oracle's answer."""
    env = gym.make(mr_env.ENV_ID, duration=0.05)
    policy = CascadePolicy.from_env(env)
    obs, _ = env.reset(seed=1)
    a, state = policy.predict(obs)
    b, ref = predict_one(policy, obs, None, None)
    np.testing.assert_array_equal(a, b)
    obs, *_ = env.step(a)
    for start in (None, False, np.array([False]), True, [True]):
        got = policy.predict(obs.astype(np.float64), state.copy(), start)
        want = predict_one(policy, obs, ref.copy(), start)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])


def test_bad_observation_state_and_constants_are_clear_errors():
    env = gym.make(mr_env.ENV_ID, duration=0.05)
    policy = CascadePolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    _, state = policy.predict(obs)
    bad = obs.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="observation contains NaN or inf"):
        policy.predict(bad, state.copy())
    broken = state.copy()
    broken[0, 5] = np.inf
    kept = broken.copy()
    with pytest.raises(ValueError, match="state contains NaN or inf.*episode_start=True"):
        policy.predict(obs, broken, np.array([False]))
    np.testing.assert_array_equal(broken, kept)  # nothing written
    policy.predict(obs, broken, np.array([True]))  # a fresh start ignores the old state
    assert np.isfinite(broken).all()
    diverged = state.copy()
    diverged[0, 3:19] = 1e308  # the memory's coefficients overflow: no finite command
    diverged[0, 19] = 1.0
    with pytest.raises(FloatingPointError, match="non-finite command"):
        policy.predict(obs, diverged, np.array([False]))
    values = dict.fromkeys(CASCADE_CONSTS, 0.0)
    three = [np.ones(3)] * 4
    with pytest.raises(ValueError, match="8 observation scales"):
        cascade_constants(values, np.ones(7), np.eye(3), *three, np.ones(2), np.ones(2), np.ones(12))
    with pytest.raises(ValueError, match="Q of 3 × 2H"):
        cascade_constants(values, np.ones(8), np.eye(3), *three, np.ones(2), np.ones(2), np.ones(10))
    with pytest.raises(KeyError):
        cascade_constants({}, np.ones(8), np.eye(3), *three, np.ones(2), np.ones(2), np.ones(12))
