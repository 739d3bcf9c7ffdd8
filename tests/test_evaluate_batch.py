"""mrdamper evaluate's batch: scenarios as rows of shared vector envs give each scenario's own figures."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mr_env  # noqa: F401
from mr_env.rollout import METRICS, VectorEnvBatch
from mr_env.signals import RowExcitations
from mrdamper.evaluate import Scenario, evaluate

SCENARIOS = [
    Scenario(p, r, e, "paper", "none")
    for p in ("hammerstein", "rig")
    for r in ("sine", "reachable")
    for e in ("sine-0.131", "road")
]


def figures(rows: list[dict]) -> list[tuple]:
    """Every printed figure but the policy's compute time (a measurement)."""
    keys = [k for k in METRICS if k != "policy_us"]
    return [(r["scenario"], r["policy"], *(r[k] for k in keys), *(r[k + "_std"] for k in keys)) for r in rows]


def test_the_batch_gives_each_scenarios_own_figures():
    policies = ["cascade", "pid", "passive-on"]
    batched, traces = evaluate(SCENARIOS, policies, {}, 2, 0.03, 0.005, progress=False)
    alone = [row for sc in SCENARIOS for row in evaluate([sc], policies, {}, 2, 0.03, 0.005, progress=False)[0]]
    assert figures(batched) == figures(alone)  # bitwise: every row is the episode its scenario gives alone
    assert [r["scenario"] for r in batched[:3]] == [SCENARIOS[0].name] * 3  # scenario by scenario, as before
    assert set(traces) == {(sc.name, p) for sc in SCENARIOS for p in policies}


def test_row_excitations_need_one_member_per_row():
    exc = RowExcitations(["road", ("sine", {"v_max": 0.262})])
    with pytest.raises(ValueError, match="2 member"):
        gym.make_vec("MRDamperForceTracking-v0", num_envs=3, excitation=exc)
    with pytest.raises(TypeError, match="rows of a vector env"):
        exc.evaluate(np.zeros(3))
    with pytest.raises(ValueError, match="at least one"):
        RowExcitations([])


def test_row_excitations_rows_are_their_members_alone():
    venv = gym.make_vec(
        "MRDamperForceTracking-v0", num_envs=4, excitation=RowExcitations(["sine", "sine", "road", "road"])
    )
    sine, road = (gym.make_vec("MRDamperForceTracking-v0", num_envs=2, excitation=e) for e in ("sine", "road"))
    obs = venv.reset(seed=[0, 1, 0, 1])[0]
    np.testing.assert_array_equal(obs, np.concatenate([sine.reset(seed=0)[0], road.reset(seed=0)[0]]))
    a = np.full((4, 1), 0.3, dtype=np.float32)
    for _ in range(300):
        obs = venv.step(a)[0]
        expected = np.concatenate([sine.step(a[:2])[0], road.step(a[2:])[0]])
    np.testing.assert_array_equal(obs, expected)


def test_a_batch_needs_one_interface():
    one, other = (gym.make_vec("MRDamperForceTracking-v0", num_envs=1, current_max=c) for c in (1.0, 2.0))
    with pytest.raises(ValueError, match="current_max"):
        VectorEnvBatch([one, other])
    with pytest.raises(ValueError, match="blocks"):
        VectorEnvBatch([one], blocks=[2])
    with pytest.raises(ValueError, match="at least one"):
        VectorEnvBatch([])
