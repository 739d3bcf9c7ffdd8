"""Does a fine-tuning run's critic know which way the action should move? The diagnosis of an RL fine-tuning that
forgets its clone.

TD3 moves its actor along ∂Q/∂a at (s, π(s)). On states the agent itself visits (its training mix, fresh seeds),
the cascade's label y says which way is better: this prints, over the states where the agent and the cascade
differ by more than ``--min-gap`` (normalised action units),

* ``agreement``: the share where sign(∂Q/∂a) = sign(y − π(s)) — 0.5 is a critic that knows nothing of the
  action, 1 one that always points at the teacher;
* ``correlation``: Pearson's r of ∂Q/∂a and y − π(s);
* ``gradient_rms``: the RMS of ∂Q/∂a against the RMS of Q (its share of the value: the action gap).

Each run folder or checkpoint holds ``agent.zip`` and ``vecnormalize.pkl`` (pickles: ``--trust-pickle``, for runs
of your own):

    python benchmarks/critic_gradient.py runs/ft/checkpoints/step-0000050000 --trust-pickle --json critic.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.envs import make_training_env
from agents.folders import META_FILE, MODEL_FILE, STATS_FILE, algorithm, refuse_untrusted
from agents.pretrain import Normalizer, PretrainSettings, agent_actor, collect
from mr_env.results import write_json


def critic_gradient(folder: Path, samples: int = 20_000, seed: int = 12_345, min_gap: float = 0.01) -> dict[str, Any]:
    """The figures of the module docstring for the TD3 run in ``folder`` (loads its pickles)."""
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    meta = json.loads((folder / META_FILE).read_text())
    model = algorithm(meta["algo"]).load(folder / MODEL_FILE, device="cpu")
    mix = meta["env_kwargs"] if isinstance(meta["env_kwargs"], list) else None
    env = make_training_env(
        8, seed, "none", meta["action_repeat"], history=meta.get("history", 1), mix=mix, expert="cascade",
        history_stride=meta.get("history_stride", 1), history_encoding=meta.get("history_encoding", "raw"),
        **({} if mix else meta["env_kwargs"]),
    )  # fmt: skip
    stats = VecNormalize.load(str(folder / STATS_FILE), make_training_env(1, 0, history=meta.get("history", 1)))
    norm = Normalizer(stats.obs_rms.mean, stats.obs_rms.var, stats.clip_obs, stats.epsilon)
    demos = collect(env, agent_actor(model, norm), samples, 0.0, PretrainSettings(noise_std=0.0),
                    np.random.default_rng(seed))  # fmt: skip
    env.close()
    obs = torch.as_tensor(norm(demos.obs))
    with torch.no_grad():
        act = model.actor(obs)
    act.requires_grad_(True)
    q = model.critic.q1_forward(obs, act)
    (grad,) = torch.autograd.grad(q.sum(), act)
    g, a, y = grad.numpy()[:, 0], act.detach().numpy()[:, 0], demos.labels[:, 0]
    gap = y - a
    keep = np.abs(gap) > min_gap
    q_np = q.detach().numpy()[:, 0]
    return {
        "folder": str(folder),
        "timesteps": int(model.num_timesteps),
        "states": int(len(g)),
        "states_compared": int(keep.sum()),
        "agreement": float(np.mean(np.sign(g[keep]) == np.sign(gap[keep]))) if keep.any() else float("nan"),
        "correlation": float(np.corrcoef(g[keep], gap[keep])[0, 1]) if keep.sum() > 2 else float("nan"),
        "gradient_rms": float(np.sqrt(np.mean(g**2))),
        "q_rms": float(np.sqrt(np.mean(q_np**2))),
        "action_gap_rms": float(np.sqrt(np.mean(gap**2))),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", help="TD3 run folders or checkpoints (LABEL=FOLDER names a row)")
    parser.add_argument("--samples", type=int, default=20_000, help="agent decisions visited (default 20000)")
    parser.add_argument("--min-gap", type=float, default=0.01, help="|y − π(s)| below which a state is not compared")
    parser.add_argument("--trust-pickle", action="store_true", help="load the runs' agent.zip and vecnormalize.pkl")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    try:
        refuse_untrusted(args.trust_pickle, "critic_gradient.py: the runs' pickles", "--trust-pickle")
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    rows = []
    for arg in args.folders:
        label, _, folder = arg.rpartition("=")
        row = {"label": label or folder, **critic_gradient(Path(folder), args.samples, min_gap=args.min_gap)}
        rows.append(row)
        print(
            f"{folder}: {row['timesteps']} steps; sign agreement with the cascade {row['agreement']:.3f} over "
            f"{row['states_compared']} states, r = {row['correlation']:.3f}; |dQ/da| {row['gradient_rms']:.3g} "
            f"against |Q| {row['q_rms']:.3g}"
        )
    if args.json:
        write_json(args.json, {"runs": rows}, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
