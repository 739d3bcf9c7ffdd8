"""The ``mrdamper train`` command line: its options, their checks and the default recipe.

    mrdamper train --out runs/mine                                   # the default recipe (RECIPE)
    mrdamper train --gradient-rounds 0 --out runs/clone              # the recipe's clone alone (no RL)
    mrdamper train --algo sac --timesteps 200000 --out runs/sac      # an algorithm of one's own choice

The training itself is :func:`agents.train.train`; this module turns a command line into its settings:
:func:`add_arguments` (``mrdamper train``'s options; :func:`add_training_arguments` the ones ``mrdamper sweep``
shares), :func:`resolve_defaults` (without ``--algo``, :data:`RECIPE`) and :func:`check_training_arguments` (a
clear error for each setting out of range). With ``--gradient-rounds N`` (the recipe's: 12) the trained agent goes to
``OUT/clone`` and :mod:`agents.gradient_finetune` then trains it N rounds on the reward into ``OUT``: one command for
the whole recipe.
"""

from __future__ import annotations

import argparse
import copy
import math
import warnings
from pathlib import Path
from typing import Any

from agents.envs import parse_env_kwargs
from agents.folders import ALGORITHMS, MODEL_FILE, STATS_FILE, PickleTrustWarning
from agents.hyperparameters import HYPERPARAMS, parse_override
from agents.pretrain import EXPERTS
from agents.preview import parse_offsets
from agents.residual import DEFAULT_RESIDUAL_SCALE, RESIDUAL_BASES
from agents.reward import REWARD_KINDS
from agents.train import command_line, train
from mr_env.observation import ENCODINGS

#: what ``mrdamper train`` trains without ``--algo`` (and without ``--residual``): the best pure-agent recipe measured
#: on v1 (docs/rl.md: the shipped ``dagger``'s clone, behaviour cloning + 5 DAgger rounds on the cascade, 16 samples
#: of history at 10 kHz, both plants, reachable and the paper's references, then 12 rounds on the reward along the
#: identified model's action gradient, :data:`GRADIENT_RECIPE`); each setting given on the command line replaces its
#: value here
RECIPE: dict[str, Any] = {
    "algo": "td3", "config": HYPERPARAMS / "td3-bc.yml", "pretrain": "cascade", "pretrain_iterations": 5,
    "pretrain_epochs": 3, "action_repeat": 1, "history": 16, "history_encoding": "diff", "timesteps": 0,
    "env_kwargs": "coverage", "gradient_rounds": 12,
}  # fmt: skip
#: the recipe's fine-tuning rollouts where it trains on its own mix (no ``--env-kwargs``): ``coverage`` with its
#: sine-reference episodes on the road half the time (:data:`agents.envs.TRAINING_MIXES`), measured better than the
#: clone's own mix in docs/rl.md (0.97× over 3 seeds, and 0.81× the clones against 0.84×); with ``--env-kwargs`` the
#: fine-tuning rolls out that mix, as any run with ``--gradient-rounds`` does without ``--gradient-env-kwargs``
RECIPE_GRADIENT_MIX = "coverage-road"
#: the same settings' defaults with ``--algo`` (a run of one's own: nothing added)
PLAIN_DEFAULTS: dict[str, Any] = {
    "pretrain": "none", "pretrain_iterations": 4, "pretrain_epochs": 2, "action_repeat": 5, "history_encoding": "raw",
    "env_kwargs": {}, "gradient_rounds": 0,
}  # fmt: skip
#: the step schedule and rollouts of ``--gradient-rounds`` (:class:`agents.gradient_finetune.GradientConfig`'s
#: fields): 32 episodes per configuration, each as long as ``mrdamper evaluate``'s (1.5 s), measured best in
#: docs/rl.md (0.84× the clones over 3 seeds, against 0.90× with the shipped ``dagger-mg``'s 16 episodes of the
#: mix's 0.5 s); ``--gradient-rows`` and ``--gradient-duration`` replace them (``agents.preview_recipe`` keeps the
#: shipped ``preview``'s 16 and 0.5 s)
GRADIENT_RECIPE: dict[str, Any] = {"eta": 0.05, "eta_final": 0.02, "rows": 32, "duration": 1.5}
#: where ``--gradient-rounds`` leaves the agent it starts from, inside ``--out``
CLONE_FOLDER = "clone"


