"""``mrdamper train``: an SB3 agent on the env's reward, on the native vector env.

    mrdamper train --algo sac --timesteps 200000 --out runs/sac
    mrdamper train --algo sac --residual cascade --out runs/residual-sac
    mrdamper train --algo ppo --timesteps 400000 --resume --out runs/ppo   # continue runs/ppo up to 400 k steps

Hyperparameters come from ``agents/hyperparams/<algo>.yml`` (rl-zoo3's format, keyed by env id) or
``--config`` (:mod:`agents.hyperparameters`); rl-zoo3's Python-string settings (``policy_kwargs``, ``normalize``)
are parsed, never evaluated (:func:`agents.hyperparameters.parse_setting`); the training env is
:func:`agents.envs.make_training_env` (random plant variation, reachable references, road motion, random
disturbances; ``--env-kwargs`` overrides). The control rate: ``--action-repeat k`` makes the agent act every k
env steps (the current, or the residual correction, is held), and ``--horizon H`` sets γ = exp(-k ts / H) for a
horizon of H seconds; ``--history h`` (rl-zoo3's ``frame_stack``) shows the agent its last h observations, for
the coil lag.

The output folder holds ``agent.zip``, ``vecnormalize.pkl`` (SB3's VecNormalize: observation statistics), ``agent.json``
(the exact command, seed, steps, wall time, library versions, the env's ts and spaces), ``actor.npz`` (the
actor's MLP and the observation statistics as arrays: the agent loads from it and ``agent.json`` without pickle;
``--resume`` loads the pickles and needs ``--trust-pickle``), ``evaluations.csv``
(the periodic evaluation: RMSE in N and return on fixed seeds), ``checkpoints/`` and, with tensorboard
installed, ``tb/``. Load the agent with :meth:`agents.policy.AgentPolicy.load` or ``mrdamper evaluate --agent
NAME=FOLDER``.

Every ``--checkpoint-freq`` agent steps, at the end, and on SIGTERM or Ctrl-C the run writes a checkpoint
(:mod:`agents.checkpoint`: model, VecNormalize statistics, replay buffer, random generators, evaluations); ``--resume``
continues from the newest complete one up to ``--timesteps`` agent steps in all.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import platform
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agents.actor import write_actor
from agents.checkpoint import (
    EVALUATIONS_FILE,
    EXCLUDE,
    REPLAY_FILE,
    RNG_FILE,
    GracefulStop,
    TrainingInterrupted,
    atomic_path,
    describe,
    latest_checkpoint,
    read_evaluations,
    read_state,
    restore_rng_states,
    resume_seed,
    write_checkpoint,
    write_evaluations,
)
from agents.folders import (
    META_FILE,
    MODEL_FILE,
    STATS_FILE,
    PickleTrustWarning,
    algorithm,
    refuse_untrusted,
    trained_env_id,
)
from agents.hyperparameters import (
    accepted_arguments,
    load_hyperparams,
    parse_setting,
    policy_class,
    split_hyperparams,
)
from agents.policy import BAND_KWARGS, AgentPolicy
from agents.preview import agent_preview
from agents.reward import RewardTransform
from mr_env import ENV_ID
from mr_env.rollout import episode_metrics, run_policy
from mr_env.safety import mask_credentials

#: the periodic evaluation's scenario (reachable reference: the RMSE is the controller's), on the training plant
EVAL_ENV_KWARGS = {"reference": "reachable", "excitation": "road", "duration": 0.5}


def zero_output_layer(model: Any) -> None:
    """Make the deterministic action of a fresh model exactly 0 (so a residual agent starts as its base)."""
    import torch

    policy = model.policy
    layers = []
    if hasattr(policy, "action_net"):  # PPO
        layers.append(policy.action_net)
    actor = getattr(model, "actor", None)
    if actor is not None and hasattr(actor, "mu"):
        mu = actor.mu
        layers.append(mu if isinstance(mu, torch.nn.Linear) else [m for m in mu if isinstance(m, torch.nn.Linear)][-1])
    actor_target = getattr(model, "actor_target", None)
    if actor_target is not None and hasattr(actor_target, "mu"):
        layers.append([m for m in actor_target.mu if isinstance(m, torch.nn.Linear)][-1])
    if not layers:
        raise ValueError(f"cannot find the action layer of {type(model).__name__}")
    with torch.no_grad():
        for layer in layers:
            layer.weight.zero_()
            layer.bias.zero_()


def evaluate_agent(policy: AgentPolicy, seeds: int, env_kwargs: dict[str, Any]) -> dict[str, float]:
    """RMSE (N, after 0.1 s) and return of ``policy`` on ``seeds`` fixed episodes (seeds 0 .. seeds-1)."""
    import gymnasium as gym

    import mr_env  # noqa: F401

    venv = gym.make_vec(ENV_ID, num_envs=seeds, **env_kwargs)
    rows = episode_metrics(run_policy(venv, policy), 0.1, venv.current_max)
    venv.close()
    return {k: float(np.mean([r[k] for r in rows])) for k in ("rmse", "return")}


def live_policy(model: Any, env: Any, residual_scale: float, action_repeat: int) -> AgentPolicy:
    """The model being trained as an :class:`AgentPolicy` (its present VecNormalize statistics, base, history)."""
    stats = _stats(env) or {"obs_rms": None, "clip_obs": 10.0, "epsilon": 1e-8}
    agent_env = getattr(env, "venv", env) if stats["obs_rms"] is not None else env
    h = agent_env.history
    return AgentPolicy(
        model, stats["obs_rms"], stats["clip_obs"], stats["epsilon"], agent_env.composer.base, residual_scale,
        action_repeat, history=h.length, history_stride=h.stride, history_encoding=h.encoding,
        history_rate="env" if agent_env.env_rate else "decision", preview=agent_env.preview,
    )  # fmt: skip


def _stats(venv: Any) -> dict[str, Any] | None:
    from stable_baselines3.common.vec_env import VecNormalize

    if not isinstance(venv, VecNormalize):
        return None
    return {"obs_rms": venv.obs_rms, "clip_obs": venv.clip_obs, "epsilon": venv.epsilon}


def resume_source(out: Path) -> tuple[Path, dict[str, Any]]:
    """(the folder a ``--resume`` of the run ``out`` starts from, its ``agent.json``): the newest complete
    checkpoint, or the run's own ``agent.zip`` if that is newer (a run of an older mrdamper train, without
    checkpoints); a ``ValueError`` that says what ``out`` holds if there is neither."""
    found: list[tuple[int, int, Path, dict[str, Any]]] = []
    checkpoint = latest_checkpoint(out)
    if checkpoint is not None:
        meta = json.loads((checkpoint / META_FILE).read_text())
        found.append((int(meta["timesteps"]), 1, checkpoint, meta))
    if (out / MODEL_FILE).is_file() and (out / META_FILE).is_file():
        meta = json.loads((out / META_FILE).read_text())
        found.append((int(meta.get("timesteps", 0)), 0, out, meta))
    if not found:
        raise ValueError(
            f"--resume: nothing to resume in {out} (no {MODEL_FILE} and no complete checkpoint): {describe(out)}"
        )
    _, _, folder, meta = max(found, key=lambda f: f[:2])
    return folder, meta


def init_source(folder: Path) -> dict[str, Any]:
    """The ``agent.json`` of the agent ``--init-from`` starts at; a ``ValueError`` unless it is a pure TD3 agent of
    this env's version."""
    path = Path(folder) / META_FILE
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"--init-from: {folder} is not an agent folder ({exc})") from None
    if not isinstance(meta, dict) or meta.get("algo") != "td3" or meta.get("residual", "none") != "none":
        raise ValueError(f"--init-from: {folder} must hold a pure TD3 agent (agent.json's algo td3, no residual)")
    if trained_env_id(meta) != ENV_ID:
        raise ValueError(f"--init-from: {folder} was trained on {trained_env_id(meta)}, not {ENV_ID}")
    return meta


