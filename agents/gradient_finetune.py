"""Fine-tune an agent's actor on the reward along the model's action gradient (PODS-style policy optimisation).

``python -m agents.gradient_finetune --init-from dagger --out runs/dagger-mg`` starts from a trained agent (a
shipped name or a ``mrdamper train`` folder: a TD3/SAC-style deterministic MLP actor) and repeats, for
``--rounds`` rounds:

1. **Roll out** the present actor on the agent's own training mix (``agent.json``'s ``env_kwargs``, or another
   with ``--env-kwargs``, e.g. ``model-mismatch`` with perturbed rigs; ``--rows`` episodes of each, fresh seeds
   every round), recording the actor's inputs and actions and what the env measured
   and scored: the currents applied and the errors F* − F.
2. **Differentiate the return** with respect to every action of every episode through the identified model
   (:mod:`agents.action_gradient`: exact on the Hammerstein plant, the nominal model's Jacobian on the rig).
3. **Improve the actions** one step along that gradient, ``a' = clip(a + η ĝ)``, with ĝ the gradient scaled to
   unit RMS per episode (``--normalize row-rms``; each episode moves by the same amount in action units), and
   **regress the actor** on the improved actions (``--epochs`` passes of MSE with Adam).
4. **Validate** on held-out episodes of the same mix (seeds no round trains on): the geometric-mean RMSE (N) after
   0.1 s over its episodes, a row of ``evaluations.csv``. The output folder holds the best round's actor.

This is Mora et al.'s PODS (ICML 2021, "Policy optimization via differentiable simulation"), first-order, with the
differentiable simulator replaced by the adjoint of the identified model. It is trained on the reward: no teacher
and no demonstrations, only the actor's own rollouts and the derivative of their return. Where an off-policy
critic would have to learn ∂Q/∂a, which at 10 kHz behind the coil lag it did not (``benchmarks/critic_gradient.py``),
the model gives it; what the gradient leaves out is the actor's reaction to its own change (it is open-loop), which
the small step η and the validation keep in check.

The output folder is an agent folder like ``mrdamper train``'s (``agent.json`` with the recipe under
``"gradient_finetune"``, ``agent.zip``, ``actor.npz``, ``vecnormalize.pkl``, ``evaluations.csv``), loadable by
``mrdamper evaluate --agent NAME=FOLDER`` and shippable with ``python -m agents.ship``. The source agent's zip is
loaded through pickle: ``--trust-pickle`` (for agents you trust: the shipped ones, your own runs).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from agents.action_gradient import ModelJacobian
from agents.actor import act_function, module_layers, read_actor_layers, write_actor
from agents.checkpoint import write_evaluations
from agents.envs import parse_env_kwargs, training_env_kwargs
from agents.folders import META_FILE, MODEL_FILE, STATS_FILE, agent_folder, load_model, refuse_untrusted
from agents.policy import BAND_KWARGS, AgentPolicy
from agents.shipped import TRAINED, shipped_folder

#: how an episode's gradient is scaled before the step: to unit RMS per episode, by the episode's mean squared
#: error (the gradient of Σ log MSE, i.e. of the geometric mean of the RMSEs), or to unit RMS over the whole round
NORMALIZE = ("row-rms", "row-mse", "global")
#: the seed of the validation episodes (the training rounds draw seed · 1000 + round · 10 + env)
VALIDATION_SEED = 10_000_000
#: the metric's start (s): the first samples of an episode are its transient
SETTLE = 0.1
#: how an error says to opt in to loading the source agent's zip
TRUST = "python -m agents.gradient_finetune --trust-pickle"


@dataclass(frozen=True)
class GradientConfig:
    """The recipe (see the module docstring); every field is a command-line option."""

    rounds: int = 10
    eta: float = 0.05
    eta_final: float | None = None
    rows: int = 16
    epochs: int = 2
    batch_size: int = 2048
    learning_rate: float = 1e-4
    normalize: Literal["row-rms", "row-mse", "global"] = "row-rms"
    validation_rows: int = 4
    seed: int = 0
    duration: float | None = None
    env_kwargs: list[dict[str, Any]] | None = None

    def __post_init__(self) -> None:
        if self.normalize not in NORMALIZE:
            raise ValueError(f"normalize must be one of {NORMALIZE}, got {self.normalize!r}")
        for name in ("rounds", "rows", "epochs", "batch_size", "validation_rows"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be a whole number >= 1, got {getattr(self, name)!r}")
        optional = tuple(n for n in ("eta_final", "duration") if getattr(self, n) is not None)
        for name in ("eta", "learning_rate") + optional:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")

    def mix(self, agent_mix: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """The configurations rolled out: ``env_kwargs`` over the training defaults (each one's ``duration`` and
        the observation's band entries the agent's, as its first configuration has them: its input needs them), or
        else the agent's own mix ``agent_mix``; ``duration`` replaces every episode length."""
        if self.env_kwargs is None:
            mix = [dict(kw) for kw in agent_mix]
        else:
            first = {k: agent_mix[0][k] for k in ("duration", *BAND_KWARGS) if k in agent_mix[0]}
            mix = [training_env_kwargs(**{**first, **kw}) for kw in self.env_kwargs]
        return [{**kw, **({"duration": self.duration} if self.duration is not None else {})} for kw in mix]

    def eta_at(self, round_: int) -> float:
        """The step at round ``round_`` (0-based): from ``eta`` to ``eta_final`` linearly (constant without it)."""
        if self.eta_final is None or self.rounds == 1:
            return self.eta
        return self.eta + (self.eta_final - self.eta) * round_ / (self.rounds - 1)


