"""RL agents on the env's reward (Stable-Baselines3), in the same loop as the model-based controllers.

* ``mrdamper train`` (:mod:`agents.train`): SAC, TD3, PPO (SB3) and TQC (sb3-contrib) from rl-zoo3 YAML files
  (:file:`agents/hyperparams`), on the native vector env (:mod:`agents.envs`), residual on the cascade or the
  PID and with action repeat (:mod:`agents.residual`);
* ``mrdamper sweep`` (:mod:`agents.sweep`): Optuna over the hyperparameters, journal file or RDB storage;
* :class:`agents.policy.AgentPolicy`: a trained agent as a ``predict`` policy on raw observations, loaded from
  its folder (:mod:`agents.folders`, :mod:`agents.actor`), and the shipped agents (:mod:`agents.shipped`,
  :file:`agents/trained`, ``mrdamper evaluate --policies NAME``).

Importing this package (or any of its modules) registers the shipped agents by name in
:mod:`controllers.registry`; it does not import torch or SB3; training does.
"""

from agents.policy import AgentPolicy
from agents.shipped import shipped_agents

__all__ = ["AgentPolicy", "shipped_agents"]