def _torch_threads() -> int:
    import torch

    return int(torch.get_num_threads())


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
    }


def command_line(args: argparse.Namespace) -> str:
    """The ``mrdamper train`` command line that made ``args`` (what ``agent.json`` records), credentials masked."""
    argv = getattr(args, "_argv", None) or sys.argv[1:]
    command = "mrdamper " + " ".join(shlex.quote(a) for a in argv) if argv[:1] == ["train"] else "mrdamper train"
    return mask_credentials(command)  # agent.json never holds a password


def _every_configuration(args: argparse.Namespace, mix: list[dict] | None, extra: dict) -> tuple[Any, list | None]:
    """``args`` (a copy) and the ``mix`` (None: one configuration, ``args.env_kwargs``) with ``extra`` in every
    configuration."""
    mix = [{**c, **extra} for c in mix] if mix else None
    args = copy.copy(args)
    args.env_kwargs = mix if mix else {**args.env_kwargs, **extra}
    return args, mix


def _base_entries(env_kwargs: dict[str, Any]) -> int:
    """The env entries an agent's history takes in an env of ``env_kwargs``: the observation without the preview
    (the 8 of :data:`mr_env.env_config.OBS`, and the band's where the env has them), as the env's config counts them."""
    import gymnasium as gym

    env = gym.make(ENV_ID, **{k: v for k, v in env_kwargs.items() if k != "preview"})
    try:
        return int(env.unwrapped.config.obs_dim)
    finally:
        env.close()


