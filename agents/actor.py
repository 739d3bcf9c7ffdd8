"""An SB3 MLP policy's deterministic actor in NumPy: :func:`numpy_actor` (from a live model), :func:`write_actor`
and :func:`read_actor` (an agent folder's ``actor.npz``, read without pickle), so an agent's deterministic actions
need neither torch nor Stable-Baselines3."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from agents.folders import ACTOR_FILE, MODEL_FILE, TRUST_HINT

ACTOR_FORMAT = 1


def module_layers(modules: Any) -> list[tuple[str, Any]] | None:
    """An ``nn.Sequential`` (or a list of modules) of Linear / ReLU / Tanh / Identity / Flatten layers as NumPy
    steps; None if it holds anything else."""
    import torch.nn as nn

    steps: list[tuple[str, Any]] = []
    for m in modules:
        if isinstance(m, nn.Linear):
            w = m.weight.detach().numpy().astype(np.float32).T.copy()
            b = None if m.bias is None else m.bias.detach().numpy().astype(np.float32).copy()
            steps.append(("linear", (w, b)))
        elif isinstance(m, nn.ReLU):
            steps.append(("relu", None))
        elif isinstance(m, nn.Tanh):
            steps.append(("tanh", None))
        elif isinstance(m, nn.Sequential):
            inner = module_layers(m)
            if inner is None:
                return None
            steps += inner
        elif not isinstance(m, (nn.Identity, nn.Flatten)):
            return None
    return steps


def _actor_steps(model: Any) -> tuple[list[tuple[str, Any]], bool] | None:
    """:func:`numpy_actor`'s layers of ``model`` and whether its output is clipped, or None."""
    try:
        import torch.nn as nn
    except ImportError:
        return None
    policy = getattr(model, "policy", None)
    name = type(model).__name__
    actor = getattr(model, "actor", None)
    if actor is not None and isinstance(getattr(actor, "mu", None), nn.Sequential):  # TD3: the actor's own tanh
        if getattr(actor, "features_extractor", None) is not None and list(actor.features_extractor.parameters()):
            return None
        steps = module_layers(actor.mu)
        clip = False
    elif actor is not None and hasattr(actor, "latent_pi") and isinstance(getattr(actor, "mu", None), nn.Linear):
        if list(actor.features_extractor.parameters()) or getattr(actor, "use_sde", False):
            return None
        steps = module_layers([actor.latent_pi, actor.mu, nn.Tanh()])  # SAC, TQC: tanh of the Gaussian's mean
        clip = False
    elif name == "PPO" and hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):
        if list(policy.features_extractor.parameters()) or getattr(policy, "use_sde", False):
            return None
        steps = module_layers([policy.mlp_extractor.policy_net, policy.action_net])
        clip = True  # SB3 clips PPO's Gaussian mean to the action space
    else:
        return None
    if steps is None:
        return None
    return steps, clip


def act_function(steps: list[tuple[str, Any]], clip: bool) -> Any:
    """The NumPy forward pass of an actor's layers ``steps`` (float32), clipped to [-1, 1] if ``clip``."""

    def act(obs: np.ndarray) -> np.ndarray:
        h = np.asarray(obs, dtype=np.float32)
        for kind, params in steps:
            if kind == "linear":
                h = h @ params[0]
                if params[1] is not None:
                    h += params[1]
            elif kind == "relu":
                np.maximum(h, 0.0, out=h)
            else:
                np.tanh(h, out=h)
        return np.clip(h, -1.0, 1.0) if clip else h

    return act


def numpy_actor(model: Any) -> Any | None:
    """The deterministic action of an SB3 MLP policy (TD3, SAC, TQC, PPO on a flat Box) as a NumPy function of
    normalised observations (n, d) -> (n, 1), the same numbers as ``model.predict(obs, deterministic=True)`` to
    float32 rounding without torch's per-call overhead; None for what it does not cover (CrossQ's batch
    renormalisation, recurrent policies, a feature extractor with parameters)."""
    found = _actor_steps(model)
    return None if found is None else act_function(*found)


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_actor(folder: str | Path, model: Any, obs_rms: Any | None = None, clip_obs: float = 10.0,
                epsilon: float = 1e-8) -> Path | None:  # fmt: skip
    """Write :data:`ACTOR_FILE` in ``folder`` (beside its :data:`MODEL_FILE`, which must be written first): the
    actor's layers as float32 arrays (:func:`numpy_actor`'s) and VecNormalize's observation statistics, with the
    zip's SHA-256 so that a file left beside a replaced zip is not used. Returns its path, or None (nothing
    written, a previous file removed) for a model :func:`numpy_actor` does not cover."""
    folder = Path(folder)
    path = folder / ACTOR_FILE
    found = _actor_steps(model)
    if found is None:
        path.unlink(missing_ok=True)
        return None
    steps, clip = found
    arrays: dict[str, Any] = {
        "format": np.array(ACTOR_FORMAT),
        "zip_sha256": np.array(_sha256(folder / MODEL_FILE)),
        "kinds": np.array([kind for kind, _ in steps]),
        "clip": np.array(bool(clip)),
        "clip_obs": np.array(float(clip_obs)),
        "epsilon": np.array(float(epsilon)),
    }
    for j, (kind, params) in enumerate(steps):
        if kind == "linear":
            arrays[f"w{j}"] = params[0]
            if params[1] is not None:
                arrays[f"b{j}"] = params[1]
    if obs_rms is not None:
        arrays["obs_mean"], arrays["obs_var"] = np.asarray(obs_rms.mean), np.asarray(obs_rms.var)
    with path.open("wb") as f:
        np.savez(f, **arrays)
    return path