def resolve_defaults(args: argparse.Namespace) -> argparse.Namespace:
    """Fill the settings the command line left out (None): :data:`RECIPE`'s without ``--algo`` (TD3, with a
    residual base the plain defaults), else :data:`PLAIN_DEFAULTS`. Returns ``args``, changed in place."""
    recipe = getattr(args, "algo", None) is None and getattr(args, "residual", "none") == "none"
    own_mix = getattr(args, "env_kwargs", None) is None  # the recipe's mix: its fine-tuning rolls out its own variant
    if getattr(args, "resume", False) and getattr(args, "gradient_rounds", None) is None:
        args.gradient_rounds = 0  # a resumed run continues its own training; fine-tune it on its own afterwards
    if getattr(args, "algo", None) is None:
        args.algo = "td3"
    for name, value in (RECIPE if recipe else PLAIN_DEFAULTS).items():
        if getattr(args, name, None) is None:
            setattr(args, name, parse_env_kwargs(value) if name == "env_kwargs" and isinstance(value, str) else value)
    for name, value in PLAIN_DEFAULTS.items():  # what the recipe leaves (a residual run without --algo)
        if getattr(args, name, None) is None:
            setattr(args, name, value)
    rollouts = getattr(args, "gradient_env_kwargs", None)
    if recipe and own_mix and getattr(args, "gradient_rounds", 0) and rollouts is None:
        args.gradient_env_kwargs = parse_env_kwargs(RECIPE_GRADIENT_MIX)
    return args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--algo",
        type=str.lower,
        choices=ALGORITHMS,
        help="the algorithm; without it, the default recipe (agents.train_cli.RECIPE: TD3 cloned from the cascade "
        "with DAgger, 16 samples of history at 10 kHz, both plants, then 12 rounds on the reward along the model's "
        "action gradient; 10–25 min on 2 cores)",
    )
    parser.add_argument("--config", type=Path, help="rl-zoo3 hyperparameter YAML (default agents/hyperparams/ALGO.yml)")
    parser.add_argument(
        "--hyperparams",
        nargs="+",
        type=_override,
        default=[],
        metavar="KEY:VALUE",
        help="replace the YAML's entries, as rl-zoo3's --hyperparams (e.g. learning_rate:3e-4 n_epochs:10; values "
        "read as YAML; agent.json records them)",
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its newest complete checkpoint, up to --timesteps steps in all (loads its "
        "pickles: needs --trust-pickle)",
    )
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help=f"let --resume load {MODEL_FILE} and {STATS_FILE} (pickle: runs the code they carry; for runs you trust)",
    )
    parser.add_argument(
        "--gradient-rounds",
        type=int,
        help="then train the agent this many rounds on the reward along the identified model's action gradient "
        f"(agents.gradient_finetune: η {GRADIENT_RECIPE['eta']} → {GRADIENT_RECIPE['eta_final']}; pure or "
        f"residual TD3 agents); the agent trained first stays in OUT/{CLONE_FOLDER}, the fine-tuned one (its best "
        "round) is OUT (default 0; the default recipe's: 12; about 15 min on 2 cores)",
    )
    parser.add_argument(
        "--gradient-rows",
        type=int,
        help=f"episodes per configuration in each round of --gradient-rounds (default {GRADIENT_RECIPE['rows']})",
    )
    parser.add_argument(
        "--gradient-duration",
        type=float,
        help="episode length of --gradient-rounds' rollouts, s (default "
        f"{GRADIENT_RECIPE['duration']:g}, as long as mrdamper evaluate's)",
    )
    parser.add_argument(
        "--gradient-env-kwargs",
        type=parse_env_kwargs,
        help="the mix --gradient-rounds rolls out instead of the agent's own (--env-kwargs'): a mix name (e.g. "
        "coverage-road: the sine reference on the road half the time), a JSON object or a list of them; the "
        f"agent's band entries and episode length carry over (default: the agent's own mix; the recipe's on its own "
        f"mix: {RECIPE_GRADIENT_MIX})",
    )
    add_training_arguments(parser)


