"""Classical controllers for the MR damper env, as SB3-style policies (``predict(obs, state, episode_start)``).

* :class:`EsoSmcPolicy` — the paper's ESO-based sliding-mode controller (ERRATA.md conventions), on the
  linear block (``plant="linear"``);
* :class:`CascadePolicy` — the paper's cascade on the current-driven plants (ESO-SMC + the identified
  model's inverse, coil lag modelled); :class:`PaperCascadePolicy` — the cascade as printed
  (:mod:`controllers.paper_cascade`);
* baselines on the current: :class:`ClippedOptimalPolicy` (Dyke et al. 1996), :class:`InverseOnlyPolicy`,
  :class:`CurrentPidPolicy`, :class:`ConstantCurrentPolicy`;
* :class:`PidPolicy` — a discrete PID baseline;
* :class:`MpcPolicy` — receding-horizon MPC with preview (the env's ``preview=``) on the identified model;
* :class:`OraclePolicy` / :class:`LimitProblem` — the scenario's limit, the best action sequence with the
  episode known (a non-causal bound, :mod:`controllers.oracle`);
* building blocks: :class:`ExtendedStateObserver`, :class:`SlidingModeLaw`, :class:`TrackingDifferentiator`.

Importing this package registers the model-based policies by name (:mod:`controllers.registry`:
``make_policy("cascade", env)``; ``mrdamper evaluate --policies``).

``mrdamper table1`` (:mod:`controllers.table1`) reproduces the paper's Table I with them.
"""

# the cascades first: the registry's order (``mrdamper evaluate``'s lists of policies) is the order of import
from controllers.cascade import CascadePolicy
from controllers.paper_cascade import PaperCascadePolicy

# isort: split
from controllers.base import EnvInterface, ObservationPolicy, env_interface
from controllers.baselines import ClippedOptimalPolicy, ConstantCurrentPolicy, CurrentPidPolicy, InverseOnlyPolicy
from controllers.differentiator import TrackingDifferentiator
from controllers.eso import PAPER_GAINS, ExtendedStateObserver, current_estimator_gain
from controllers.eso_smc import EsoSmcPolicy
from controllers.mpc import MpcPolicy
from controllers.oracle import LimitProblem, OraclePolicy
from controllers.pid import PidGains, PidPolicy, pole_placement_gains
from controllers.registry import make_policy, policy_names, register_policy
from controllers.smc import SlidingModeGains, SlidingModeLaw

__all__ = [
    "PAPER_GAINS",
    "CascadePolicy",
    "ClippedOptimalPolicy",
    "ConstantCurrentPolicy",
    "CurrentPidPolicy",
    "InverseOnlyPolicy",
    "LimitProblem",
    "MpcPolicy",
    "OraclePolicy",
    "PaperCascadePolicy",
    "EnvInterface",
    "EsoSmcPolicy",
    "ExtendedStateObserver",
    "ObservationPolicy",
    "PidGains",
    "PidPolicy",
    "SlidingModeGains",
    "SlidingModeLaw",
    "TrackingDifferentiator",
    "current_estimator_gain",
    "make_policy",
    "policy_names",
    "register_policy",
    "env_interface",
    "pole_placement_gains",
]
