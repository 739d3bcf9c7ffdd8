"""Learning curves: the periodic evaluation's RMSE against training steps, one line per agent kind, seeds shaded.

    python -m agents.curves runs/* --out results/learning_curves.png

Each argument is a ``mrdamper train`` folder (``agent.json`` + ``evaluations.csv``); folders of the same
algorithm, residual base and pretraining are one kind (their seeds: the line is the median, the band spans
them). ``LABEL=FOLDER`` names the folder's kind itself (runs of one algorithm that differ in their settings).
The model-based references (``--references cascade,pid``) are drawn as horizontal lines: their RMSE on the same
periodic-evaluation episodes (the runs' ``evaluation_env_kwargs``, seeds 0 .. S-1).
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from controllers.registry import make_policy
from mr_env.results import write_json
from mr_env.rollout import episode_metrics, run_policy


def read_run(folder: Path) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(kind, timesteps, RMSE in N, decisions collected and RMSE after each pretraining round) of one training
    folder (the last two empty without pretraining)."""
    meta = json.loads((folder / "agent.json").read_text())
    kind = meta["algo"] if meta.get("residual", "none") == "none" else f"residual-{meta['algo']} ({meta['residual']})"
    log = meta.get("pretraining", {}).get("log", [])
    if "pretraining" in meta:
        kind += f" + BC/DAgger ({meta['pretraining']['expert']})"
    with (folder / "evaluations.csv").open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{folder}/evaluations.csv has no evaluation")
    per_round = meta.get("pretraining", {}).get("samples", 0)
    return (
        kind,
        np.array([float(r["timesteps"]) for r in rows]),
        np.array([float(r["rmse"]) for r in rows]),
        np.array([(r["round"] + 1) * per_round for r in log], dtype=float),
        np.array([r.get("rmse", np.nan) for r in log], dtype=float),
    )


def curve_record(folder: str) -> dict[str, Any]:
    """One run's curve (``LABEL=FOLDER`` or a folder) and the settings that tell fine-tuning runs apart, for
    ``--json``."""
    label, _, path = str(folder).rpartition("=")
    kind, steps, rmse, _, _ = read_run(Path(path))
    meta = json.loads((Path(path) / "agent.json").read_text())
    pre = meta.get("pretraining", {})
    hp = meta.get("hyperparameters", {})
    return {
        "label": label or kind,
        "folder": path,
        "command": meta.get("command"),
        "timesteps": steps.astype(int).tolist(),
        "rmse": rmse.tolist(),
        "settings": {
            "policy": hp.get("policy"), "reward": meta.get("reward", {}).get("kind"), "gamma": meta.get("gamma"),
            "td3bc_alpha": pre.get("td3bc_alpha"), "bc_anneal": pre.get("bc_anneal"),
            "critic_warmup": pre.get("critic_warmup"), "learning_rate": hp.get("learning_rate"),
            "kl_coef": _policy_kwargs(hp).get("kl_coef"),
        },
    }  # fmt: skip


def _policy_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    """The run's ``policy_kwargs`` as a dict (``agent.json`` keeps the YAML's string or a dict's repr)."""
    from agents.hyperparameters import parse_setting

    value = parse_setting(hp.get("policy_kwargs") or "{}", "policy_kwargs")
    return value if isinstance(value, dict) else {}


def reference_rmse(folders: list[Path], names: list[str], seeds: int = 2) -> dict[str, float]:
    """RMSE (N, after 0.1 s) of the model-based policies ``names`` on the runs' periodic-evaluation episodes."""
    import gymnasium as gym

    import mr_env  # noqa: F401

    kwargs = {json.dumps(json.loads((Path(f) / "agent.json").read_text()).get("evaluation_env_kwargs"), sort_keys=True)
              for f in folders}  # fmt: skip
    if len(kwargs) != 1 or "null" in kwargs:
        raise ValueError("reference lines need runs that share one periodic evaluation (evaluation_env_kwargs)")
    venv = gym.make_vec("MRDamperForceTracking-v1", num_envs=seeds, **json.loads(kwargs.pop()))
    out = {}
    for name in names:
        rows = episode_metrics(run_policy(venv, make_policy(name, venv)), 0.1, venv.current_max)
        out[name] = float(np.mean([r["rmse"] for r in rows]))
    venv.close()
    return out


