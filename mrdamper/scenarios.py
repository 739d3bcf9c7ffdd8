"""What ``mrdamper evaluate`` runs: the scenario catalogue (plants, references, excitation cases, disturbances,
variations), the policies by name and the agents given on the command line (:func:`load_agent`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from agents.policy import AgentFolder  # importing agents registers the shipped agents by name
from controllers.registry import policy_names

#: the model-based policies of the default set (registered by :mod:`controllers`)
POLICIES = tuple(policy_names(default=True, family="controllers"))
#: policies that can be named but are not in the default set
EXTRA_POLICIES = tuple(policy_names(default=False))
#: the excitation cases a scenario names: (excitation of :data:`mr_env.signals.EXCITATIONS`, its arguments); the
#: sines are the paper's presets by their peak velocity (m/s)
EXCITATION_CASES = {
    "sine-0.052": ("sine", {"v_max": 0.052}),
    "sine-0.131": ("sine", {"v_max": 0.131}),
    "sine-0.262": ("sine", {"v_max": 0.262}),
    "sine-0.524": ("sine", {"v_max": 0.524}),
    "road": ("road", {}),
}
#: plants by evaluation name beyond the registered ones: the rig with its Bouc–Wen parameters perturbed by
#: independent factors in [0.7, 1.3], drawn per episode (seed s: one perturbed rig), a model mismatch the
#: identified model was not fitted to
PLANT_VARIANTS = {"rig-perturbed": ("rig", {"perturbation": 0.3})}
#: metrics whose value on each evaluation seed a result row keeps (``<metric>_per_seed``)
PER_SEED = ("rmse", "max_error")
DEFAULTS = {
    "plants": "hammerstein,rig",
    "references": "sine,reachable",
    "excitations": "sine-0.131,road",
    "disturbances": "paper",
    "variations": "none",
}


@dataclass(frozen=True)
class Scenario:
    """One cell of the scenario product."""

    plant: str
    reference: str
    excitation: str
    disturbance: str
    variation: str

    @property
    def name(self) -> str:
        return "/".join(asdict(self).values())

    def env_kwargs(self, duration: float) -> dict[str, Any]:
        exc, exc_kwargs = EXCITATION_CASES[self.excitation]
        plant, plant_kwargs = PLANT_VARIANTS.get(self.plant, (self.plant, {}))
        return {
            "plant": plant,
            **({"plant_kwargs": plant_kwargs} if plant_kwargs else {}),
            "reference": self.reference,
            "excitation": exc,
            "excitation_kwargs": exc_kwargs,
            "disturbance": self.disturbance,
            "plant_variation": self.variation,
            "duration": duration,
        }


def default_policies() -> list[str]:
    """The default set: the model-based policies and, where Stable-Baselines3 is installed, the shipped agents."""
    return policy_names(default=True)


def load_agent(spec: str, trust: bool = False) -> tuple[str, Any]:
    """``NAME=FOLDER`` (a ``mrdamper train`` output, loaded per scenario as an :class:`agents.policy.AgentPolicy`)
    or ``NAME=ALGO:PATH`` (an SB3 zip) -> (name, agent); clear errors for a bad spec or file. ``trust``: whether
    an SB3 zip or pickle may be loaded (``--trust-pickle``; loading one runs the code it carries)."""
    name, sep, rest = spec.partition("=")
    if not sep or not name or not rest:
        raise ValueError(
            "--agent must look like NAME=FOLDER or NAME=ALGO:PATH (e.g. sac=runs/sac, sac=SAC:runs/sac.zip), "
            f"got {spec!r}"
        )
    if Path(rest).is_dir():
        return name, AgentFolder(rest, trust=trust)
    algo, sep, path = rest.partition(":")
    if not sep:
        raise ValueError(f"--agent {spec!r}: no such agent folder {rest!r} (or give NAME=ALGO:PATH for an SB3 zip)")
    import stable_baselines3 as sb3

    cls = getattr(sb3, algo.upper(), None)
    if cls is None:
        raise ValueError(f"--agent {spec!r}: unknown algorithm {algo!r}; accepted: SAC, TD3, PPO, A2C, DDPG, DQN")
    if not Path(path).is_file():
        raise ValueError(f"--agent {spec!r}: no such file {path!r}")
    from agents.folders import refuse_untrusted

    refuse_untrusted(trust, f"--agent {spec!r}: an SB3 zip", "mrdamper evaluate --trust-pickle")
    try:
        model = cls.load(path, device="cpu")
    except Exception as exc:  # SB3 raises many kinds for a corrupt zip
        raise ValueError(f"--agent {spec!r}: cannot load {path!r} as {algo.upper()} ({exc})") from None
    return name, model