def add_training_arguments(parser: argparse.ArgumentParser) -> None:
    """The settings of one training run that ``mrdamper sweep`` shares."""
    parser.add_argument("--residual", default="none", choices=RESIDUAL_BASES, help="base policy of a residual agent")
    parser.add_argument(
        "--residual-scale", type=float, default=DEFAULT_RESIDUAL_SCALE, help="bound of the residual correction"
    )
    parser.add_argument(
        "--timesteps",
        type=int,
        help="the run's agent steps in all, a resumed run's included (default: the YAML's n_timesteps)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the run (default 0)")
    parser.add_argument("--n-envs", type=int, help="rows of the vector env (default: the YAML's n_envs)")
    parser.add_argument(
        "--action-repeat", type=int, help="env steps per agent action (default 5; the default recipe's: 1)"
    )
    parser.add_argument("--horizon", type=float, help="set γ for a horizon of this many seconds (e.g. 0.02)")
    parser.add_argument(
        "--history", type=int, help="observations the agent sees at once (default: the YAML's frame_stack, or 1)"
    )
    parser.add_argument(
        "--history-stride", type=int, default=1, help="env steps between two observations of the history (default 1)"
    )
    parser.add_argument(
        "--history-encoding",
        choices=ENCODINGS,
        help="'raw' observations (default), or 'diff': the newest and the differences between successive ones "
        "(the default recipe's)",
    )
    parser.add_argument(
        "--reward",
        choices=REWARD_KINDS,
        default="env",
        help="training reward transform (agents.reward): the env's, 'scale' -(e/e0)^2, 'log' -log(1+(e/e0)^2)",
    )
    parser.add_argument("--reward-error-scale", type=float, default=10.0, help="e0 of --reward, in N (default 10)")
    parser.add_argument(
        "--reward-gain", type=float, default=1.0, help="factor on the training reward (e.g. 1 - γ; default 1)"
    )
    parser.add_argument(
        "--pretrain",
        choices=("none", *EXPERTS),
        help="behaviour cloning + DAgger on this expert's labels before RL (agents.pretrain; default none, the "
        "default recipe's: cascade; mpc, which reads the dense preview of its demonstration env, needs "
        "--preview-offsets)",
    )
    parser.add_argument(
        "--preview-offsets",
        type=_offsets,
        help="opt-in preview: the env's preview at these offsets (comma-separated samples ahead, e.g. "
        "10,20,40,80,120,160,200) appended once to the agent's history (agents.preview); the agent then runs in an "
        "env made with preview=OFFSETS (default: none, the agent reads only what the rig measures)",
    )
    parser.add_argument(
        "--band-observation",
        choices=("nominal",),
        help="opt-in band entries in every training env (band_observation='nominal': the reachable band as the "
        "nominal identified model gives it on the measured motion, mr_env.nominal_band; never the plant stepped's); "
        "the agent then runs in envs made with them (default: none)",
    )
    parser.add_argument(
        "--pretrain-iterations", type=int, help="DAgger rounds after the first fit (default 4; the recipe's: 5)"
    )
    parser.add_argument("--pretrain-samples", type=int, default=300_000, help="agent decisions collected per round")
    parser.add_argument(
        "--pretrain-epochs", type=int, help="passes over the aggregate per round (default 2; the recipe's: 3)"
    )
    parser.add_argument(
        "--critic-warmup", type=int, default=0, help="steps of fine-tuning with the pretrained actor frozen"
    )
    parser.add_argument("--bc-weight", type=float, default=1.0, help="weight of the BC term in fine-tuning")
    parser.add_argument(
        "--bc-anneal", type=int, default=0, help="steps after the warm-up over which it anneals to 0 (0: constant)"
    )
    parser.add_argument(
        "--td3bc-alpha", type=float, default=2.5, help="TD3+BC's α: the Q term's weight against the BC term's"
    )
    parser.add_argument(
        "--kl-coef",
        type=float,
        help="PPO with policy KLActorCriticPolicy (agents/hyperparams/ppo-kl.yml): the weight of its KL term to the "
        "clone (default: the YAML's policy_kwargs)",
    )
    parser.add_argument(
        "--demo-ratio",
        type=float,
        default=0.5,
        help="share of every off-policy batch drawn from the pretraining's transitions (RLPD: 0.5; 0: none)",
    )
    parser.add_argument(
        "--critic-pretrain-steps",
        type=int,
        default=0,
        help="TD3: critic updates on the demonstrations, actor frozen, before the first step online (default 0)",
    )
    parser.add_argument(
        "--critic-pretrain-target",
        choices=("td", "returns"),
        default="td",
        help="what the critic pretrains on: TD targets (default) or the demonstrations' Monte Carlo returns",
    )
    parser.add_argument(
        "--init-from",
        type=Path,
        help="fine-tune the pure TD3 agent in this folder (its actor.npz, no pickle) instead of cloning anew; "
        "--pretrain names the expert whose demonstrations seed the learner",
    )
    parser.add_argument(
        "--duration", type=float, help="episode length of every training configuration, s (default: theirs, 0.5 s)"
    )
    parser.add_argument(
        "--env-kwargs",
        type=parse_env_kwargs,
        help="JSON overrides of the training env; a list of objects is a mix sharing the rows; or a named mix: "
        "coverage (both plants, reachable and the paper's sine references; the default recipe's), rig-mismatch "
        "(rigs, perturbed rigs)",
    )
    parser.add_argument("--eval-freq", type=int, default=20000, help="agent steps between evaluations")
    parser.add_argument("--eval-seeds", type=int, default=2, help="episodes per evaluation (fixed seeds)")
    parser.add_argument("--checkpoint-freq", type=int, default=50000, help="agent steps between checkpoints")
    parser.add_argument("--keep-checkpoints", type=int, default=2, help="newest checkpoints kept (default 2; 0: all)")
    parser.add_argument(
        "--threads",
        type=int,
        help="torch CPU threads (default: torch's own, one per core); 1 when several runs share the cores",
    )
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")


