"""mrdamper evaluate's speed-ups keep every figure: pooled copies of one controller, policies split across processes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_evaluate_batch import SCENARIOS, figures

from agents.policy import AgentPolicy
from agents.shipped import shipped_folder
from controllers.oracle import model_memory
from controllers.registry import _REGISTRY, make_policy, register_policy
from mr_env import env_version
from mr_env.plants.model_file import load_model
from mrdamper.evaluate import default_policies, evaluate
from mrdamper.pooling import PolicyPool, RowPolicies, pool_key, pool_keys
from mrdamper.scheduling import policy_parts as _parts

ENV = "MRDamperForceTracking-v0"


def _rollout(mux: RowPolicies, venv, steps: int) -> np.ndarray:
    obs, _ = venv.reset(seed=0)
    state, start, actions = None, np.ones(venv.num_envs, dtype=bool), []
    for _ in range(steps):
        action, state = mux.predict(obs, state, start)
        actions.append(action.copy())
        obs, _, term, trunc, _ = venv.step(action)
        start = term | trunc
    return np.array(actions)


def test_only_poolable_policies_have_a_pool_key():
    venv = gym.make_vec(ENV, num_envs=2)
    other = gym.make_vec(ENV, num_envs=2, current_max=1.5)
    a, b, c = (pool_key("cascade", make_policy("cascade", env), env) for env in (venv, venv, other))
    assert a == b != c  # one controller on one interface, another on another
    assert pool_key("pid", make_policy("pid", venv), venv)[0] == "pid"
    assert pool_key("clipped-optimal", make_policy("clipped-optimal", venv), venv) is None  # not declared poolable
    assert not hasattr(make_policy("cascade", venv), "pool_key")  # nothing set on the policy


def test_a_residual_agent_declares_its_base():
    venv = gym.make_vec(ENV, num_envs=2)
    agent = AgentPolicy.load(shipped_folder("residual-td3", env_version(ENV)), venv)
    name, base = agent.residual_base()
    assert name == "cascade" and base is agent.base
    assert pool_keys("residual-td3", agent, venv) == (None, pool_key("cascade", make_policy("cascade", venv), venv))
    with pytest.raises(ValueError, match="positive whole number"):
        agent.infer_in_blocks(0)
    plain = AgentPolicy.load(shipped_folder("dagger", env_version(ENV)), venv)
    assert plain.residual_base() is None and pool_keys("dagger", plain, venv) == (None, None)
    with pytest.raises(ValueError, match="no residual base"):
        plain.use_base(base)


def test_pooled_controllers_give_each_holder_its_own_actions():
    """Three cascades and a residual agent's cascade base, pooled, act bitwise as each alone (and are charged)."""
    venv = gym.make_vec(ENV, num_envs=8, excitation="road", reference="reachable")
    rows = [np.arange(2 * j, 2 * j + 2) for j in range(4)]

    def holders():
        agent = AgentPolicy.load(shipped_folder("residual-td3", env_version(ENV)), venv)  # its base is the cascade
        agent.infer_in_blocks(2)
        return [("cascade", make_policy("cascade", venv), rows[0]), ("pid", make_policy("pid", venv), rows[1]),
                ("cascade", make_policy("cascade", venv), rows[2]), ("residual-td3", agent, rows[3])]  # fmt: skip

    alone = _rollout(RowPolicies([(p, r) for _, p, r in holders()]), venv, 400)
    made = holders()
    keys = [pool_keys(name, p, venv) for name, p, _ in made]
    pooled_mux = RowPolicies([(p, r) for _, p, r in made], pool=True, keys=keys)
    pooled = _rollout(pooled_mux, venv, 400)
    np.testing.assert_array_equal(pooled, alone)
    (pool,) = pooled_mux.pools  # the pid has no partner: it runs on its own
    assert [p.size for p in pool.parts] == [2, 2, 2]
    spent = pooled_mux.spent
    assert all(s > 0 for s in spent)
    assert sum(spent) == pytest.approx(sum(pooled_mux._own) + pool.spent)  # the pool's time, shared by rows


def test_a_pool_member_serves_its_rows_once_per_step():
    venv = gym.make_vec(ENV, num_envs=4, excitation="road")  # every row its own motion
    obs, _ = venv.reset(seed=0)
    pool = PolicyPool(make_policy("cascade", venv), [np.arange(2), np.arange(2, 4)])
    member = pool.member(1)
    with pytest.raises(RuntimeError, match="once per"):
        member.predict(obs[2:])  # before the pool's step
    pool.step(obs, np.ones(4, dtype=bool))
    with pytest.raises(RuntimeError, match="other observations"):
        member.predict(obs[:2], episode_start=np.ones(2, dtype=bool))
    action, _ = member.predict(obs[2:], episode_start=np.ones(2, dtype=bool))
    assert action.shape == (2, 1)
    with pytest.raises(RuntimeError, match="twice"):
        member.predict(obs[2:], episode_start=np.ones(2, dtype=bool))


