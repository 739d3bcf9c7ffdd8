"""Ship a trained agent with the package: ``python -m agents.ship RUN_FOLDER NAME`` copies a ``mrdamper train``
folder into ``agents/trained/NAME`` (``mrdamper evaluate`` then runs it by name, in its default set).

What runs the agent is kept as it is (the networks, VecNormalize's statistics, ``agent.json``, the periodic
evaluation); what only resuming the training needs is left out, so the shipped zip stays small: the optimisers'
moment estimates and anything a pretraining step attached to the model (TD3+BC's demonstrations).
``agent.json`` records the folder it was shipped from. A shipped agent is evaluated like the run it came from
(the same actions, tested); ``mrdamper train --resume`` on it restarts the optimisers' moments.

Beside the zip goes ``actor.npz``: the actor's MLP and the observation statistics as NumPy arrays, from which
the agent's deterministic actions are computed without importing torch or SB3 (the same numbers).
``python -m agents.ship --actor-files [FOLDER ...]`` (re)writes it for agent folders (default: every shipped agent).
``mrdamper evaluate`` then loads the agent from ``agent.json`` and ``actor.npz`` alone, without pickle.

Shipping reads the run's ``agent.zip`` and ``vecnormalize.pkl``, which load through pickle (they run the code
they carry): both commands need ``--trust-pickle``, for runs you trust (your own).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from agents.actor import write_actor
from agents.folders import ACTOR_FILE, META_FILE, MODEL_FILE, STATS_FILE, agent_folder, load_model, read_stats
from agents.shipped import TRAINED, shipped_agents

#: attributes a pretraining step may leave on a model that only training uses
TRAINING_ONLY = ["demo_x", "demo_y", "replay_buffer"]


#: how the errors of :func:`ship` and :func:`write_actor_files` say to opt in to loading the pickles
OPT_IN = "trust=True (python -m agents.ship --trust-pickle)"


def ship(run: str | Path, name: str, dest: str | Path = TRAINED, trust: bool = False) -> Path:
    """Copy the agent in ``run`` to ``dest / name`` (see the module docstring); returns the new folder. It loads
    the run's zip and statistics through pickle: only with ``trust`` (a ``ValueError`` otherwise)."""
    run, out = agent_folder(run), Path(dest) / name
    if not name or "/" in name or name.startswith("."):
        raise ValueError(f"an agent name is a plain folder name, got {name!r}")
    meta = json.loads((run / META_FILE).read_text())
    model = load_model(run, meta["algo"], trust, OPT_IN)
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
    write_actor(out, model, *read_stats(out, trust, OPT_IN))
    return out


def write_actor_files(folders: list[Path], trust: bool = False) -> list[Path]:
    """(Re)write :data:`agents.folders.ACTOR_FILE` in each agent folder from its zip and statistics (pickles: only
    with ``trust``); returns the files written (a model the NumPy actor does not cover gets none)."""
    written = []
    for folder in map(agent_folder, folders):
        model = load_model(folder, json.loads((folder / META_FILE).read_text())["algo"], trust, OPT_IN)
        path = write_actor(folder, model, *read_stats(folder, trust, OPT_IN))
        if path is not None:
            written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.ship", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run", type=Path, nargs="?", help="a mrdamper train output folder")
    parser.add_argument("name", nargs="?", help="the shipped agent's name (mrdamper evaluate --policies NAME)")
    parser.add_argument("--dest", type=Path, default=TRAINED, help=f"where shipped agents live (default {TRAINED})")
    parser.add_argument(
        "--actor-files",
        nargs="*",
        type=Path,
        metavar="FOLDER",
        help=f"instead of shipping: (re)write {ACTOR_FILE} in these agent folders (none named: every shipped agent)",
    )
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help=f"load the folders' {MODEL_FILE} and {STATS_FILE} (pickle: runs the code they carry; needed by both "
        "commands, for runs you trust)",
    )
    args = parser.parse_args(argv)
    if args.actor_files is not None:
        if args.run is not None:
            parser.error("--actor-files takes agent folders of its own, not RUN NAME")
        folders = args.actor_files or [TRAINED / name for name in shipped_agents()]
        try:
            written = write_actor_files(folders, args.trust_pickle)
        except (OSError, ValueError, KeyError) as exc:
            raise SystemExit(f"agents.ship: {exc}") from None
        for path in written:
            print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
        return 0
    if args.run is None or args.name is None:
        parser.error("give RUN and NAME (or --actor-files)")
    try:
        out = ship(args.run, args.name, args.dest, args.trust_pickle)
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"agents.ship: {exc}") from None
    print(f"wrote {out} ({(out / MODEL_FILE).stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
