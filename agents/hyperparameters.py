"""rl-zoo3 hyperparameter files for ``mrdamper train``: reading them (``agents/hyperparams/<algo>.yml`` or
``--config``), parsing their Python-string settings without evaluating them (:func:`parse_setting`), splitting them
into the trainer's settings and the algorithm's keyword arguments (:func:`split_hyperparams`), and writing one
(:func:`write_hyperparams`, a sweep's best trial)."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import numpy as np

from mr_env import ENV_ID, ENV_NAME

HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams"
#: rl-zoo3 keys the trainer reads itself (the rest go to the algorithm)
ZOO_KEYS = (
    "n_timesteps", "policy", "n_envs", "normalize", "policy_kwargs", "frame_stack", "noise_type", "noise_std",
    "noise_tau",
)  # fmt: skip
#: ``noise_type`` values: rl-zoo3's white Gaussian, or noise correlated over ``noise_tau`` seconds
#: (:func:`agents.finetune.correlated_noise_class`)
NOISE_TYPES = ("normal", "correlated")
#: rl-zoo3 keys the trainer does not support
UNSUPPORTED_ZOO_KEYS = ("env_wrapper", "vec_env_wrapper", "callback", "n_eval_envs")


def load_hyperparams(algo: str, config: Path | None = None) -> dict[str, Any]:
    """The hyperparameters of ``algo`` for the env from an rl-zoo3 YAML file (default: the shipped one)."""
    import yaml

    path = config or HYPERPARAMS / f"{algo}.yml"
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read hyperparameters from {path}: {exc}") from None
    # rl-zoo3 keys the settings by env id: this version's, else an earlier version's (the same settings serve)
    keys = (
        [ENV_ID] + sorted((k for k in data if str(k).startswith(f"{ENV_NAME}-v")), reverse=True)
        if isinstance(data, dict)
        else []
    )
    key = next((k for k in keys if k in data and isinstance(data[k], dict)), None)
    if key is None:
        raise ValueError(f"{path}: expected an rl-zoo3 file with a mapping under the key {ENV_ID!r}")
    return dict(data[key])


def parse_override(text: str) -> tuple[str, Any]:
    """``KEY:VALUE`` (rl-zoo3's ``--hyperparams``) as (key, value), the value read as YAML (``3e-4``, ``true``,
    ``"dict(net_arch=[64])"``); a ``ValueError`` that says the form otherwise."""
    import yaml

    key, sep, raw = str(text).partition(":")
    if not sep or not key.strip() or not raw.strip():
        raise ValueError(f"a hyperparameter override is KEY:VALUE (e.g. learning_rate:3e-4), got {text!r}")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise ValueError(f"cannot read the value of {text!r} as YAML: {exc}") from None
    if isinstance(value, str):  # YAML 1.1 reads 3e-4 as a string: a number where it is one
        try:
            value = float(value)
        except ValueError:
            pass
    return key.strip(), value


#: the ``nn.<Name>`` values a hyperparameter string may name: torch's activation modules
ACTIVATIONS = (
    "ReLU", "Tanh", "ELU", "LeakyReLU", "SELU", "CELU", "GELU", "SiLU", "Mish", "Sigmoid", "Softplus",
    "Softsign", "Hardtanh", "Hardswish", "Hardsigmoid", "ReLU6", "PReLU", "RReLU", "LogSigmoid", "Tanhshrink",
    "Identity",
)  # fmt: skip
#: what :func:`parse_setting` accepts, for its error messages
SETTING_GRAMMAR = (
    "numbers, strings, True/False/None, lists, tuples, {...} dicts, dict(key=value, ...) and nn.<activation> "
    f"({', '.join(ACTIVATIONS)})"
)


def parse_setting(text: Any, what: str) -> Any:
    """A hyperparameter that rl-zoo3 writes as a Python string (``"dict(net_arch=[64, 64], activation_fn=nn.ReLU)"``,
    ``"{'norm_obs': True}"``), parsed with :mod:`ast` and never evaluated: only :data:`SETTING_GRAMMAR`'s
    constructs are accepted; anything else is a ``ValueError`` that names the refused part. A value that is not
    a string is returned as it is."""
    if not isinstance(text, str):
        return text
    import ast

    source = text.strip()
    too_deep = f"{what}: {source[:200]!r} is nested too deeply to read; accepted: {SETTING_GRAMMAR}"
    try:
        tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"{what}: cannot read {source[:200]!r} ({exc.msg}); accepted: {SETTING_GRAMMAR}") from None
    except (RecursionError, MemoryError):
        raise ValueError(too_deep) from None

    def refuse(node: ast.AST, why: str) -> ValueError:
        part = ast.get_source_segment(source, node) or ast.dump(node)
        part = part if len(part) <= 80 else part[:77] + "..."
        where = f"{what}: {why} {part!r} refused in {source[:200]!r} (never evaluated)"
        return ValueError(f"{where}; accepted: {SETTING_GRAMMAR}")

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, complex, str, bool, type(None))):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand = value(node.operand)
            if isinstance(operand, (int, float)) and not isinstance(operand, bool):
                return -operand if isinstance(node.op, ast.USub) else operand
            raise refuse(node, "a sign on something other than a number:")
        if isinstance(node, ast.List):
            return [value(e) for e in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(value(e) for e in node.elts)
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise refuse(node, "a ** expansion:")
            out = {}
            for k, v in zip(node.keys, node.values, strict=True):
                key = value(k)
                if not isinstance(key, (int, float, str, bool, tuple, type(None))):
                    raise refuse(k, "an unhashable key:")
                out[key] = value(v)
            return out
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
            if node.args or any(kw.arg is None for kw in node.keywords):
                raise refuse(node, "dict(...) takes key=value arguments only:")
            return {kw.arg: value(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "nn":
            if node.attr not in ACTIVATIONS:
                raise refuse(node, "an nn attribute that is not an activation:")
            import torch.nn as nn

            return getattr(nn, node.attr)
        if isinstance(node, ast.Call):
            raise refuse(node, "a call:")
        if isinstance(node, ast.Name):
            raise refuse(node, "the name")
        if isinstance(node, ast.Attribute):
            raise refuse(node, "the attribute")
        raise refuse(node, f"a {type(node).__name__} expression:")

    try:
        return value(tree.body)
    except RecursionError:
        raise ValueError(too_deep) from None


def accepted_arguments(cls: Any) -> set[str]:
    """The keyword arguments the algorithm class takes (but the policy and the env)."""
    return set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}


def policy_class(name: str) -> Any:
    """The ``policy`` a YAML names: SB3's own by its name, or one of :data:`agents.finetune.POLICIES`."""
    from agents.finetune import POLICIES

    return POLICIES[name]() if name in POLICIES else name


