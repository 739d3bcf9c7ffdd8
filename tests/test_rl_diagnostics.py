"""The RL diagnosis benchmarks: a fine-tuning critic's action gradient against the cascade, and an agent's
float32 sensitivity to how its rows are blocked."""

from __future__ import annotations

import numpy as np
import pytest

from mrdamper.cli import main
from mrdamper.scenarios import Scenario

TINY = ["--n-envs", "2", "--env-kwargs", '{"duration": 0.01}', "--eval-freq", "256", "--eval-seeds", "1"]


def test_critic_gradient_compares_dq_da_with_the_cascades_correction(tmp_path, capsys, load_benchmark):
    bench = load_benchmark("critic_gradient")
    run = tmp_path / "run"
    argv = ["train", "--algo", "td3", "--timesteps", "64", "--action-repeat", "1", "--history", "2",
            "--pretrain", "cascade", "--pretrain-samples", "200", "--pretrain-iterations", "0",
            "--pretrain-epochs", "1", "--threads", "1", *TINY, "--out", str(run), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    row = bench.critic_gradient(run, samples=400)  # loads the run's pickles: our own run
    assert row["states"] == 400 and 0 < row["states_compared"] <= 400
    assert 0.0 <= row["agreement"] <= 1.0 and -1.0 <= row["correlation"] <= 1.0 and row["q_rms"] > 0
    with pytest.raises(SystemExit, match="--trust-pickle"):
        bench.main([str(run)])
    assert bench.main([f"mine={run}", "--trust-pickle", "--samples", "200", "--json", str(tmp_path / "c.json")]) == 0
    assert "sign agreement" in capsys.readouterr().out


def test_float32_sensitivity_runs_both_blockings_on_the_same_episodes(load_benchmark):
    bench = load_benchmark("float32_sensitivity")
    scenario = Scenario("hammerstein", "reachable", "road", "paper", "none")
    cell = bench.sensitivity("residual-td3", scenario, seeds=2, duration=0.2)
    assert set(cell) == set(bench.BLOCKINGS)
    for m in cell.values():
        assert np.isfinite(m["rmse"]) and m["max_error"] >= m["rmse"] > 0
    # the same network on the same episodes: the blockings differ by rounding, not by policy
    assert cell["one by one"]["rmse"] == pytest.approx(cell["together"]["rmse"], rel=0.2)
