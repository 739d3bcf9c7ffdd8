"""An agent whose input has the observation's opt-in band entries (``band_observation="nominal"``): trained with
them, it records them, loads only in an env that has them (a clear error otherwise), and ``mrdamper evaluate`` and
the registry make its env with them."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from agent_entries import check_evaluate_and_registry, smoke_train

import mr_env
from agents.policy import AgentFolder, AgentPolicy, agent_env_kwargs

ENV_ID = mr_env.ENV_ID
BAND = {"band_observation": "nominal"}
KW = {"duration": 0.01, "reference": "sine", "excitation": "road"}


def test_the_env_kwargs_an_agent_needs_come_from_its_record():
    assert agent_env_kwargs({}) == {}
    assert agent_env_kwargs({"band_observation": "nominal"}) == BAND
    assert agent_env_kwargs({"band_observation": None}) == {}
    both = {"preview": {"offsets": [3], "motion": True}, "band_observation": "nominal", "band_model": "m.npz"}
    assert agent_env_kwargs(both) == {"preview": [3], "band_observation": "nominal", "band_model": "m.npz"}


@pytest.fixture(scope="module")
def band_agent(tmp_path_factory):
    """A tiny agent cloned from the cascade with the band entries in its input (the smoke training)."""
    return smoke_train(tmp_path_factory.mktemp("band") / "agent", "cascade", "--band-observation", "nominal")


@pytest.mark.slow
def test_a_band_agent_records_its_band_and_loads_only_where_the_env_has_it(band_agent):
    meta = json.loads((band_agent / "agent.json").read_text())
    assert meta["band_observation"] == "nominal" and meta["env_observation_shape"] == [10]
    assert meta["evaluation_env_kwargs"]["band_observation"] == "nominal"  # its own evaluation env has the band
    assert meta["env_kwargs"]["band_observation"] == "nominal" and "--band-observation nominal" in meta["command"]
    assert AgentFolder(band_agent).env_kwargs == BAND
    env = gym.make_vec(ENV_ID, num_envs=2, **KW, **BAND)
    policy = AgentPolicy.load(band_agent, env)
    obs, _ = env.reset(seed=0)
    a, _ = policy.predict(obs, None, np.array([True, True]))
    assert a.shape == (2, 1) and np.all(np.abs(a) <= 1.0)
    with pytest.raises(ValueError, match=r"trained on observations \[10\].*band_observation"):
        AgentPolicy.load(band_agent, gym.make_vec(ENV_ID, num_envs=1, **KW))


@pytest.mark.slow
def test_evaluate_and_the_registry_make_a_band_agents_env(band_agent, tmp_path):
    from mrdamper.scenarios import Scenario

    scenario = Scenario("rig", "sine", "sine-0.131", "paper", "none")
    check_evaluate_and_registry(band_agent, tmp_path, "band-tmp-test", scenario, "cascade", BAND)
