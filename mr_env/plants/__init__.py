"""Plants: the linear block (eqs. 1-3), the identified Hammerstein model (the gated hysteretic RNN or the
paper's Elman network, then G(s)), the virtual rig, validity checks, and the plant interface/registry the
env composes."""

from mr_env.plants.base import (
    CURRENT_CONTINUOUS,
    CURRENT_INTERMITTENT,
    Plant,
    check_current_max,
    make_plant,
    plant_names,
    register_plant,
)
from mr_env.plants.gated import GatedModel
from mr_env.plants.gated_inverse import GatedInverse
from mr_env.plants.hammerstein import HammersteinPlant
from mr_env.plants.linear_block import A0, A1, K_GAIN, LinearBlock, LinearBlockParams, LinearPlant, zoh_discretize
from mr_env.plants.model_file import load_model, register_format, shipped_models
from mr_env.plants.rig_plant import RigPlant
from mr_env.plants.rnn import RNNModel
from mr_env.plants.variation import VARIATIONS, PlantVariation, make_variation

register_plant("linear", LinearPlant)
register_plant("hammerstein", HammersteinPlant)
register_plant("rig", RigPlant)

__all__ = [
    "A0",
    "A1",
    "CURRENT_CONTINUOUS",
    "CURRENT_INTERMITTENT",
    "GatedInverse",
    "GatedModel",
    "HammersteinPlant",
    "K_GAIN",
    "LinearBlock",
    "LinearBlockParams",
    "LinearPlant",
    "Plant",
    "PlantVariation",
    "RNNModel",
    "RigPlant",
    "VARIATIONS",
    "check_current_max",
    "load_model",
    "make_plant",
    "make_variation",
    "plant_names",
    "register_format",
    "register_plant",
    "shipped_models",
    "zoh_discretize",
]
