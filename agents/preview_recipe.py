"""The preview agents' recipe in one command (docs/preview-agents.md, issue 27 item 3)::

    python -m agents.preview_recipe --seed 0 --out runs/preview-s0

It runs one ``mrdamper train`` that does two things:

1. a pure TD3 actor ([128, 128], ``agents/hyperparams/td3-bc-preview.yml``) cloned from ``mpc`` with behaviour
   cloning + 5 DAgger rounds of 300 k decisions on the ``coverage`` mix; its input is the usual 16 samples of history
   (diff encoding) and the preview at :data:`agents.preview.DEFAULT_PREVIEW_OFFSETS` appended once. The teacher reads
   the dense 20 ms preview of its demonstration env; the agent's own env previews its offsets only. Output:
   ``OUT/clone``;
2. ``--gradient-rounds 12``: 12 rounds on the reward along the identified model's action gradient (η 0.05 → 0.02,
   16 rows per configuration of the mix's 0.5 s episodes: the shipped ``preview``'s, not
   :data:`agents.train_cli.GRADIENT_RECIPE`'s 32 of 1.5 s, which were measured on pure agents without preview),
   starting at the clone. Output: ``OUT`` (its best round).

``--dry-run`` prints the command without running it.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

from agents.preview import DEFAULT_PREVIEW_OFFSETS


def command(seed: int, out: Path) -> list[str]:
    """The recipe's ``mrdamper train`` command line (an argv list, without ``mrdamper``)."""
    return ["train", "--algo", "td3", "--config", "agents/hyperparams/td3-bc-preview.yml", "--timesteps", "0",
            "--action-repeat", "1", "--history", "16", "--history-encoding", "diff", "--pretrain", "mpc",
            "--preview-offsets", ",".join(map(str, DEFAULT_PREVIEW_OFFSETS)), "--pretrain-iterations", "5",
            "--pretrain-epochs", "3", "--pretrain-samples", "300000", "--threads", "1", "--env-kwargs", "coverage",
            "--gradient-rounds", "12", "--gradient-rows", "16", "--gradient-duration", "0.5", "--seed", str(seed),
            "--no-progress", "--out", str(out)]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.preview_recipe",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--seed", type=int, default=0, help="the training seed (default 0)")
    parser.add_argument("--out", type=Path, required=True, help="the fine-tuned agent's folder (the clone: OUT/clone)")
    parser.add_argument("--dry-run", action="store_true", help="print the command, run nothing")
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"--seed must be a whole number >= 0, got {args.seed}")
    train = command(args.seed, args.out)
    print("mrdamper " + shlex.join(train))
    if args.dry_run:
        return 0
    # through the mrdamper command itself (agents sit below mrdamper: no import of it here)
    return subprocess.run([sys.executable, "-m", "mrdamper", *train], check=False).returncode


if __name__ == "__main__":
    raise SystemExit(main())