class TorchActor:
    """An agent's actor layers (:func:`agents.actor.read_actor_layers`) as a torch module, and back."""

    def __init__(self, steps: list[tuple[str, Any]]) -> None:
        import torch.nn as nn

        modules: list[Any] = []
        for kind, params in steps:
            if kind == "linear":
                w, b = params
                layer = nn.Linear(*w.shape, bias=b is not None)
                layer.weight.data[:] = _tensor(w.T)
                if b is not None:
                    layer.bias.data[:] = _tensor(b)
                modules.append(layer)
            else:
                modules.append(nn.ReLU() if kind == "relu" else nn.Tanh())
        self.module = nn.Sequential(*modules)

    def steps(self) -> list[tuple[str, Any]]:
        """The layers as :func:`agents.actor.read_actor_layers` gives them (float32 NumPy)."""
        return module_layers(self.module)


def _tensor(a: np.ndarray) -> Any:
    import torch

    return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32))


class Finetuner:
    """One fine-tuning run from the agent in ``folder`` (see the module docstring)."""

    def __init__(self, folder: str | Path, config: GradientConfig, trust: bool = False) -> None:
        self.folder = agent_folder(folder)
        self.config = config
        self.meta = json.loads((self.folder / META_FILE).read_text())
        #: a residual agent's correction moves the env action by ``residual_scale`` per unit (1: a pure agent); it
        #: holds each action ``action_repeat`` samples
        self.residual = self.meta.get("residual", "none") != "none"
        self.action_scale = float(self.meta.get("residual_scale", 1.0)) if self.residual else 1.0
        self.repeat = int(self.meta.get("action_repeat", 1))
        found = read_actor_layers(self.folder, trust)
        if found is None:
            raise ValueError(f"{self.folder} has no actor file (actor.npz): write it with python -m agents.ship")
        steps, clip, _stats, _clip_obs, _eps = found
        if clip:
            raise ValueError(f"{self.folder}: the actor's output is clipped (PPO's Gaussian mean); need a tanh actor")
        self.actor = TorchActor(steps)
        self.trust = trust
        self.env_kwargs = config.mix(self.meta["env_kwargs"])
        ts = float(self.meta["ts"])
        self.jacobian = ModelJacobian(ts, current_max=float(self.env_kwargs[0].get("current_max", 1.0)))
        self.force_scale = 3000.0

    # -- rollouts ------------------------------------------------------------------------------------------
    def _policy(self, env: Any, record: list[tuple[np.ndarray, np.ndarray]] | None = None) -> AgentPolicy:
        """The present actor as the agent's policy on ``env`` (its history and normalisation unchanged)."""
        policy = AgentPolicy.load(self.folder, env, self.trust)
        act = act_function(self.actor.steps(), False)
        if record is None:
            policy.fast = act
        else:

            def fast(obs: np.ndarray) -> np.ndarray:
                a = act(obs)
                record.append((obs.copy(), a.copy()))
                return a

            policy.fast = fast
        return policy

    def rollout(self, kwargs: dict[str, Any], rows: int, seed: int, record: bool, policy: str | None = None
                ) -> dict[str, np.ndarray]:  # fmt: skip
        """``rows`` episodes of the env ``kwargs`` under the present actor: the currents (T, rows) (A), the errors
        F* − F (T, rows) (N) against the scored reference, the motion x_{k+1}, ẋ_{k+1} (T, rows), the per-step
        rewards and, with ``record``, the actor's inputs (T, rows, d) and outputs (T, rows)."""
        import gymnasium as gym

        import mr_env

        venv = gym.make_vec(mr_env.ENV_ID, num_envs=rows, **kwargs)
        rec: list[tuple[np.ndarray, np.ndarray]] | None = [] if record else None
        if policy is None:
            actor = self._policy(venv, rec)
        else:
            from controllers.registry import make_policy

            actor = make_policy(policy, venv)
        obs, _ = venv.reset(seed=seed)
        T = venv.n_steps
        current, error, reward = np.empty((T, rows)), np.empty((T, rows)), np.empty((T, rows))
        start = np.ones(rows, dtype=bool)
        state = None  # a controller's (the cascade's ESO, the limit's plan) rides in SB3's state
        for k in range(T):
            action, state = actor.predict(obs, state=state, episode_start=start, deterministic=True)
            start[:] = False
            obs, reward[k], _, _, info = venv.step(action)
            current[k] = info["action_physical"]
            error[k] = info["reference"] - info["force"]
        views = venv.episode.views
        out = {
            "current": current,
            "error": error,
            "reward": reward,
            "x1": np.ascontiguousarray(views["x"][:, 1 : T + 1].T),
            "v1": np.ascontiguousarray(views["v"][:, 1 : T + 1].T),
            "settle": np.array(int(round(SETTLE / venv.ts))),
        }
        venv.close()
        if rec is not None:
            out["obs"] = np.stack([o for o, _ in rec])
            out["action"] = np.stack([a for _, a in rec])[..., 0]
        return out

    def gradient(self, run: dict[str, np.ndarray]) -> np.ndarray:
        """The scaled step direction ĝ (T / action_repeat, rows) of the agent's own actions in one rollout
        (``config.normalize``; before any global scale).

        The return's gradient with respect to the env action at every sample, mapped to the agent's output: times
        ``residual_scale`` for a residual correction, zero where the composition clips the action (the current at
        0 A or I_max: a residual agent only), summed over the samples each decision holds."""
        coef = self.jacobian.memory(run["x1"], run["v1"])
        g = self.jacobian.reward_gradient(coef, run["current"], run["error"], self.force_scale)
        if self.residual:
            i_max = self.jacobian.current_max
            g = g * self.action_scale * ((run["current"] > 0.0) & (run["current"] < i_max))
        if self.repeat > 1:
            T, rows = g.shape
            if T % self.repeat:
                raise ValueError(f"the episode's {T} samples are not a whole number of {self.repeat}-sample decisions")
            g = g.reshape(T // self.repeat, self.repeat, rows).sum(axis=1)
        if self.config.normalize == "row-rms":
            g = g / np.maximum(np.sqrt(np.mean(g**2, axis=0, keepdims=True)), 1e-30)
        elif self.config.normalize == "row-mse":
            k0 = int(run["settle"])
            g = g / np.maximum(np.mean(run["error"][k0:] ** 2, axis=0, keepdims=True), 1e-30)
        return g

    def validate(self, policy: str | None = None) -> tuple[float, float]:
        """Geometric-mean RMSE (N) after :data:`SETTLE` over the validation episodes, and the mean per-step reward,
        of the present actor or of the registered ``policy`` (the reference lines of :func:`report`)."""
        logs, rewards = [], []
        for j, kwargs in enumerate(self.env_kwargs):
            run = self.rollout(kwargs, self.config.validation_rows, VALIDATION_SEED + j, record=False, policy=policy)
            k0 = int(run["settle"])
            rmse = np.sqrt(np.mean(run["error"][k0:] ** 2, axis=0))
            logs.append(np.log(np.maximum(rmse, 1e-12)))
            rewards.append(run["reward"].mean())
        return float(np.exp(np.mean(np.concatenate(logs)))), float(np.mean(rewards))

    # -- training --------------------------------------------------------------------------------------------
    def improve(self, round_: int) -> int:
        """One round: roll out, step the actions along ĝ, regress the actor on them; returns the samples used."""
        import torch

        cfg = self.config
        inputs, targets = [], []
        for j, kwargs in enumerate(self.env_kwargs):
            run = self.rollout(kwargs, cfg.rows, cfg.seed * 1000 + round_ * 10 + j, record=True)
            inputs.append(run["obs"].reshape(-1, run["obs"].shape[-1]))
            targets.append((run["action"], self.gradient(run)))
        g_all = np.concatenate([g.reshape(-1) for _, g in targets])
        scale = 1.0 / max(float(np.sqrt(np.mean(g_all**2))), 1e-30)  # unit RMS over the round
        eta = cfg.eta_at(round_)
        y = np.concatenate([np.clip(a + eta * scale * g, -0.999, 0.999).reshape(-1) for a, g in targets])
        x = torch.as_tensor(np.concatenate(inputs))
        y = torch.as_tensor(y.astype(np.float32))[:, None]
        module = self.actor.module
        optimizer = torch.optim.Adam(module.parameters(), lr=cfg.learning_rate)
        gen = torch.Generator().manual_seed(cfg.seed * 1000 + round_)
        n = x.shape[0]
        for _ in range(cfg.epochs):
            order = torch.randperm(n, generator=gen)
            for b in range(0, n, cfg.batch_size):
                idx = order[b : b + cfg.batch_size]
                loss = ((module(x[idx]) - y[idx]) ** 2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        return n

    def write(self, out: Path, log: list[dict[str, Any]], best: int, wall: float, command: str) -> None:
        """The output agent folder with the best round's actor (see the module docstring)."""
        out.mkdir(parents=True, exist_ok=True)
        model = load_model(self.folder, self.meta["algo"], self.trust)
        import torch

        with torch.no_grad():
            for dst in (model.actor.mu, model.actor_target.mu):
                for d, s in zip(dst.parameters(), self.actor.module.parameters(), strict=True):
                    d.copy_(s)
        for owner in (model.actor, model.critic):
            owner.optimizer.state.clear()
        model.save(out / MODEL_FILE, exclude=[a for a in ("demo_x", "demo_y", "replay_buffer") if hasattr(model, a)])
        if (self.folder / STATS_FILE).is_file():
            shutil.copyfile(self.folder / STATS_FILE, out / STATS_FILE)
        _steps, _clip, stats, clip_obs, eps = read_actor_layers(self.folder, self.trust)
        write_actor(out, model, stats, clip_obs, eps)
        samples = 0
        rows = []
        for entry in log:
            samples += entry["samples"]
            rows.append({"timesteps": samples, "rmse": entry["rmse"], "return": entry["return"]})
        write_evaluations(out / "evaluations.csv", rows)
        meta = dict(self.meta)
        meta.update(
            command=command,
            init_from=str(self.folder),
            gradient_finetune={**asdict(self.config), "log": log, "best_round": best, "wall_time_s": round(wall, 1)},
            wall_time_s=round(float(self.meta.get("wall_time_s", 0.0)) + wall, 1),
        )
        meta.pop("shipped_from", None)
        if self.config.env_kwargs is not None:  # what this agent last trained on, for a fine-tuning that follows
            meta["env_kwargs"] = self.env_kwargs
        (out / META_FILE).write_text(json.dumps(meta, indent=1) + "\n")

    def run(self, out: str | Path, command: str = "", progress: bool = True) -> dict[str, Any]:
        """The whole run; writes ``out`` after every round that improves the validation (a killed run keeps the
        best so far). Returns the log."""
        from tqdm.auto import tqdm

        refuse_untrusted(self.trust, f"the source agent's {MODEL_FILE} (the output is written from it)", TRUST)
        out = Path(out)
        tic = time.perf_counter()
        rmse, ret = self.validate()
        log = [{"round": 0, "samples": 0, "eta": 0.0, "rmse": rmse, "return": ret}]
        best, best_rmse = 0, rmse
        best_state = [p.detach().clone() for p in self.actor.module.parameters()]
        self.write(out, log, best, time.perf_counter() - tic, command)
        bar = tqdm(range(self.config.rounds), desc="gradient fine-tuning", unit="round", disable=not progress,
                   file=sys.stderr)  # fmt: skip
        for r in bar:
            n = self.improve(r)
            rmse, ret = self.validate()
            log.append({"round": r + 1, "samples": n, "eta": self.config.eta_at(r), "rmse": rmse, "return": ret})
            bar.set_postfix(rmse=f"{rmse:.2f}", best=f"{min(best_rmse, rmse):.2f}")
            if rmse < best_rmse:
                best, best_rmse = r + 1, rmse
                best_state = [p.detach().clone() for p in self.actor.module.parameters()]
                self._write_best(out, log, best, best_state, time.perf_counter() - tic, command)
        self._write_best(out, log, best, best_state, time.perf_counter() - tic, command)
        return {"log": log, "best_round": best}

    def _write_best(self, out: Path, log: list[dict[str, Any]], best: int, state: list[Any], wall: float,
                    command: str) -> None:  # fmt: skip
        live = [p.detach().clone() for p in self.actor.module.parameters()]
        for p, s in zip(self.actor.module.parameters(), state, strict=True):
            p.data.copy_(s)
        self.write(out, log, best, wall, command)
        for p, s in zip(self.actor.module.parameters(), live, strict=True):
            p.data.copy_(s)


#: the reference lines of :func:`report`: the teacher of the clones, PID, and the physical limit
REFERENCES = ("cascade", "pid", "oracle")


def report(specs: list[str], json_path: str | None = None, plot: str | None = None,
           references: tuple[str, ...] = REFERENCES) -> dict[str, Any]:  # fmt: skip
    """The curves of fine-tuning runs (``LABEL=FOLDER`` or a folder each): validation RMSE per round, and the
    ``references`` (registered policies) on the same validation episodes; printed, and written as JSON and a figure
    if asked."""
    records, tuner, episodes = [], None, None
    for spec in specs:
        label, _, path = str(spec).rpartition("=")
        folder = agent_folder(path)
        meta = json.loads((folder / META_FILE).read_text())
        gf = meta.get("gradient_finetune")
        if gf is None:
            raise ValueError(f"{folder}: not a gradient fine-tuning run (its {META_FILE} has no 'gradient_finetune')")
        settings = {k: gf[k] for k in asdict(GradientConfig())}
        config = GradientConfig(**settings)
        run_episodes = (json.dumps(meta["env_kwargs"], sort_keys=True), config.validation_rows, config.duration)
        if episodes is not None and run_episodes != episodes:
            raise ValueError(f"{folder}: validated on other episodes than {records[0]['folder']}; report them apart")
        episodes = run_episodes
        log = gf["log"]
        total = meta.get("wall_time_s")
        recorded = round(float(total) - float(gf["wall_time_s"]), 1) if isinstance(total, (int, float)) else None
        start_s = _start_wall_time(meta.get("init_from"), recorded)
        records.append({
            "label": label or folder.name, "folder": str(path), "init_from": meta.get("init_from"),
            "settings": settings, "rounds": [e["round"] for e in log], "rmse": [e["rmse"] for e in log],
            "return": [e["return"] for e in log], "best_round": gf["best_round"], "wall_time_s": gf["wall_time_s"],
            "start_wall_time_s": start_s,
        })  # fmt: skip
        if tuner is None:
            tuner = Finetuner(folder, config)
    if tuner is None:
        raise ValueError("report: name at least one run folder")
    refs = {name: tuner.validate(name)[0] for name in references}
    print(f"{'run':28s} {'start (N)':>10s} {'best (N)':>9s} {'÷ start':>8s} {'best round':>10s} "
          f"{'tuning (min)':>12s} {'start (min)':>11s} {'total (min)':>11s}")  # fmt: skip
    for r in records:
        best = r["rmse"][r["rounds"].index(r["best_round"])]
        tuning, start = r["wall_time_s"] / 60.0, r["start_wall_time_s"]
        # the start's own training, where its folder records it (mrdamper train's OUT/clone; not a shipped agent)
        times = (f"{start / 60.0:11.1f} {tuning + start / 60.0:11.1f}" if start is not None
                 else f"{'':>11s} {'':>11s}")  # fmt: skip
        print(f"{r['label']:28s} {r['rmse'][0]:10.2f} {best:9.2f} {best / r['rmse'][0]:8.2f} {r['best_round']:>10d} "
              f"{tuning:12.1f} {times}")  # fmt: skip
    print("references on the same episodes: " + ", ".join(f"{k} {v:.2f} N" for k, v in refs.items()))
    out = {"runs": records, "references": refs, "validation": {
        "env_kwargs": json.loads(episodes[0]), "rows_per_env": episodes[1], "seed": VALIDATION_SEED,
        "metric": f"geometric-mean RMSE (N) after {SETTLE} s over the episodes"}}  # fmt: skip
    if json_path:
        from mr_env.results import write_json

        write_json(json_path, out)
    if plot:
        _plot(out, plot)
    return out


def _start_wall_time(init_from: str | None, recorded: float | None = None) -> float | None:
    """Seconds the start of a fine-tuning trained for, where its folder is a run that records them (``mrdamper
    train``'s ``OUT/clone``), or else ``recorded`` (what the fine-tuned agent's own record holds of its start: its
    total less the fine-tuning, for a run shipped without its clone); None for a shipped agent (its time belongs
    to its own recipe), or a folder gone with nothing recorded."""
    if not init_from:
        return None
    path = Path(init_from)
    meta_path = path / META_FILE
    if TRAINED in path.resolve().parents:
        return None
    if not meta_path.is_file():
        return recorded
    value = json.loads(meta_path.read_text()).get("wall_time_s")
    return float(value) if isinstance(value, (int, float)) else None


def _plot(data: dict[str, Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for r in data["runs"]:
        ax.plot(r["rounds"], r["rmse"], marker="o", ms=3, label=r["label"])
    for (name, value), style in zip(data["references"].items(), ("--", ":", "-."), strict=False):
        ax.axhline(value, color="k", ls=style, lw=1, label=f"{name} {value:.1f} N")
    ax.set_xlabel("round (0: the clone)")
    ax.set_ylabel("validation RMSE (N, geometric mean)")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def as_mix(value: dict[str, Any] | list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One configuration or a mix, as a mix."""
    return [dict(v) for v in value] if isinstance(value, list) else [dict(value)]


def _source(spec: str) -> Path:
    """An agent folder from a path or a shipped name."""
    path = Path(spec)
    return path if path.is_dir() else shipped_folder(spec)


def main(argv: list[str] | None = None) -> int:
    defaults = GradientConfig()
    p = argparse.ArgumentParser(
        prog="python -m agents.gradient_finetune",
        description=__doc__.split("\n\n")[0],
        epilog="Example: python -m agents.gradient_finetune --init-from dagger --out runs/dagger-mg --trust-pickle",
    )
    p.add_argument("--init-from", help="the agent to start from: a shipped name or an agent folder")
    p.add_argument("--out", help="the output agent folder")
    p.add_argument("--report", nargs="+", metavar="LABEL=FOLDER",
                   help="instead of training: the curves of these runs beside cascade, PID and the limit")  # fmt: skip
    p.add_argument("--json", help="with --report: write the curves as JSON")
    p.add_argument("--plot", help="with --report: draw them (PNG)")
    p.add_argument("--rounds", type=int, default=defaults.rounds, help=f"rounds (default {defaults.rounds})")
    p.add_argument("--eta", type=float, default=defaults.eta, help=f"action step per round (default {defaults.eta})")
    p.add_argument("--eta-final", type=float, default=None, help="the last round's step (linear; default: --eta)")
    p.add_argument("--rows", type=int, default=defaults.rows,
                   help=f"training episodes per env of the mix and round (default {defaults.rows})")  # fmt: skip
    p.add_argument("--epochs", type=int, default=defaults.epochs, help=f"regression passes (default {defaults.epochs})")
    p.add_argument("--batch-size", type=int, default=defaults.batch_size)
    p.add_argument("--learning-rate", type=float, default=defaults.learning_rate)
    p.add_argument("--normalize", choices=NORMALIZE, default=defaults.normalize,
                   help=f"scaling of each episode's gradient (default {defaults.normalize})")  # fmt: skip
    p.add_argument("--validation-rows", type=int, default=defaults.validation_rows,
                   help="held-out validation episodes per env of the mix")  # fmt: skip
    p.add_argument("--seed", type=int, default=defaults.seed)
    p.add_argument("--duration", type=float, default=None, help="episode length (s; default the agent's training mix)")
    p.add_argument("--env-kwargs", type=parse_env_kwargs, default=None,
                   help="the mix to train on instead of the agent's own: a mix name (e.g. model-mismatch: with "
                        "perturbed rigs), a JSON object or a list of them")  # fmt: skip
    p.add_argument("--threads", type=int, default=1, help="torch and BLAS threads (default 1)")
    p.add_argument("--trust-pickle", action="store_true", help="load the source agent's zip (pickle): agents you trust")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.report:
        try:
            report(args.report, args.json, args.plot)
        except ValueError as exc:
            p.error(str(exc))
        return 0
    if not args.init_from or not args.out:
        p.error("--init-from and --out are required (or --report to compare runs)")
    try:
        config = GradientConfig(
            args.rounds, args.eta, args.eta_final, args.rows, args.epochs, args.batch_size, args.learning_rate,
            args.normalize, args.validation_rows, args.seed, args.duration,
            None if args.env_kwargs is None else as_mix(args.env_kwargs),
        )  # fmt: skip
        tuner = Finetuner(_source(args.init_from), config, trust=args.trust_pickle)
    except ValueError as exc:
        p.error(str(exc))
    command = "python -m agents.gradient_finetune " + " ".join(sys.argv[1:] if argv is None else argv)
    result = run_finetuner(tuner, args.out, command, threads=args.threads, progress=not args.no_progress)
    for e in result["log"]:
        print(f"round {e['round']:3d}  eta {e['eta']:.3f}  validation RMSE {e['rmse']:.3f} N, return {e['return']:.6f}")
    print(f"best round {result['best_round']}: {args.out}")
    return 0


def run_finetuner(tuner: Finetuner, out: str | Path, command: str, threads: int = 1, progress: bool = True
                  ) -> dict[str, Any]:  # fmt: skip
    """``tuner.run`` with ``threads`` torch and BLAS threads (``mrdamper train``'s recipe chains it after the
    clone); returns its log."""
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(max(int(threads), 1))
    # the NumPy actor's matrix products: OpenBLAS threads beside other runs spin on shared cores (22 s a round with
    # one thread per run, about 3 min with two runs of two threads each on 2 cores)
    with threadpool_limits(max(int(threads), 1), user_api="blas"):
        return tuner.run(out, command, progress=progress)


if __name__ == "__main__":
    raise SystemExit(main())
