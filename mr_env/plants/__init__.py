"""Plants: the linear block (eqs. 1-3), and the plant interface/registry the env composes."""

from mr_env.plants.base import Plant, make_plant, plant_names, register_plant
from mr_env.plants.linear_block import A0, A1, K_GAIN, LinearBlock, LinearBlockParams, LinearPlant, zoh_discretize

register_plant("linear", LinearPlant)

__all__ = [
    "A0",
    "A1",
    "K_GAIN",
    "LinearBlock",
    "LinearBlockParams",
    "LinearPlant",
    "Plant",
    "make_plant",
    "plant_names",
    "register_plant",
    "zoh_discretize",
]
