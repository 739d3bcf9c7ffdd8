"""Learning curves: the periodic evaluation's RMSE against training steps, one line per agent kind, seeds shaded.

    python -m agents.curves runs/* --out results/learning_curves.png

Each argument is a ``mrdamper train`` folder (``agent.json`` + ``evaluations.csv``); folders of the same
algorithm and residual base are one kind (their seeds: the line is the median, the band spans them).
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict
from pathlib import Path

import numpy as np


def read_run(folder: Path) -> tuple[str, np.ndarray, np.ndarray]:
    """(kind, timesteps, RMSE in N) of one training folder."""
    meta = json.loads((folder / "agent.json").read_text())
    kind = meta["algo"] if meta.get("residual", "none") == "none" else f"residual-{meta['algo']} ({meta['residual']})"
    with (folder / "evaluations.csv").open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{folder}/evaluations.csv has no evaluation")
    return kind, np.array([float(r["timesteps"]) for r in rows]), np.array([float(r["rmse"]) for r in rows])


def plot_curves(folders: list[Path], out: Path) -> Path:
    """The figure (PNG) of the runs in ``folders``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
    for folder in folders:
        kind, steps, rmse = read_run(Path(folder))
        kinds[kind].append((steps, rmse))
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for kind, runs in sorted(kinds.items()):
        grid = np.unique(np.concatenate([s for s, _ in runs]))
        curves = np.array([np.interp(grid, s, r, right=np.nan) for s, r in runs])
        median = np.nanmedian(curves, axis=0)
        (line,) = ax.plot(grid, median, lw=1.5, label=f"{kind} ({len(runs)} seed{'s' * (len(runs) > 1)})")
        if len(runs) > 1:
            ax.fill_between(
                grid, np.nanmin(curves, axis=0), np.nanmax(curves, axis=0), color=line.get_color(), alpha=0.2
            )
    ax.set_yscale("log")
    ax.set_xlabel("training steps (agent)")
    ax.set_ylabel("evaluation RMSE (N)")
    ax.set_title("periodic evaluation, reachable reference, road motion")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", type=Path, help="mrdamper train output folders")
    parser.add_argument("--out", type=Path, default=Path("results/learning_curves.png"), help="the PNG to write")
    args = parser.parse_args(argv)
    try:
        print(f"wrote {plot_curves(args.folders, args.out)}")
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"learning curves: {exc}") from None
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