def split_hyperparams(
    cls: Any, hp: dict[str, Any], decision_period: float = 1e-4
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the trainer's settings, the algorithm's keyword arguments); an unknown key is a ``ValueError``.
    ``decision_period`` (s) is the agent's, the time step of a correlated exploration noise."""
    bad = [k for k in hp if k in UNSUPPORTED_ZOO_KEYS]
    if bad:
        raise ValueError(f"hyperparameters {bad} are not supported by mrdamper train")
    ours = {k: hp[k] for k in ZOO_KEYS if k in hp}
    algo_kwargs = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
    accepted = accepted_arguments(cls)
    unknown = sorted(set(algo_kwargs) - accepted)
    if unknown:
        raise ValueError(
            f"{cls.__name__} does not accept the hyperparameter(s) {', '.join(unknown)}; "
            f"accepted: {', '.join(sorted(accepted))}"
        )
    if "policy_kwargs" in ours:
        algo_kwargs["policy_kwargs"] = parse_setting(ours["policy_kwargs"], "policy_kwargs")
    if "noise_type" in ours:  # rl-zoo3's action noise of the off-policy algorithms
        if ours["noise_type"] not in NOISE_TYPES or "action_noise" not in accepted:
            raise ValueError(
                f"noise_type {ours['noise_type']!r}: one of {', '.join(NOISE_TYPES)}, for an off-policy algorithm"
            )
        sigma = float(ours.get("noise_std", 0.1))
        if ours["noise_type"] == "correlated":
            from agents.finetune import COIL_TIME_CONSTANT, correlated_noise_class

            tau = float(ours.get("noise_tau", COIL_TIME_CONSTANT))
            algo_kwargs["action_noise"] = correlated_noise_class()(sigma, tau, decision_period)
        else:
            from stable_baselines3.common.noise import NormalActionNoise

            algo_kwargs["action_noise"] = NormalActionNoise(np.zeros(1), np.full(1, sigma))
    return ours, algo_kwargs


def write_hyperparams(path: Path, hp: dict[str, Any]) -> Path:
    """An rl-zoo3 YAML (keyed by env id) that ``mrdamper train --config`` and rl-zoo3 read."""
    import yaml

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({ENV_ID: hp}, sort_keys=False))
    return path
