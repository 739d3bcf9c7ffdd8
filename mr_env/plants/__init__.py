"""Plants: the linear block (eqs. 1-3) and, in later modules, the RNN/Hammerstein model and the rig."""

from mr_env.plants.linear_block import A0, A1, K_GAIN, LinearBlock, LinearBlockParams, zoh_discretize

__all__ = ["A0", "A1", "K_GAIN", "LinearBlock", "LinearBlockParams", "zoh_discretize"]