def train(
    args: argparse.Namespace,
    overrides: dict[str, Any] | None = None,
    on_eval: Callable[[int, dict[str, float]], None] | None = None,
) -> tuple[Path, dict[str, float]]:
    """Train (or resume) one agent; returns the output folder and the final evaluation (RMSE N, return).

    ``overrides`` replace entries of the YAML's hyperparameters; ``on_eval(timesteps, metrics)`` is called
    after each periodic evaluation (a sweep reports to its trial there, and may raise to prune it)."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.envs import make_training_env, training_env_kwargs

    cls = algorithm(args.algo)
    if getattr(args, "threads", None):
        import torch
        from threadpoolctl import threadpool_limits

        torch.set_num_threads(args.threads)  # small MLPs: several runs on few cores oversubscribe otherwise
        threadpool_limits(args.threads, user_api="blas")  # NumPy's products too (the NumPy actor, the pretraining)
    previous: dict[str, Any] = {}
    if args.resume:  # the zip and VecNormalize's statistics are pickles
        refuse_untrusted(
            getattr(args, "trust_pickle", False), f"--resume: the run in {args.out} ({MODEL_FILE}, {STATS_FILE})",
            "--trust-pickle (mrdamper train --resume --trust-pickle)",
        )  # fmt: skip
    source = Path(args.out)  # where a resumed run's model, statistics and state come from
    if args.resume:
        # the run's own settings, whatever this command line says: the model was built for them
        source, previous = resume_source(Path(args.out))
        if previous.get("algo") != args.algo:
            raise ValueError(f"--resume: {args.out} holds a {previous.get('algo')} agent, not {args.algo}")
        if trained_env_id(previous) != ENV_ID:
            raise ValueError(
                f"--resume: {args.out} was trained on {trained_env_id(previous)}, whose observations differ from "
                f"{ENV_ID}'s: it cannot continue here; start a new run"
            )
        args = copy.copy(args)
        args.seed, args.n_envs = previous["seed"], previous["n_envs"]
        args.residual, args.residual_scale = previous["residual"], previous["residual_scale"]
        args.action_repeat, args.env_kwargs = previous["action_repeat"], previous["env_kwargs"]
        args.history = previous.get("history", 1)
        args.history_stride = previous.get("history_stride", 1)
        args.history_encoding = previous.get("history_encoding", "raw")
        args.reward = previous.get("reward", {}).get("kind", "env")
        args.reward_error_scale = previous.get("reward", {}).get("error_scale_N", 10.0)
        args.reward_gain = previous.get("reward", {}).get("gain", 1.0)
        args.preview_offsets = (agent_preview(previous) or (None,))[0]
        args.pretrain = "none"  # the demonstrations are not kept: a resumed run fine-tunes without the BC term
        if previous.get("history_rate", "decision") != "env":
            raise ValueError(f"--resume: {args.out} was trained before the env-rate history; train it anew")
    start = init_source(args.init_from) if getattr(args, "init_from", None) is not None else {}
    if start:  # the clone's observation and decision rate: its network was fitted to them
        args = copy.copy(args)
        args.action_repeat, args.history = start["action_repeat"], start.get("history", 1)
        args.history_stride = start.get("history_stride", 1)
        args.history_encoding = start.get("history_encoding", "raw")
        args.preview_offsets = (agent_preview(start) or (None,))[0]
        args.band_observation = start.get("band_observation")
    # --env-kwargs: one configuration (a JSON object), or a mix of them (a list) sharing the rows
    mix = [dict(c) for c in args.env_kwargs] if isinstance(args.env_kwargs, list) else None
    if getattr(args, "duration", None) is not None:  # --duration: every configuration's episodes
        args, mix = _every_configuration(args, mix, {"duration": args.duration})
    if getattr(args, "band_observation", None) is not None:  # --band-observation: the band entries in every env
        args, mix = _every_configuration(args, mix, {"band_observation": args.band_observation})
    preview = getattr(args, "preview_offsets", None) or None  # the agent's preview offsets (agents.preview)
    pretraining = getattr(args, "pretrain", "none")
    if pretraining == "mpc" and preview is None:
        raise ValueError(
            "--pretrain mpc needs --preview-offsets (e.g. 10,20,40,80,120,160,200): the teacher reads the env's "
            "preview, and an agent without its own preview input would have to guess what is coming"
        )
    # the agent's envs preview its offsets only (sparse: cheap); the mpc teacher's demonstrations the dense preview
    demo_preview: Any = None
    if preview is not None:
        from controllers.mpc import MPC_PREVIEW

        demo_preview = max(MPC_PREVIEW, max(preview)) if pretraining == "mpc" else list(preview)
        args, mix = _every_configuration(args, mix, {"preview": list(preview)})
    env_kwargs: Any = [training_env_kwargs(**c) for c in mix] if mix else training_env_kwargs(**args.env_kwargs)
    first = env_kwargs[0] if mix else env_kwargs  # the periodic evaluation runs on its plant
    hp = {**load_hyperparams(args.algo, args.config), **(overrides or {})}
    if getattr(args, "kl_coef", None) is not None:  # PPO's KL term to the clone (agents.ppo_kl), in the record too
        if hp.get("policy") != "KLActorCriticPolicy":
            raise ValueError(
                "--kl-coef weighs KLActorCriticPolicy's KL term: use --config agents/hyperparams/ppo-kl.yml"
            )
        hp["policy_kwargs"] = {**parse_setting(hp.get("policy_kwargs", {}), "policy_kwargs"), "kl_coef": args.kl_coef}
    ours, algo_kwargs = split_hyperparams(cls, hp, args.action_repeat * float(first.get("ts", 1e-4)))
    history = args.history if getattr(args, "history", None) is not None else int(ours.get("frame_stack", 1))
    n_envs = args.n_envs or int(ours.get("n_envs", 8))
    timesteps = args.timesteps if args.timesteps is not None else int(float(ours.get("n_timesteps", 1e5)))
    eval_kwargs = {**EVAL_ENV_KWARGS, "plant": first["plant"], **({"preview": list(preview)} if preview else {})}
    if "current_max" in first:
        eval_kwargs["current_max"] = first["current_max"]
    # the observation's opt-in band entries (mr_env.nominal_band): the agent's input needs them in every env it meets
    eval_kwargs.update({k: first[k] for k in BAND_KWARGS if first.get(k) is not None})
    reward = RewardTransform(
        getattr(args, "reward", "env"),
        getattr(args, "reward_error_scale", 10.0),
        gain=getattr(args, "reward_gain", 1.0),
    )
    if pretraining != "none" and args.residual != "none":
        raise ValueError("--pretrain is for pure agents: a residual agent starts as its base already")
    history_kw = {
        "history_stride": getattr(args, "history_stride", 1),
        "history_encoding": getattr(args, "history_encoding", "raw"),
    }
    env = make_training_env(
        n_envs, args.seed, args.residual, args.action_repeat, args.residual_scale, history, mix=mix, reward=reward,
        preview_input=preview, **history_kw, **({} if mix else env_kwargs),
    )  # fmt: skip
    ts = env.ts
    if args.horizon is not None:
        algo_kwargs["gamma"] = math.exp(-args.action_repeat * ts / args.horizon)
    out = Path(args.out)
    normalize = parse_setting(ours.get("normalize", False), "normalize")
    if isinstance(normalize, dict) and normalize.get("norm_reward", True) and "gamma" in algo_kwargs:
        normalize["gamma"] = float(algo_kwargs["gamma"])  # the return VecNormalize scales by is the agent's
    state: dict[str, Any] = {}
    if args.resume:
        if (source / STATS_FILE).is_file():
            env = VecNormalize.load(str(source / STATS_FILE), env)
        model = cls.load(source / MODEL_FILE, env=env, device="cpu")
        done = int(model.num_timesteps)
        # a checkpoint at the total whose run was killed before its final files: resuming only finishes it
        finished = (out / META_FILE).is_file() and json.loads((out / META_FILE).read_text())["timesteps"] >= done
        if timesteps <= done and finished:
            raise ValueError(
                f"--resume: {out} has trained {done} agent steps already and --timesteps {timesteps} is the run's "
                f"total: give a --timesteps above {done} to train on"
            )
        if source != out:
            state = read_state(source)
            if (source / REPLAY_FILE).is_file():
                model.load_replay_buffer(source / REPLAY_FILE)
        else:
            print(
                f"mrdamper train: resuming {out} from its {MODEL_FILE} (no checkpoint of this mrdamper train): "
                "no replay buffer and no random generators' states",
                file=sys.stderr,
            )
        env.seed(resume_seed(args.seed, done))  # new episodes, not the run's first ones again
    else:
        if normalize:
            env = VecNormalize(env, **(normalize if isinstance(normalize, dict) else {}))
        tb = None
        try:
            import tensorboard  # noqa: F401

            tb = str(out / "tb")
        except ImportError:
            pass
        if pretraining != "none" and args.algo == "td3":
            from agents.finetune import td3_bc_class

            cls = td3_bc_class()  # saves and loads as TD3
        if pretraining != "none" and "replay_buffer_class" in accepted_arguments(cls) and args.demo_ratio > 0:
            from agents.finetune import demo_replay_buffer_class

            algo_kwargs["replay_buffer_class"] = demo_replay_buffer_class()  # the demonstrations seed the learner
        if pretraining != "none" and not isinstance(env, VecNormalize):  # the demonstrations' statistics go here
            env = VecNormalize(env, norm_obs=True, norm_reward=False)
        policy = policy_class(ours.get("policy", "MlpPolicy"))
        model = cls(policy, env, seed=args.seed, device="cpu", verbose=0, tensorboard_log=tb, **algo_kwargs)
        if args.residual != "none":
            zero_output_layer(model)
    out.mkdir(parents=True, exist_ok=True)
    callbacks: list[Any] = []
    settings = None
    if pretraining != "none":
        from agents.finetune import make_callback
        from agents.pretrain import PretrainSettings, pretrain

        settings = PretrainSettings(
            expert=pretraining, iterations=args.pretrain_iterations, samples=args.pretrain_samples,
            epochs=args.pretrain_epochs,
        )  # fmt: skip
        demo_mix = [{**c, "preview": demo_preview} for c in mix] if mix and preview else mix
        demo_kwargs = {} if mix else {**env_kwargs, **({"preview": demo_preview} if preview else {})}
        demo_env = make_training_env(
            n_envs, args.seed + 100_003, "none", args.action_repeat, history=history, mix=demo_mix, expert=pretraining,
            reward=reward, preview_input=preview, **history_kw, **demo_kwargs,
        )  # fmt: skip

        def closed_loop(norm: Any) -> float:
            env.obs_rms.mean, env.obs_rms.var = norm.mean, norm.var
            return evaluate_agent(live_policy(model, env, args.residual_scale, args.action_repeat), 2, eval_kwargs)[
                "rmse"
            ]

        tic = time.time()
        if args.init_from is not None:  # the clone exists: its actor, and demonstrations around it
            from agents.finetune import init_actor
            from agents.pretrain import agent_actor, collect

            norm = init_actor(model, args.init_from)
            demos = collect(demo_env, agent_actor(model, norm), settings.samples, settings.beta, settings,
                            np.random.default_rng(args.seed), float(model.gamma))  # fmt: skip
        else:
            norm, demos = pretrain(model, demo_env, settings, args.seed, closed_loop, args.progress)
        demo_env.close()
        # the network was fitted to the demonstrations' statistics: keep them (and no running reward scale)
        env.obs_rms.mean, env.obs_rms.var, env.obs_rms.count = norm.mean, norm.var, float(len(demos))
        env.training = False
        if hasattr(model.policy, "set_reference"):  # PPO's KL term to the clone (agents.ppo_kl)
            model.policy.set_reference(float(model.ent_coef))
        if hasattr(getattr(model, "replay_buffer", None), "set_demonstrations"):
            model.replay_buffer.set_demonstrations(demos, args.demo_ratio)
        if hasattr(model, "set_demonstrations"):  # TD3+BC: the BC term inside the actor loss
            model.set_demonstrations(
                demos.obs, demos.labels, norm, args.td3bc_alpha, args.critic_warmup, args.bc_weight, args.bc_anneal
            )
        else:
            callbacks.append(
                make_callback(model, demos.obs, demos.labels, norm, args.critic_warmup, args.bc_weight, args.bc_anneal)
            )
        if args.critic_pretrain_steps:
            if not hasattr(model, "pretrain_critic"):
                raise ValueError("--critic-pretrain-steps: only TD3 (--algo td3) pretrains its critic offline")
            critic_log = model.pretrain_critic(
                args.critic_pretrain_steps, progress=args.progress, target=args.critic_pretrain_target
            )
        pretrain_time = time.time() - tic
    command = command_line(args)
    meta = {
        "algo": args.algo,
        "evaluation_env_kwargs": eval_kwargs,
        "command": previous.get("command") or command,
        "resumed_with": [*previous.get("resumed_with", []), command] if args.resume else [],
        "resumed_at_steps": [*previous.get("resumed_at_steps", []), int(model.num_timesteps)] if args.resume else [],
        "seed": args.seed,
        "n_envs": n_envs,
        "residual": args.residual,
        "residual_scale": args.residual_scale,
        "action_repeat": args.action_repeat,
        "history": history,
        "history_stride": history_kw["history_stride"],
        "history_encoding": history_kw["history_encoding"],
        "history_rate": "env",
        **({"preview": {"offsets": list(preview), "motion": True}} if preview else {}),
        **{k: eval_kwargs[k] for k in BAND_KWARGS if k in eval_kwargs},  # the opt-in band entries of its input
        "reward": reward.describe(),
        "ts": ts,
        "env_id": ENV_ID,
        "env_kwargs": env_kwargs,
        "env_observation_shape": [_base_entries(eval_kwargs)],
        "env_action_shape": [1],
        "hyperparameters": {k: (v if isinstance(v, (int, float, str, bool)) else repr(v)) for k, v in hp.items()},
        "gamma": float(model.gamma),
        "torch_threads": _torch_threads(),
        "versions": _versions(),
    }

    class Evaluation(BaseCallback):
        """Every ``eval_freq`` agent steps: RMSE and return on fixed seeds, to evaluations.csv and the logger."""

        def __init__(self) -> None:
            super().__init__()
            # a resumed run: the rows up to its checkpoint, and where the next evaluation falls
            self.rows = read_evaluations(source / EVALUATIONS_FILE) if args.resume else []
            self.next = int(state.get("evaluation_next", 0))

        def _on_training_start(self) -> None:
            self.num_timesteps = self.model.num_timesteps
            self._on_step()  # the starting point of the curve (after pretraining, or where a resumed run stood)

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next = self.num_timesteps + args.eval_freq
                policy = live_policy(self.model, env, args.residual_scale, args.action_repeat)
                m = evaluate_agent(policy, args.eval_seeds, eval_kwargs)
                self.logger.record("eval/rmse_N", m["rmse"])
                self.logger.record("eval/return", m["return"])
                self.rows.append({"timesteps": self.num_timesteps, **m})
                write_evaluations(out / EVALUATIONS_FILE, self.rows)
                if on_eval is not None:
                    on_eval(self.num_timesteps, m)
            return True

    evaluation, stop = Evaluation(), GracefulStop()
    tic = time.time()
    wall_before = float(previous.get("wall_time_s", 0.0))

    def wall_time() -> float:
        return round(time.time() - tic + wall_before + (pretrain_time if settings else 0.0), 1)

    def checkpoint() -> Path:
        return write_checkpoint(
            out, model, env, {**meta, "wall_time_s": wall_time()}, evaluation.rows,
            {"evaluation_next": evaluation.next, "wall_time_s": wall_time()}, args.keep_checkpoints,
        )  # fmt: skip

    class Checkpoints(BaseCallback):
        """A checkpoint at the first rollout start (after the last update) past every multiple of
        ``--checkpoint-freq`` agent steps; training stops at the next step after SIGTERM or SIGINT."""

        def _on_training_start(self) -> None:
            self.next = (self.model.num_timesteps // args.checkpoint_freq + 1) * args.checkpoint_freq

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps >= self.next:
                checkpoint()
                self.next = (self.model.num_timesteps // args.checkpoint_freq + 1) * args.checkpoint_freq

        def _on_step(self) -> bool:
            return stop.signum is None

    if start:  # what the clone cost counts in this agent's
        meta["init_from"] = {
            "folder": str(args.init_from), "command": start.get("command"), "wall_time_s": start.get("wall_time_s"),
            "cpu_time_s": start.get("cpu_time_s"),
        }  # fmt: skip
    if settings is not None:
        meta["pretraining"] = {
            **settings.describe(), "wall_time_s": round(pretrain_time, 1), "critic_warmup": args.critic_warmup,
            "bc_weight": args.bc_weight, "bc_anneal": args.bc_anneal, "demo_ratio": args.demo_ratio,
            "critic_pretrain_steps": args.critic_pretrain_steps, "critic_pretrain_target": args.critic_pretrain_target,
            **({"critic_pretrain_loss": critic_log} if args.critic_pretrain_steps else {}),
            **({"td3bc_alpha": args.td3bc_alpha} if args.algo == "td3" else {}),
        }  # fmt: skip
    if args.resume and (source / RNG_FILE).is_file():
        import pickle

        with (source / RNG_FILE).open("rb") as f:
            restore_rng_states(pickle.load(f), model)
    with stop:
        model.learn(  # timesteps 0 (pretraining only): the periodic evaluation's first row
            max(timesteps - int(model.num_timesteps), 0) if args.resume else timesteps,  # --timesteps: the total
            callback=CallbackList([evaluation, Checkpoints(), *callbacks]),
            progress_bar=args.progress,
            reset_num_timesteps=not args.resume,
        )
        last = checkpoint()  # the end's, or the one a signal asked for
    if stop.signum is not None and model.num_timesteps < timesteps:
        env.close()
        interrupted = TrainingInterrupted(stop.signum, model.num_timesteps, last)
        print(interrupted, file=sys.stderr, flush=True)
        raise interrupted
    meta["timesteps"] = int(model.num_timesteps)
    meta["wall_time_s"] = wall_time()
    # the process's CPU time (s, with a resumed run's before it): the cost where the wall time counts other jobs
    meta["cpu_time_s"] = round(time.process_time() + float(previous.get("cpu_time_s", 0.0)), 1)
    if start:  # the whole recipe's: the clone's training and this run's
        meta["wall_time_total_s"] = round(meta["wall_time_s"] + float(start.get("wall_time_s") or 0.0), 1)
    with atomic_path(out / MODEL_FILE) as tmp:  # TD3+BC's demonstrations stay out of the zip
        model.save(tmp, exclude=[a for a in EXCLUDE if hasattr(model, a)])
    stats = _stats(env)
    if stats is not None:
        with atomic_path(out / STATS_FILE) as tmp:
            env.save(str(tmp))
    with atomic_path(out / META_FILE) as tmp:
        tmp.write_text(json.dumps(meta, indent=1) + "\n")
    # the deterministic actor as NumPy arrays: evaluating the agent then needs neither torch nor SB3
    write_actor(out, model, **(stats or {}))
    import warnings

    import gymnasium as gym

    probe = gym.make(ENV_ID, **eval_kwargs)
    with warnings.catch_warnings():  # the folder this run wrote a moment ago (without actor.npz: CrossQ, RecurrentPPO)
        warnings.simplefilter("ignore", PickleTrustWarning)
        loaded = AgentPolicy.load(out, probe, trust=True)
    final = evaluate_agent(loaded, args.eval_seeds, eval_kwargs)
    probe.close()
    print(
        f"{args.algo}: {meta['timesteps']} steps in {meta['wall_time_s']:.0f} s; "
        f"evaluation RMSE {final['rmse']:.1f} N, return {final['return']:.2f}; wrote {out}"
    )
    env.close()
    return out, final