def _override(text: str) -> tuple[str, Any]:
    try:
        return parse_override(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _offsets(text: str) -> list[int]:
    try:
        return parse_offsets(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def check_training_arguments(args: argparse.Namespace) -> None:
    """``SystemExit`` with a clear message for out-of-range settings."""
    for name in ("timesteps", "n_envs", "eval_seeds", "history", "threads", "history_stride", "checkpoint_freq"):
        value = getattr(args, name)
        least = 0 if name == "timesteps" and args.pretrain != "none" else 1  # pretraining alone: 0 RL steps
        if value is not None and value < least:
            raise SystemExit(f"--{name.replace('_', '-')} must be at least {least}")
    for name in ("pretrain_iterations", "critic_warmup", "bc_anneal", "keep_checkpoints", "critic_pretrain_steps"):
        if getattr(args, name) < 0:
            raise SystemExit(f"--{name.replace('_', '-')} must be at least 0")
    for name in ("pretrain_samples", "pretrain_epochs"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be at least 1")
    if not (args.bc_weight >= 0 and math.isfinite(args.bc_weight)):
        raise SystemExit("--bc-weight must be a finite number >= 0")
    if args.horizon is not None and not args.horizon > 0:
        raise SystemExit("--horizon must be a positive number of seconds")
    kl = getattr(args, "kl_coef", None)
    if kl is not None and not (math.isfinite(kl) and kl >= 0):
        raise SystemExit(f"--kl-coef must be a finite number >= 0, got {kl}")
    if not 0.0 <= args.demo_ratio <= 1.0:
        raise SystemExit(f"--demo-ratio must lie in [0, 1], got {args.demo_ratio}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise SystemExit(f"--duration must be a positive number of seconds, got {args.duration}")
    if args.init_from is not None and (args.pretrain == "none" or getattr(args, "resume", False)):
        raise SystemExit("--init-from needs --pretrain EXPERT (its demonstrations seed the learner), not --resume")
    if args.critic_pretrain_steps and args.pretrain == "none":
        raise SystemExit("--critic-pretrain-steps needs --pretrain: the critic pretrains on its demonstrations")
    rounds = getattr(args, "gradient_rounds", 0) or 0
    if rounds < 0:
        raise SystemExit(f"--gradient-rounds must be at least 0, got {rounds}")
    if rounds and args.algo != "td3":
        raise SystemExit(f"--gradient-rounds fine-tunes a TD3 actor (--algo td3), not {args.algo}'s")
    rows, duration = getattr(args, "gradient_rows", None), getattr(args, "gradient_duration", None)
    if rows is not None and rows < 1:
        raise SystemExit(f"--gradient-rows must be a whole number >= 1, got {rows}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise SystemExit(f"--gradient-duration must be a positive number of seconds, got {duration}")
    if (rows is not None or duration is not None or getattr(args, "gradient_env_kwargs", None)) and not rounds:
        raise SystemExit(
            "--gradient-rows, --gradient-duration and --gradient-env-kwargs set --gradient-rounds' rollouts: give it "
            "rounds"
        )
    if rounds and getattr(args, "resume", False):
        raise SystemExit("--gradient-rounds does not go with --resume: resume the run, then fine-tune it with "
                         "python -m agents.gradient_finetune --init-from OUT")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    resolve_defaults(args)
    check_training_arguments(args)
    try:
        if args.gradient_rounds:
            train_then_finetune(args)
        else:
            train(args, overrides=dict(args.hyperparams))
    except ValueError as exc:
        raise SystemExit(f"mrdamper train: {exc}") from None
    return 0


def train_then_finetune(args: argparse.Namespace) -> Path:
    """Train the agent ``args`` describe into ``OUT/clone``, then ``args.gradient_rounds`` rounds of
    :mod:`agents.gradient_finetune` from it into ``OUT`` (the same seed and threads); returns ``OUT``."""
    from agents.gradient_finetune import Finetuner, GradientConfig, as_mix, run_finetuner

    out = Path(args.out)
    first = copy.copy(args)
    first.out = out / CLONE_FOLDER
    train(first, overrides=dict(args.hyperparams))
    given = {"rows": args.gradient_rows, "duration": args.gradient_duration}
    recipe = {**GRADIENT_RECIPE, **{k: v for k, v in given.items() if v is not None}}
    mix = getattr(args, "gradient_env_kwargs", None)
    config = GradientConfig(
        rounds=args.gradient_rounds, seed=args.seed, env_kwargs=None if mix is None else as_mix(mix), **recipe
    )
    with warnings.catch_warnings():  # its pickle is the run this command has just written
        warnings.simplefilter("ignore", PickleTrustWarning)
        tuner = Finetuner(first.out, config, trust=True)
        run_finetuner(tuner, out, command_line(args), threads=args.threads or 1, progress=args.progress)
    return out