def test_parts_keep_pools_together_and_balance():
    names = default_policies()
    parts = _parts(names, {}, 2)
    assert len(parts) == 2 and sorted(sum(parts, [])) == sorted(names)
    residual = [n for n in names if n.startswith("residual")]
    if residual:  # the residual agents' cascade bases pool with the cascade: one process
        assert any({"cascade", *residual} <= set(p) for p in parts)
    assert all(p == [n for n in names if n in p] for p in parts)  # each part in the order given
    assert _parts(names, {}, 1) == [names]
    assert len(_parts(["pid", "cascade"], {}, 8)) == 2  # never more parts than units


def test_jobs_give_the_same_figures():
    scenarios = [SCENARIOS[0], SCENARIOS[5]]
    policies = ["cascade", "pid", "oracle", "passive-on"]
    one, traces_one = evaluate(scenarios, policies, {}, 2, 0.15, 0.1, progress=False)
    two, traces_two = evaluate(scenarios, policies, {}, 2, 0.15, 0.1, progress=False, jobs=2)
    assert figures(two) == figures(one)  # bitwise
    assert list(traces_two) == list(traces_one)
    for key, ep in traces_one.items():
        np.testing.assert_array_equal(traces_two[key].force, ep.force)
    with pytest.raises(ValueError, match="jobs"):
        evaluate(scenarios, policies, {}, 2, 0.15, 0.1, progress=False, jobs=0)


class _Broken:
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        raise ArithmeticError("this policy always fails")


def test_a_failing_process_reports_its_error():
    register_policy("test-broken", lambda env: _Broken(), family="tests", default=False)
    try:
        with pytest.raises(RuntimeError, match=r"(?s)test-broken.*ArithmeticError: this policy always fails"):
            evaluate([SCENARIOS[0]], ["pid", "test-broken"], {}, 1, 0.02, 0.005, progress=False, jobs=2)
    finally:
        del _REGISTRY["test-broken"]


def test_model_memory_of_several_rows_is_each_rows_own():
    venv = gym.make_vec(ENV, num_envs=3, plant="rig", excitation="road", duration=0.2)
    venv.reset(seed=4)
    model = load_model("forward", ts=venv.ts)
    together = model_memory(venv, np.array([2, 0]), model)
    assert together.shape == (2, venv.n_steps, 3)
    np.testing.assert_array_equal(together[0], model_memory(venv, 2, model))  # bitwise
    np.testing.assert_array_equal(together[1], model_memory(venv, 0, model))


def test_evaluate_cli_checks_jobs(capsys):
    from mrdamper.cli import main

    with pytest.raises(SystemExit, match="--jobs"):
        main(["evaluate", "--jobs", "0", "--quiet", "--no-plots"])


def test_plots_in_processes_are_the_plots_in_one(tmp_path):
    pytest.importorskip("matplotlib")
    from mrdamper.evaluate import plot

    _, traces = evaluate(SCENARIOS[:3], ["pid", "passive-on"], {}, 1, 0.02, 0.005, progress=False)
    one = plot(traces, tmp_path / "one", 0.005)
    two = plot(traces, tmp_path / "two", 0.005, jobs=2)
    assert [p.name for p in two] == [p.name for p in one] and len(one) == 6
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(one, two, strict=True))


def test_policies_name_their_pool():
    from controllers.registry import policy_entry
    from mrdamper.scheduling import pool_of

    assert pool_of("cascade", {}) == "cascade" and policy_entry("cascade").pool is None  # a poolable class
    assert pool_of("clipped-optimal", {}) is None
    assert pool_of("residual-td3", {}) == "cascade" and pool_of("dagger", {}) is None  # residual bases
    register_policy("test-pooled", family="tests", default=False, pool="pid")(lambda env: None)
    try:
        assert policy_entry("test-pooled").pool == "pid" == pool_of("test-pooled", {})
    finally:
        del _REGISTRY["test-pooled"]


@pytest.mark.parametrize("jobs", [1, 2])
def test_progress_counts_every_env_step_from_the_start(jobs, capsys):
    import re

    # 2 scenarios x 3 policies x 2 seeds x 150 steps, whatever the processes
    timings: dict = {}
    policies = ["pid", "passive-on", "cascade"]
    evaluate([SCENARIOS[0], SCENARIOS[5]], policies, {}, 2, 0.015, 0.005, jobs=jobs, timings=timings)
    parts = timings["parts"]
    assert len(parts) == jobs and sorted(n for p in parts for n in p["policies"]) == sorted(policies)
    assert all(p["wall_s"] > 0 for p in parts)
    err = capsys.readouterr().err.replace("\r", "\n")
    counts = re.findall(r"evaluate: +\d+%\|[^|]*\| ([\d.]+k?)/([\d.]+k?) \[", err)
    assert counts and "env-steps/s" in err, "no progress bar drawn"
    assert counts[0] == ("0.00", "1.80k") and counts[-1] == ("1.80k", "1.80k")