def _draw(ax: Any, kinds: dict[str, list[tuple[np.ndarray, np.ndarray]]], references: dict[str, float] | None) -> None:
    """Median line and min–max band per kind, the references as horizontal lines, log RMSE axis."""
    for kind, runs in sorted(kinds.items()):
        grid = np.unique(np.concatenate([s for s, _ in runs]))
        curves = np.array([np.interp(grid, s, r, right=np.nan) for s, r in runs])
        median = np.nanmedian(curves, axis=0)
        marker = "o" if len(grid) < 12 else None
        (line,) = ax.plot(
            grid, median, lw=1.5, marker=marker, label=f"{kind} ({len(runs)} seed{'s' * (len(runs) > 1)})"
        )
        if len(runs) > 1:
            ax.fill_between(
                grid, np.nanmin(curves, axis=0), np.nanmax(curves, axis=0), color=line.get_color(), alpha=0.2
            )
    for j, (name, value) in enumerate((references or {}).items()):
        ax.axhline(value, color="k", ls=("--", ":", "-.")[j % 3], lw=1, label=f"{name} ({value:.1f} N)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def plot_curves(
    folders: list[Path | str], out: Path, references: dict[str, float] | None = None, title: str = "reachable reference"
) -> Path:
    """The figure (PNG) of the runs in ``folders``, with ``references`` (name → RMSE N) as horizontal lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
    rounds: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
    for folder in folders:
        label, _, path = str(folder).rpartition("=")
        kind, steps, rmse, samples, round_rmse = read_run(Path(path))
        kind = label or kind
        kinds[kind].append((steps, rmse))
        if len(samples):
            rounds[kind].append((samples, round_rmse))
    rl_steps = max(float(steps.max()) for runs in kinds.values() for steps, _ in runs)
    if rounds and not rl_steps:  # pretraining only
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        _draw(ax, rounds, references)
        ax.set_xlabel("decisions collected (cascade demonstrations + DAgger rounds)")
        ax.set_ylabel("evaluation RMSE (N)")
        ax.set_title(f"pretraining, periodic evaluation: {title}")
        return _save(fig, out)
    if rounds:  # pretraining: its rounds on the left, the RL steps after it on the right
        fig, (pre, ax) = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
        _draw(pre, rounds, references)
        pre.set_xlabel("decisions collected (cascade demonstrations + DAgger rounds)")
        pre.set_ylabel("evaluation RMSE (N)")
        pre.set_title("pretraining")
    else:
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        ax.set_ylabel("evaluation RMSE (N)")
    _draw(ax, kinds, references)
    ax.set_xlabel("RL steps (agent)")
    ax.set_title("periodic evaluation: " + title)
    return _save(fig, out)


def _save(fig: Any, out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", help="mrdamper train output folders (LABEL=FOLDER names a line)")
    parser.add_argument("--out", type=Path, default=Path("results/learning_curves.png"), help="the PNG to write")
    parser.add_argument(
        "--references",
        default="cascade,pid",
        help="model-based policies drawn as lines ('' for none)",
    )
    parser.add_argument("--json", type=Path, help="also write each line's curve and settings to this JSON file")
    args = parser.parse_args(argv)
    try:
        if args.json:
            write_json(args.json, {"runs": [curve_record(f) for f in args.folders]}, indent=1)
        names = [n for n in args.references.split(",") if n]
        paths = [Path(f.rpartition("=")[2]) for f in args.folders]
        refs = reference_rmse(paths, names) if names else None
        kw = json.loads((paths[0] / "agent.json").read_text()).get("evaluation_env_kwargs") or {}
        title = "/".join(str(kw.get(k, "?")) for k in ("plant", "reference", "excitation"))
        print(f"wrote {plot_curves(args.folders, args.out, refs, title)}")
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"learning curves: {exc}") from None
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
