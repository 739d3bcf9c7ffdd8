"""What the tests of two kinds of agent share (preview and band agents): a smoke training of one, and the check
that the env arguments its input needs reach the env ``mrdamper evaluate`` makes, for an agent folder (``--agent
NAME=FOLDER``) and for a registered name."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np

from agents.policy import AgentFolder


def smoke_train(out: Path, expert: str, *extra: str) -> Path:
    """A tiny pure agent distilled from ``expert`` into ``out`` (``mrdamper train``: 0 RL steps, one DAgger round of
    400 decisions, 4 samples of history, 20 ms episodes; a few seconds), with the options ``extra``."""
    from mrdamper.cli import main

    argv = ["train", "--algo", "td3", "--config", "agents/hyperparams/td3-bc.yml", "--timesteps", "0",
            "--action-repeat", "1", "--history", "4", "--history-encoding", "diff", "--pretrain", expert,
            "--pretrain-samples", "400", "--pretrain-iterations", "1", "--pretrain-epochs", "1", "--n-envs", "2",
            "--env-kwargs", '{"duration": 0.02}', "--eval-seeds", "1", "--threads", "1", "--out", str(out),
            "--no-progress", *extra]  # fmt: skip
    assert main(argv) == 0
    return out


def check_evaluate_and_registry(agent: Path, tmp_path: Path, name: str, scenario: Any, beside: str,
                                env_kwargs: dict[str, Any]) -> None:  # fmt: skip
    """``agent`` evaluates beside the policy ``beside`` as a folder, and by ``name`` once registered (pinned to a
    copy of its folder), whose entry carries ``env_kwargs``; every RMSE finite."""
    from agents.shipped import register_shipped
    from controllers.registry import policy_entry
    from mrdamper.evaluate import evaluate

    rows, _ = evaluate([scenario], [beside], {"a": AgentFolder(agent)}, 1, 0.05, 0.01, progress=False)
    assert [r["policy"] for r in rows] == [beside, "a"] and all(np.isfinite(r["rmse"]) for r in rows)
    folder = tmp_path / "trained" / name
    shutil.copytree(agent, folder)
    register_shipped(name, folder, newest=False, pinned=True)
    assert policy_entry(name).env_kwargs == env_kwargs
    rows, _ = evaluate([scenario], [name], {}, 1, 0.05, 0.01, progress=False)  # its env from the entry
    assert np.isfinite(rows[0]["rmse"])
