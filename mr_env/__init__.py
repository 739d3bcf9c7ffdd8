"""mrdamper-gym: force-tracking control of magnetorheological dampers.

Importing this package registers ``MRDamperForceTracking-v0`` with Gymnasium; it never imports torch.

>>> import gymnasium as gym, mr_env
>>> env = gym.make("MRDamperForceTracking-v0", plant="linear", reference="sine")
"""

from __future__ import annotations

import gymnasium as gym

__version__ = "0.1.0"

ENV_ID = "MRDamperForceTracking-v0"


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="mr_env.env:MRDamperForceTrackingEnv",
            vector_entry_point="mr_env.vector_env:MRDamperForceTrackingVectorEnv",
        )


register_envs()

__all__ = ["ENV_ID", "__version__", "register_envs"]
