"""Deprecated: the ``mrdamper evaluate`` harness moved to :mod:`mrdamper.evaluate`, the policy registry to
:mod:`controllers.registry` and the episode runner and metrics to :mod:`mr_env.rollout`. This alias re-exports
them and goes in the next release."""

import warnings

from mrdamper.evaluate import *  # noqa: F403
from mrdamper.evaluate import __all__  # noqa: F401

warnings.warn(
    "controllers.evaluate is deprecated: import the harness from mrdamper.evaluate, make_policy from "
    "controllers.registry, run_policy and episode_metrics from mr_env.rollout",
    DeprecationWarning,
    stacklevel=2,
)
