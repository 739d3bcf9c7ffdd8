"""MRDamperForceTracking-v0 with the current-driven plants: action range, feasible references, reachable
references, excitation, plant variation, rendering, bad input."""

import json
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mr_env
from mr_env.env import MRDamperForceTrackingEnv
from mr_env.plants import VARIATIONS, HammersteinPlant, RigPlant
from mr_env.signals.excitation import SineExcitation

FORCE_SCALE = 3000.0  # N, the default ObservationScales.force


def make(**kw):
    kw.setdefault("duration", 0.05)
    return gym.make(mr_env.ENV_ID, **kw)


def rollout(env, actions, seed=0):
    """Reset with ``seed`` and step through ``actions`` (float64, so a physical current survives exactly);
    returns the observations, the infos (the reset's first) and the rewards."""
    obs, info = env.reset(seed=seed)
    observations, infos, rewards = [obs], [info], []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([a], dtype=float))
        assert not terminated
        observations.append(obs)
        infos.append(info)
        rewards.append(reward)
    assert truncated
    return np.array(observations), infos, np.array(rewards)


def series(infos, key):
    return np.array([info[key] for info in infos])


def constant_rollout(env, action, seed=0):
    return rollout(env, np.full(env.unwrapped.n_steps, action), seed)[1]


# ---- plant and action range ---------------------------------------------------------------------------------
def test_default_plant_is_hammerstein_with_a_current_action():
    env = make()
    u = env.unwrapped
    assert isinstance(u.plant, HammersteinPlant)
    assert (u.action_low, u.action_high, u.current_max, u.action_unit) == (0.0, 1.0, 1.0, "A")
    assert (u.action_to_physical(-1.0), u.action_to_physical(0.0), u.action_to_physical(1.0)) == (0.0, 0.5, 1.0)
    env.reset(seed=0)
    for action, current in ((-1.0, 0.0), (1.0, 1.0), (0.5, 0.75), (1.7, 1.0), (-3.0, 0.0)):
        assert env.step(np.array([action], dtype=np.float32))[-1]["action_physical"] == current


@pytest.mark.parametrize("plant", ["hammerstein", "rig"])
def test_current_max_sets_the_physical_range(plant):
    env = make(plant=plant, current_max=2.0)
    u = env.unwrapped
    assert (u.action_to_physical(-1.0), u.action_to_physical(1.0), u.current_max) == (0.0, 2.0, 2.0)
    env.reset(seed=0)
    assert env.step(np.ones(1, dtype=np.float32))[-1]["action_physical"] == 2.0


@pytest.mark.parametrize("plant", ["hammerstein", "rig"])
@pytest.mark.parametrize("bad", [3, 0, -0.5, float("nan")])
def test_current_max_out_of_range_raises(plant, bad):
    with pytest.raises(ValueError, match=r"\(0, 2\]"):
        make(plant=plant, current_max=bad)


def test_current_max_with_the_linear_plant_raises():
    with pytest.raises(ValueError, match="current_max"):
        make(plant="linear", current_max=1.0)


def test_rig_plant_runs():
    env = make(plant="rig")
    assert isinstance(env.unwrapped.plant, RigPlant) and env.unwrapped.action_unit == "A"
    infos = constant_rollout(env, 1.0)
    force = series(infos, "force")
    assert np.all(np.isfinite(force)) and np.abs(force).max() > 100.0


@pytest.mark.parametrize("plant", ["hammerstein", "rig", "linear"])
def test_gymnasium_env_checker(plant):
    check_env(make(plant=plant).unwrapped)