class ObsStats:
    """VecNormalize's observation statistics as read from an :data:`ACTOR_FILE`: ``mean``, ``var``."""

    def __init__(self, mean: np.ndarray, var: np.ndarray) -> None:
        self.mean, self.var = mean, var


def read_actor(folder: str | Path, trust: bool = False) -> tuple[Any, ObsStats | None, float, float] | None:
    """The folder's :data:`ACTOR_FILE` as ``(act, obs_rms, clip_obs, epsilon)`` (``act`` as :func:`numpy_actor`'s),
    read without pickle (:func:`mr_env.safety.read_npz`); None if there is none. A file written for another zip
    than the folder's is a ``ValueError``, or with ``trust`` (the zip may then be loaded instead) None and a
    warning. A file that is not an actor file is a ``ValueError`` that says so."""
    found = read_actor_layers(folder, trust)
    if found is None:
        return None
    steps, clip, stats, clip_obs, epsilon = found
    return act_function(steps, clip), stats, clip_obs, epsilon


def read_actor_layers(
    folder: str | Path, trust: bool = False
) -> tuple[list[tuple[str, Any]], bool, ObsStats | None, float, float] | None:
    """:func:`read_actor`'s file as its layers: ``(steps, clip, obs_rms, clip_obs, epsilon)``, ``steps`` a list of
    ``("linear", (w (in, out), b))``, ``("relu", None)`` or ``("tanh", None)``."""
    from mr_env.safety import read_npz

    folder = Path(folder)
    path = folder / ACTOR_FILE
    if not path.is_file():
        return None
    try:
        d = read_npz(path)
        if int(d["format"]) != ACTOR_FORMAT:
            raise ValueError(f"format {int(d['format'])}, this version reads {ACTOR_FORMAT}")
        steps: list[tuple[str, Any]] = []
        for j, kind in enumerate(d["kinds"].tolist()):
            if kind == "linear":
                w, b = d[f"w{j}"], d.get(f"b{j}")
                if w.dtype != np.float32 or w.ndim != 2 or (b is not None and b.shape != (w.shape[1],)):
                    raise ValueError(f"layer {j}: weights {w.dtype} {w.shape}, bias {None if b is None else b.shape}")
                steps.append((kind, (w, b)))
            elif kind in ("relu", "tanh"):
                steps.append((kind, None))
            else:
                raise ValueError(f"layer {j}: unknown kind {kind!r} (linear, relu, tanh)")
        dims = [p[0].shape for k, p in steps if k == "linear"]
        if not dims or any(a[1] != b[0] for a, b in zip(dims[:-1], dims[1:], strict=True)):
            raise ValueError(f"layer shapes {dims} do not chain")
        stats = ObsStats(d["obs_mean"], d["obs_var"]) if "obs_mean" in d else None
        if stats is not None and not (stats.mean.shape == stats.var.shape == (dims[0][0],)):
            raise ValueError(f"observation statistics {stats.mean.shape}, {stats.var.shape} for {dims[0][0]} inputs")
        digest, clip = str(d["zip_sha256"]), bool(d["clip"])
        clip_obs, epsilon = float(d["clip_obs"]), float(d["epsilon"])
    except (OSError, ValueError, KeyError, TypeError, EOFError) as exc:
        raise ValueError(
            f"{path} is not an actor file ({exc}); rewrite it from the folder's {MODEL_FILE} with "
            f"python -m agents.ship --actor-files --trust-pickle {folder} (or delete it and load the zip with "
            f"{TRUST_HINT})"
        ) from None
    if (folder / MODEL_FILE).is_file() and digest != _sha256(folder / MODEL_FILE):
        rewrite = f"rewrite it with python -m agents.ship --actor-files --trust-pickle {folder}"
        if not trust:
            raise ValueError(
                f"{path} was written for another {MODEL_FILE} than the folder's: refused ({rewrite}, or load the "
                f"zip instead with {TRUST_HINT})"
            )
        import warnings

        warnings.warn(f"{path} was written for another {MODEL_FILE}: ignored (the agent loads from {MODEL_FILE}; "
                      f"{rewrite})", stacklevel=2)  # fmt: skip
        return None
    return steps, clip, stats, clip_obs, epsilon
