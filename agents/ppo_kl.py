"""PPO with a KL term to the cloned policy: the on-policy fine-tuning of a clone (issue "Agents that learn")::

    mrdamper train --algo ppo --config agents/hyperparams/ppo-kl.yml --init-from agents/trained/dagger \\
        --pretrain cascade --pretrain-samples 20000 --pretrain-iterations 0 --critic-warmup 100000 --bc-weight 0 \\
        --env-kwargs coverage --duration 1.5 --reward log --reward-gain 0.01 --threads 1 --out runs/ppo-kl

The policy (``policy: KLActorCriticPolicy`` in the YAML, :func:`kl_policy_class`) is SB3's ``ActorCriticPolicy``
with ReLU layers and a tanh on the Gaussian's mean, so its deterministic action is a TD3 actor's network exactly:
``--init-from`` copies the clone in (:func:`agents.finetune.init_actor`), and the shipped actor file (``actor.npz``)
runs it in NumPy like any agent's. Once the clone is in, :meth:`set_reference` freezes a copy of it as
π_clone(·|s) = N(clone(s), σ₀²), σ₀ the initial standard deviation (``log_std_init``), and every minibatch's loss gains

    kl_coef · mean_s KL(π_θ(·|s) ‖ π_clone(·|s)),   KL = log(σ₀/σ) + (σ² + (μ − μ_clone)²) / (2 σ₀²) − ½ per action

on the states PPO collected (the on-policy counterpart of TD3+BC's term; Jaques et al. 2019's KL control). SB3's PPO
forms ``policy loss + ent_coef · (−H) + vf_coef · value loss`` from what ``evaluate_actions`` returns; this policy
returns H − (kl_coef / ent_coef) · KL as its entropy, so the loss gains the KL term without a copy of PPO's
``train()`` (``ent_coef`` must be > 0; the YAML's is tiny). ``--critic-warmup`` trains the value function with the
actor frozen first: it starts cold, from the clone's rollouts.
"""

from __future__ import annotations

import copy
import functools
import math
from typing import Any


@functools.cache
def kl_policy_class() -> type:
    """:class:`KLActorCriticPolicy` (built on SB3's ``ActorCriticPolicy`` when it is first asked for)."""
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    class KLActorCriticPolicy(ActorCriticPolicy):
        """PPO's Gaussian policy with a tanh mean and a KL term to a frozen reference (the module docstring).

        ``kl_coef`` (≥ 0) weighs the KL term; ``activation_fn`` defaults to ReLU (a TD3 actor's)."""

        def __init__(self, *args: Any, kl_coef: float = 1.0, **kwargs: Any) -> None:
            if not (isinstance(kl_coef, (int, float)) and math.isfinite(kl_coef) and kl_coef >= 0):
                raise ValueError(f"kl_coef must be a finite number >= 0, got {kl_coef!r}")
            kwargs.setdefault("activation_fn", nn.ReLU)
            super().__init__(*args, **kwargs)
            self.kl_coef = float(kl_coef)
            self.entropy_scale = 0.0  # kl_coef / ent_coef, from set_reference
            self.kl_mean = float("nan")  # the last minibatch's mean KL (for the logs)
            # not a submodule: the saved policy stays SB3's (a loaded one has no reference and no KL term)
            object.__setattr__(self, "_reference", None)

        def _build(self, lr_schedule: Any) -> None:
            super()._build(lr_schedule)
            self.action_net = nn.Sequential(self.action_net, nn.Tanh())  # the mean in (-1, 1), as a TD3 actor's
            self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

        def set_reference(self, ent_coef: float) -> None:
            """Freeze the present mean network and standard deviation as π_clone; ``ent_coef`` is PPO's (the KL
            term rides in the entropy's place: it must be > 0 where ``kl_coef`` is)."""
            if self.kl_coef > 0 and not (math.isfinite(ent_coef) and ent_coef > 0):
                raise ValueError(
                    f"the KL term to the clone rides on PPO's entropy term: ent_coef must be > 0 (e.g. 1e-4), "
                    f"got {ent_coef!r}"
                )
            ref = copy.deepcopy(nn.Sequential(self.mlp_extractor.policy_net, self.action_net))
            for p in ref.parameters():
                p.requires_grad_(False)
            object.__setattr__(self, "_reference", ref)
            object.__setattr__(self, "_reference_log_std", self.log_std.detach().clone())
            self.entropy_scale = self.kl_coef / ent_coef if self.kl_coef > 0 else 0.0

        def kl_to_reference(self, features: Any, mean: Any) -> Any:
            """KL(π_θ(·|s) ‖ π_clone(·|s)) per state (batch,), from the policy features and the Gaussian's mean."""
            with torch.no_grad():
                mean0 = self._reference(features)
            log_std0 = self._reference_log_std
            log_std = self.log_std.expand_as(mean)
            var_ratio = torch.exp(2.0 * (log_std - log_std0))
            kl = log_std0 - log_std + 0.5 * (var_ratio + (mean - mean0) ** 2 * torch.exp(-2.0 * log_std0)) - 0.5
            return kl.sum(dim=-1)

        def evaluate_actions(self, obs: Any, actions: Any) -> tuple[Any, Any, Any]:
            if self._reference is None or self.entropy_scale == 0.0 or not self.share_features_extractor:
                return super().evaluate_actions(obs, actions)
            # SB3's evaluate_actions (shared features), keeping the features and the mean for the KL term
            features = self.extract_features(obs)
            latent_pi, latent_vf = self.mlp_extractor(features)
            mean = self.action_net(latent_pi)
            distribution = self.action_dist.proba_distribution(mean, self.log_std)
            kl = self.kl_to_reference(features, mean)
            self.kl_mean = float(kl.detach().mean())
            entropy = distribution.entropy() - self.entropy_scale * kl
            return self.value_net(latent_vf), distribution.log_prob(actions), entropy

    return KLActorCriticPolicy