# ---- determinism --------------------------------------------------------------------------------------------
def test_same_seed_same_trajectory_different_seed_differs():
    kw = dict(reference="random_steps", excitation="road", plant_variation="random", force_noise_std=5.0)
    actions = np.random.default_rng(0).uniform(-1, 1, 500)
    runs = [rollout(make(**kw), actions, seed) for seed in (3, 3, 4)]
    (obs_a, infos_a, rew_a), (obs_b, infos_b, rew_b), (obs_c, infos_c, _) = runs
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    assert infos_a == infos_b
    assert not np.array_equal(obs_a, obs_c)
    # every random component is redrawn: reference, excitation, plant variation, load-cell noise
    for key in ("reference_raw", "x", "force"):
        assert not np.array_equal(series(infos_a, key), series(infos_c, key)), key
    assert infos_a[0]["plant_scales"] != infos_c[0]["plant_scales"]
    noise_a = series(infos_a, "force_measured") - series(infos_a, "force")
    noise_c = series(infos_c, "force_measured") - series(infos_c, "force")
    assert 2.0 < noise_a.std() < 10.0 and not np.allclose(noise_a, noise_c)


# ---- feasible references ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_sine_episode():
    """Half a second of the default task (2.5 kN 8 Hz sine, 0.131 m/s excitation) under random currents."""
    env = make(duration=0.5)
    actions = np.random.default_rng(1).uniform(-1, 1, env.unwrapped.n_steps)
    return rollout(env, actions)


def test_feasible_reference_lies_in_the_band(paper_sine_episode):
    _, infos, _ = paper_sine_episode
    ref, raw = series(infos, "reference"), series(infos, "reference_raw")
    lo, hi = series(infos, "band_low"), series(infos, "band_high")
    assert np.all(np.isfinite(lo)) and np.all(lo <= hi)
    assert np.all((lo <= ref) & (ref <= hi))
    outside = (raw < lo) | (raw > hi)
    assert outside.any() and not outside.all()
    np.testing.assert_array_equal(ref[~outside], raw[~outside])
    np.testing.assert_array_equal(ref[outside], np.clip(raw, lo, hi)[outside])
    # infeasible_fraction is the fraction of the episode's samples (t_0 ... t_T) with the raw reference outside
    measured = outside.mean()
    print(f"paper sine (2.5 kN, 8 Hz) on 0.131 m/s: infeasible fraction {measured:.4f}")
    assert series(infos, "infeasible_fraction") == pytest.approx(np.full(len(infos), measured), abs=1e-12)
    assert 0.5 < measured < 1.0  # 2.5 kN is well beyond the ~1.5 kN the damper gives at 1 A


