"""Ship a trained agent with the package: ``python -m agents.ship RUN_FOLDER NAME`` copies a ``mrdamper train``
folder into ``agents/trained/NAME`` (``mrdamper evaluate`` then runs it by name, in its default set).

What runs the agent is kept as it is (the networks, VecNormalize's statistics, ``agent.json``, the periodic
evaluation); what only resuming the training needs is left out, so the shipped zip stays small: the optimisers'
moment estimates and anything a pretraining step attached to the model (TD3+BC's demonstrations).
``agent.json`` records the folder it was shipped from. A shipped agent is evaluated like the run it came from
(the same actions, tested); ``mrdamper train --resume`` on it restarts the optimisers' moments.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from agents.policy import META_FILE, MODEL_FILE, STATS_FILE, TRAINED, algorithm

#: attributes a pretraining step may leave on a model that only training uses
TRAINING_ONLY = ["demo_x", "demo_y", "replay_buffer"]


def ship(run: str | Path, name: str, dest: str | Path = TRAINED) -> Path:
    """Copy the agent in ``run`` to ``dest / name`` (see the module docstring); returns the new folder."""
    run, out = Path(run), Path(dest) / name
    if not (run / META_FILE).is_file() or not (run / MODEL_FILE).is_file():
        raise ValueError(f"{run} is not an agent folder: it needs {MODEL_FILE} and {META_FILE} (mrdamper train)")
    if not name or "/" in name or name.startswith("."):
        raise ValueError(f"an agent name is a plain folder name, got {name!r}")
    meta = json.loads((run / META_FILE).read_text())
    model = algorithm(meta["algo"]).load(run / MODEL_FILE, device="cpu")
    for owner in (getattr(model, "actor", None), getattr(model, "critic", None), model.policy):
        optimizer = getattr(owner, "optimizer", None)
        if optimizer is not None:
            optimizer.state.clear()  # Adam's moments: only a resumed training reads them
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / MODEL_FILE, exclude=[a for a in TRAINING_ONLY if hasattr(model, a)])
    for extra in (STATS_FILE, "evaluations.csv"):
        if (run / extra).is_file():
            shutil.copyfile(run / extra, out / extra)
    meta["shipped_from"] = str(run)
    (out / META_FILE).write_text(json.dumps(meta, indent=1) + "\n")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.ship", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run", type=Path, help="a mrdamper train output folder")
    parser.add_argument("name", help="the shipped agent's name (mrdamper evaluate --policies NAME)")
    parser.add_argument("--dest", type=Path, default=TRAINED, help=f"where shipped agents live (default {TRAINED})")
    args = parser.parse_args(argv)
    try:
        out = ship(args.run, args.name, args.dest)
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"agents.ship: {exc}") from None
    print(f"wrote {out} ({(out / MODEL_FILE).stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
