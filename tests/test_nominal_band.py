"""The opt-in band entries (``band_observation="nominal"``): the nominal identified model's band, never the plant's.

- On the Hammerstein plant with δ = 0 and no variation the nominal model *is* the plant: the entries equal the band
  ``info`` reports (to float32); with the paper's δ they do not (the band of the plant stepped carries δ).
- The single and the vector env give the same entries; the band is the observation's last two entries.
- Bad arguments (an unknown option, a model without the option, a plant with no nominal model) are clear errors.
"""

import gymnasium as gym
import numpy as np
import pytest

import mr_env
from mr_env.nominal_band import NominalBand, check_band_observation
from mr_env.plants import LinearPlant

DURATION = 0.05
FORCE_SCALE = 3000.0


def _band_run(env, steps, seed=2):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    nominal, true = [obs[-2:] * FORCE_SCALE], [(info["band_low"], info["band_high"])]
    for _ in range(steps):
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
        nominal.append(obs[-2:] * FORCE_SCALE)
        true.append((info["band_low"], info["band_high"]))
    return np.array(nominal), np.array(true)


@pytest.mark.parametrize("excitation", ["sine", "road"])
def test_nominal_band_is_the_plants_band_where_the_model_is_the_plant(excitation):
    env = gym.make(mr_env.ENV_ID, band_observation="nominal", disturbance="none", excitation=excitation,
                   duration=DURATION)  # fmt: skip
    assert env.observation_space.shape == (10,)
    nominal, true = _band_run(env, 500)
    assert np.all(nominal[:, 0] <= nominal[:, 1])
    assert np.ptp(true[:, 1]) > 100.0  # a band that moves, not a constant
    np.testing.assert_allclose(nominal, true, rtol=2e-7, atol=1e-3)  # float32 rounding of ±3000 N entries


def test_nominal_band_does_not_carry_the_disturbance():
    env = gym.make(mr_env.ENV_ID, band_observation="nominal", disturbance="paper", duration=DURATION)
    nominal, true = _band_run(env, 500)
    assert np.abs(nominal - true).max() > 10.0  # the plant's band has δ in it; the model's does not


def test_band_follows_the_preview_and_matches_the_vector_env():
    kw = {"band_observation": "nominal", "preview": 3, "excitation": "road", "duration": DURATION}
    env, venv = gym.make(mr_env.ENV_ID, **kw), gym.make_vec(mr_env.ENV_ID, num_envs=2, **kw)
    assert env.observation_space.shape == (8 + 9 + 2,) and venv.single_observation_space.shape == (19,)
    plain = gym.make(mr_env.ENV_ID, **{**kw, "band_observation": None})
    (o, _), (ov, _), (op, _) = env.reset(seed=4), venv.reset(seed=4), plain.reset(seed=4)
    for k in range(300):
        a = np.array([np.sin(k / 30.0)], np.float32)
        np.testing.assert_array_equal(ov[0], o)
        np.testing.assert_array_equal(o[:-2], op)  # the band is appended: every other entry as without it
        (o, *_), (ov, *_), (op, *_) = env.step(a), venv.step(np.tile(a, (2, 1))), plain.step(a)


def test_vector_autoreset_starts_the_band_at_rest():
    venv = gym.make_vec(mr_env.ENV_ID, num_envs=2, band_observation="nominal", duration=0.002)
    venv.reset(seed=0)
    for _ in range(20):
        obs, *_ = venv.step(np.ones((2, 1), np.float32))
    obs, *_ = venv.step(np.ones((2, 1), np.float32))  # the autoreset step: the rows' first observation
    np.testing.assert_array_equal(obs[:, -2:], 0.0)


def test_rig_uses_the_shipped_identified_model_and_a_user_model_can_be_named():
    assert check_band_observation("nominal", None, "rig", {}) == "forward"
    assert check_band_observation("nominal", None, "hammerstein", {"model": "m.json"}) == "m.json"
    assert check_band_observation("nominal", "mine.json", LinearPlant(1e-4), {}) == "mine.json"
    band = NominalBand("forward", 1e-4, 3, 1.0)
    band.reset(np.arange(3))
    low, high = band.step(np.zeros(3), np.full(3, 0.1), np.full(3, 1e-5), np.full(3, 0.1))
    assert low.shape == high.shape == (3,) and np.all(low <= high)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"band_observation": "true"}, "band_observation must be one of"),
        ({"band_observation": "nominal", "plant": "linear"}, "needs a nominal model"),
        ({"band_model": "forward"}, "without that option it is unused"),
        ({"band_observation": "nominal", "plant": LinearPlant(1e-4)}, "needs a nominal model"),
        ({"band_observation": "nominal", "plant": LinearPlant(1e-4), "band_model": "forward"}, "current-driven"),
        ({"band_observation": "nominal", "band_model": 3}, "band_model must be"),
    ],
)
def test_bad_band_arguments_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(mr_env.ENV_ID, **kwargs)


def test_a_missing_band_model_file_is_a_clear_error(tmp_path):
    with pytest.raises((ValueError, FileNotFoundError), match="nope"):
        gym.make(mr_env.ENV_ID, band_observation="nominal", band_model=str(tmp_path / "nope.json"))