def test_reward_and_error_use_the_feasible_reference(paper_sine_episode):
    _, infos, rewards = paper_sine_episode
    ref, force = series(infos, "reference")[1:], series(infos, "force")[1:]
    np.testing.assert_allclose(rewards, -(((ref - force) / FORCE_SCALE) ** 2), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(series(infos, "error")[1:], ref - force, rtol=1e-12, atol=1e-9)
    raw = series(infos, "reference_raw")[1:]
    assert not np.allclose(rewards, -(((raw - force) / FORCE_SCALE) ** 2))


@pytest.mark.parametrize(
    ("plant", "variation", "duration"),
    [("hammerstein", None, 0.5), ("hammerstein", "temperature", 0.2), ("rig", "temperature", 0.1)],
)
def test_band_edges_are_the_responses_at_zero_and_full_current(plant, variation, duration):
    kw = dict(plant=plant, plant_variation=variation, duration=duration, current_max=1.5)
    low = constant_rollout(make(**kw), -1.0, seed=2)
    high = constant_rollout(make(**kw), 1.0, seed=2)
    f0, f1 = series(low, "force"), series(high, "force")
    edges = series(low, "band_low"), series(low, "band_high")
    np.testing.assert_array_equal(edges[0], series(high, "band_low"))
    np.testing.assert_allclose(np.minimum(f0, f1), edges[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.maximum(f0, f1), edges[1], rtol=0, atol=1e-6)
    assert (edges[1] - edges[0]).max() > 300.0


def test_unprojected_reference_is_the_raw_one(paper_sine_episode):
    infos = constant_rollout(make(duration=0.5, feasible_reference=False), 0.0)
    np.testing.assert_array_equal(series(infos, "reference"), series(infos, "reference_raw"))
    np.testing.assert_array_equal(series(infos, "reference_raw"), series(paper_sine_episode[1], "reference_raw"))
    # the band and its infeasible fraction are still reported
    assert infos[-1]["infeasible_fraction"] == paper_sine_episode[1][-1]["infeasible_fraction"]
    assert np.all(np.isfinite(series(infos, "band_low")))


def test_linear_plant_has_no_band():
    infos = constant_rollout(make(plant="linear"), 0.3)
    assert np.all(series(infos, "band_low") == -np.inf) and np.all(series(infos, "band_high") == np.inf)
    np.testing.assert_array_equal(series(infos, "reference"), series(infos, "reference_raw"))
    assert infos[-1]["infeasible_fraction"] == 0.0


# ---- reachable references -----------------------------------------------------------------------------------
@pytest.mark.parametrize("current_max", [1.0, 2.0])
def test_reachable_reference_is_the_response_to_the_hidden_current(current_max):
    env = make(reference="reachable", duration=0.5, current_max=current_max)
    env.reset(seed=0)
    hidden = env.unwrapped.episode.hidden_current[0].copy()
    assert hidden.shape == (env.unwrapped.n_steps,)
    assert hidden.min() >= 0.0 and hidden.max() <= current_max and np.ptp(hidden) > 0.1 * current_max
    _, infos, rewards = rollout(env, 2.0 * hidden / current_max - 1.0, seed=0)
    np.testing.assert_array_equal(series(infos[1:], "action_physical"), hidden)
    ref, force = series(infos, "reference"), series(infos, "force")
    np.testing.assert_allclose(force, ref, rtol=0, atol=1e-6)
    assert np.ptp(ref) > 300.0 and np.all(rewards > -1e-12)
    np.testing.assert_array_equal(ref, series(infos, "reference_raw"))
    lo, hi = series(infos, "band_low"), series(infos, "band_high")
    fraction = infos[-1]["infeasible_fraction"]
    print(f"reachable (I_max {current_max} A): infeasible fraction {fraction:.4f}")
    assert fraction == pytest.approx(np.mean((ref < lo) | (ref > hi)), abs=1e-12)


@pytest.mark.parametrize(
    ("plant", "current_max"),
    [
        ("hammerstein", 1.0),
        ("rig", 1.0),
        ("rig", 2.0),
        ("hammerstein", 2.0),
    ],
)
def test_reachable_reference_stays_near_the_band(plant, current_max):
    """The band holds the responses at constant 0 A and I_max; a varying current's response may leave it
    briefly and slightly (hysteresis near velocity reversals), not by a large force."""
    env = make(plant=plant, reference="reachable", duration=0.5, current_max=current_max)
    env.reset(seed=0)
    ep = env.unwrapped.episode
    excursion = np.maximum(ep.band_low[0] - ep.reference[0], ep.reference[0] - ep.band_high[0])
    print(
        f"reachable, {plant} at I_max {current_max} A: infeasible fraction {ep.infeasible[0]:.4f}, "
        f"largest excursion {excursion.max():.1f} N"
    )
    assert ep.infeasible[0] < 0.05
    assert excursion.max() < 100.0


def test_reachable_reference_with_the_linear_plant_raises():
    with pytest.raises(ValueError, match="reachable"):
        make(plant="linear", reference="reachable")


# ---- excitation ---------------------------------------------------------------------------------------------
def test_road_excitation_stays_within_the_stroke():
    env = make(excitation="road", duration=0.5)
    for seed in range(3):
        x = series(constant_rollout(env, 0.0, seed), "x")
        assert np.abs(x).max() <= 0.037 and np.ptp(x) > 1e-3


@pytest.mark.parametrize(("kwargs", "v_max"), [({"v_max": 0.524}, 0.524), (None, 0.131)])
def test_sine_excitation_peak_velocity(kwargs, v_max):
    infos = constant_rollout(make(excitation_kwargs=kwargs), 0.0)
    assert np.abs(series(infos, "v")).max() == pytest.approx(v_max, abs=1e-3)


class WideExcitation:
    """A user excitation object: a 50 mm sine, beyond the ±37 mm stroke."""

    random = False

    def reset(self, rng):
        pass

    def evaluate(self, t):
        return 0.05 * np.cos(t), -0.05 * np.sin(t)


@pytest.mark.parametrize(
    "excitation",
    [lambda t: (0.05 * np.cos(t), -0.05 * np.sin(t)), WideExcitation()],
    ids=["function", "object"],
)
def test_user_excitation_beyond_the_stroke_raises_before_any_step(excitation):
    with pytest.raises(ValueError, match="stroke"):
        make(excitation=excitation).reset(seed=0)


def test_user_excitation_within_the_stroke_runs_and_sine_beyond_it_raises():
    infos = constant_rollout(make(excitation=lambda t: (0.03 * np.cos(t), -0.03 * np.sin(t))), 0.0)
    assert series(infos, "x")[0] == 0.03
    with pytest.raises(ValueError, match="stroke"):
        make(excitation=SineExcitation(amplitude=0.05))


# ---- plant variation ----------------------------------------------------------------------------------------
def test_temperature_variation_draws_scales_within_the_preset():
    env = make(plant_variation="temperature")
    preset = VARIATIONS["temperature"]
    scales = {env.reset(seed=seed)[1]["plant_scales"] for seed in range(5)}
    assert len(scales) == 5
    for ys, vs in scales:
        assert preset.yield_scale[0] <= ys <= preset.yield_scale[1]
        assert preset.viscosity_scale[0] <= vs <= preset.viscosity_scale[1]
    assert make().reset(seed=0)[1]["plant_scales"] == (1.0, 1.0)


def test_variation_reaches_the_plant():
    nominal = series(constant_rollout(make(), 1.0), "force")
    varied = series(constant_rollout(make(plant_variation={"yield_scale": 0.8}), 1.0), "force")
    assert np.abs(varied - nominal).max() > 50.0


def test_variation_with_the_linear_plant_raises():
    with pytest.raises(ValueError, match="plant_variation"):
        make(plant="linear", plant_variation="temperature")


# ---- rendering ----------------------------------------------------------------------------------------------
def test_render_rgb_array():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (400, 600, 3) and first.dtype == np.uint8
    for _ in range(200):
        env.step(np.ones(1, dtype=np.float32))
    later = env.render()
    assert later.shape == (400, 600, 3) and later.dtype == np.uint8
    assert (later != first).any(axis=-1).mean() > 0.01


@pytest.mark.filterwarnings("ignore:.*render_mode='ansi'")
def test_render_mode_is_checked():
    with pytest.raises(ValueError, match="render_mode"):
        make(render_mode="ansi")
    with pytest.raises(ValueError, match="render_mode"):
        MRDamperForceTrackingEnv(render_mode="human")  # gym.make would wrap it in HumanRendering


def test_record_video(tmp_path):
    """``RecordVideo`` needs moviepy, which the plot and dev extras install (CI runs this)."""
    pytest.importorskip("moviepy", reason="moviepy comes with the plot extra: pip install -e '.[plot]'")
    env = gym.wrappers.RecordVideo(make(render_mode="rgb_array"), str(tmp_path), episode_trigger=lambda i: True)
    constant_rollout(env, 0.0)
    env.close()
    assert list(tmp_path.glob("*.mp4"))


# ---- bad input ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "action", [np.array([np.nan]), np.array([np.inf]), np.zeros(2), np.zeros((1, 1)), "a"], ids=str
)
def test_bad_action_raises(action):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(action)


def test_step_before_reset_and_after_the_end_raises():
    env = MRDamperForceTrackingEnv(duration=0.001)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, dtype=np.float32))
    constant_rollout(env, 0.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, dtype=np.float32))


@pytest.mark.parametrize(
    "content", ["{not json", json.dumps({"format": "something else"}), None], ids=["text", "json", "missing"]
)
def test_bad_model_file_raises_naming_it(tmp_path, content):
    path = tmp_path / "broken-model.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ValueError, match=re.escape(str(path))):
        make(plant_kwargs={"model": str(path)})
