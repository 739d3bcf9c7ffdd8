"""RL fine-tuning of a cloned agent: start at the clone, keep it while the critic learns, then improve on it.

``mrdamper train --pretrain cascade --timesteps N`` hands the agent that :mod:`agents.pretrain` cloned to an RL
algorithm. What a plain fine-tuning had against it (it forgot the clone or stood still) and what this module does
about each, after RLPD (Ball, Smith, Kostrikov & Levine 2023) and TD3+BC (Fujimoto & Gu 2021):

* **A cold critic.** The demonstrations are kept as whole transitions (:class:`agents.pretrain.Demonstrations`)
  and seed the learner: :class:`DemoReplayBuffer` draws a share ``demo_ratio`` (RLPD: one half) of every batch
  from them and the rest from the online data. Before any step online, ``critic_pretrain_steps`` TD updates
  fit the critic to the clone's values on the demonstrations with the actor frozen
  (:meth:`TD3BC.pretrain_critic`); ``critic_warmup`` further steps online keep the actor frozen.
* **Critics that extrapolate wildly** from data they have not seen: :class:`LayerNormCriticPolicy` puts a
  LayerNorm after every hidden layer of the critics (RLPD's remedy; the actor is unchanged, so the shipped
  network stays a plain MLP).
* **Forgetting.** The actor's loss keeps a behaviour-cloning term of weight ``bc_weight`` that decays linearly to
  0 over ``bc_anneal`` steps (TD3+BC → TD3; :func:`bc_schedule`).
* **Few updates.** The recipes set ``gradient_steps`` to the vector env's rows: one update per transition
  collected, not per vector step.
* **White exploration noise,** which the coil's 5 ms lag filters to a few mA: :class:`CorrelatedNoise` is an
  Ornstein–Uhlenbeck (AR(1)) process with a time constant at the coil's scale, so it moves the current.

For the algorithms but TD3, :func:`make_callback` adds the frozen warm-up and the BC term from outside.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from agents.ppo_kl import kl_policy_class
from agents.pretrain import Demonstrations, Normalizer, actor_parameters, bc_loss

#: the time constant (s) of the exploration noise the recipes use: the coil's current lag
COIL_TIME_CONSTANT = 0.005


def _importable(cls: type) -> type:
    """``cls`` (made inside a factory, so that SB3 is imported only when used) named as this module's attribute:
    pickle and cloudpickle find it by reference (:func:`__getattr__`), so a checkpoint's buffer and a saved
    model's policy class load again."""
    cls.__module__, cls.__qualname__ = __name__, cls.__name__
    return cls


def __getattr__(name: str) -> type:
    factories = {
        "CorrelatedNoise": correlated_noise_class, "DemoReplayBuffer": demo_replay_buffer_class,
        "LayerNormCriticPolicy": layer_norm_critic_policy_class, "TD3BC": td3_bc_class,
        "AdvantageCriticPolicy": advantage_critic_policy_class,
    }  # fmt: skip
    if name in factories:
        return factories[name]()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def bc_schedule(t: int, weight: float, anneal: int) -> float:
    """The BC term's weight ``t`` steps after the critic's warm-up ended: ``weight`` (also before), falling
    linearly to 0 over ``anneal`` steps; ``anneal = 0`` keeps it constant."""
    if anneal <= 0 or t <= 0:
        return float(weight)
    return float(weight) * max(0.0, 1.0 - t / anneal)


@functools.cache
def correlated_noise_class() -> type:
    """:class:`CorrelatedNoise`, built on SB3's ``ActionNoise`` when SB3 is imported."""
    from stable_baselines3.common.noise import ActionNoise

    class CorrelatedNoise(ActionNoise):
        """Exploration noise correlated over ``tau`` seconds: the AR(1) process (a sampled Ornstein–Uhlenbeck)
        ``x ← ρ x + √(1 − ρ²) σ ξ``, ρ = exp(−dt/τ), whose stationary standard deviation is ``sigma`` (normalised
        action units) at every step; ``dt`` (s) is the agent's decision period. One row (SB3 vectorises it
        with a copy per env; the draws come from NumPy's global generator, which SB3 seeds)."""

        def __init__(self, sigma: float, tau: float, dt: float, action_dim: int = 1) -> None:
            super().__init__()
            for name, value in (("sigma", sigma), ("tau", tau), ("dt", dt)):
                if not (math.isfinite(value) and value > 0):
                    raise ValueError(f"correlated noise: {name} must be a positive number, got {value!r}")
            self.sigma, self.tau, self.dt = float(sigma), float(tau), float(dt)
            self.rho = math.exp(-dt / tau)
            self._x = np.zeros(action_dim)
            self.reset()

        def reset(self) -> None:
            """A new episode starts from the stationary distribution (not from 0, which would under-explore)."""
            self._x = self.sigma * np.random.standard_normal(self._x.shape)  # noqa: NPY002 (SB3 seeds it)

        def __call__(self) -> np.ndarray:
            xi = np.random.standard_normal(self._x.shape)  # noqa: NPY002 (SB3 seeds it)
            self._x = self.rho * self._x + math.sqrt(1.0 - self.rho**2) * self.sigma * xi
            return self._x.astype(np.float32)

        def __repr__(self) -> str:
            return f"CorrelatedNoise(sigma={self.sigma}, tau={self.tau}, dt={self.dt})"

    return _importable(CorrelatedNoise)


@functools.cache
def demo_replay_buffer_class() -> type:
    """:class:`DemoReplayBuffer`, built on SB3's ``ReplayBuffer``."""
    import torch as th
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    class DemoReplayBuffer(ReplayBuffer):
        """SB3's replay buffer plus a fixed set of demonstrations: a share ``demo_ratio`` of every batch comes
        from them (all of it while the online buffer is empty), the rest from the online data (RLPD's symmetric
        sampling). The demonstrations stay out of the buffer's pickle (a checkpoint's ``replay_buffer.pkl``)."""

        demos: Demonstrations | None = None
        demo_ratio: float = 0.5

        def set_demonstrations(self, demos: Demonstrations, demo_ratio: float = 0.5) -> None:
            if not 0.0 <= demo_ratio <= 1.0:
                raise ValueError(f"demo_ratio must lie in [0, 1], got {demo_ratio!r}")
            if demos.obs.shape[1:] != self.obs_shape:
                raise ValueError(
                    f"demonstrations of observation shape {demos.obs.shape[1:]} for a buffer of {self.obs_shape}"
                )
            self.demos, self.demo_ratio = demos, float(demo_ratio)

        def online_size(self) -> int:
            return (self.buffer_size if self.full else self.pos) * self.n_envs

        def sample(self, batch_size: int, env: Any = None) -> Any:
            if self.demos is None or len(self.demos) == 0 or self.demo_ratio == 0.0:
                return super().sample(batch_size, env=env)
            n_demo = batch_size if self.online_size() == 0 else int(round(self.demo_ratio * batch_size))
            rows = np.random.randint(0, len(self.demos), size=n_demo)  # noqa: NPY002 (as SB3's own sampling)
            d = self.demos
            demo = (
                self._normalize_obs(d.obs[rows], env),
                d.actions[rows],
                self._normalize_obs(d.next_obs[rows], env),
                d.dones[rows].reshape(-1, 1),
                self._normalize_reward(d.rewards[rows].reshape(-1, 1), env),
            )
            demo = [self.to_torch(np.asarray(a, dtype=np.float32)) for a in demo]
            if n_demo == batch_size:
                return ReplayBufferSamples(*demo)
            online = super().sample(batch_size - n_demo, env=env)
            return ReplayBufferSamples(*(th.cat([a, b]) for a, b in zip(demo, online[:5], strict=True)))

        def __getstate__(self) -> dict[str, Any]:
            state = self.__dict__.copy()
            state["demos"] = None  # gigabytes, and rebuilt by the run that collected them
            return state

    return _importable(DemoReplayBuffer)


@functools.cache
def layer_norm_critic_policy_class() -> type:
    """:class:`LayerNormCriticPolicy`, built on SB3's ``TD3Policy``."""
    from stable_baselines3.td3.policies import TD3Policy
    from torch import nn

    class LayerNormCriticPolicy(TD3Policy):
        """TD3's policy with a LayerNorm after every hidden layer of both critics (and their targets)."""

        def make_critic(self, features_extractor: Any = None) -> Any:
            critic = super().make_critic(features_extractor)
            for idx, q_net in enumerate(critic.q_networks):
                layers: list[nn.Module] = []
                for layer in q_net:
                    layers.append(layer)
                    if isinstance(layer, nn.Linear) and layer is not q_net[-1]:
                        layers.append(nn.LayerNorm(layer.out_features))
                new = nn.Sequential(*layers)
                critic.add_module(f"qf{idx}", new)
                critic.q_networks[idx] = new
            return critic

    return _importable(LayerNormCriticPolicy)


def init_actor(model: Any, folder: Any) -> Normalizer:
    """Start ``model``'s actor (TD3's, and its target; or the mean network of PPO's KLActorCriticPolicy) as the
    agent in ``folder``: the layers of its ``actor.npz``, read without pickle. Returns the agent's observation
    statistics (the network was fitted to them). A ``ValueError`` where the folder has no such file or its layers
    do not fit the model's actor."""
    import torch
    from torch import nn

    from agents.actor import read_actor_layers
    from agents.folders import ACTOR_FILE

    found = read_actor_layers(folder)
    mu = getattr(getattr(model, "actor", None), "mu", None)
    policy = getattr(model, "policy", None)
    if hasattr(policy, "set_reference"):  # PPO's KLActorCriticPolicy (agents.ppo_kl): a TD3 actor's layers
        mu = nn.Sequential(*policy.mlp_extractor.policy_net, *policy.action_net)
    if not isinstance(mu, nn.Sequential):
        raise ValueError(
            f"--init-from: only a TD3 actor or PPO's KLActorCriticPolicy (agents/hyperparams/ppo-kl.yml) starts from "
            f"an agent folder, not {type(model).__name__}'s {type(policy).__name__}"
        )
    if found is None or found[2] is None:
        raise ValueError(f"--init-from: {folder} has no {ACTOR_FILE} with observation statistics to start from")
    steps, _, stats, clip_obs, epsilon = found
    names = {nn.Linear: "linear", nn.ReLU: "relu", nn.Tanh: "tanh"}
    mine = [(names.get(type(m), type(m).__name__), tuple(m.weight.shape[::-1]) if isinstance(m, nn.Linear) else None)
            for m in mu]  # fmt: skip
    theirs = [(k, p[0].shape if k == "linear" else None) for k, p in steps]
    if mine != theirs:
        raise ValueError(
            f"--init-from: {folder}'s actor has the layers {theirs}, the model's {mine}: give the YAML the "
            "agent's net_arch"
        )
    with torch.no_grad():
        for m, (kind, params) in zip(mu, steps, strict=True):
            if kind == "linear":
                m.weight.copy_(torch.as_tensor(params[0].T))
                m.bias.copy_(torch.as_tensor(params[1]))
    if hasattr(model, "actor_target"):
        model.actor_target.load_state_dict(model.actor.state_dict())
    return Normalizer(stats.mean, stats.var, clip_obs, epsilon)


def _layer_norm_mlp(sizes: list[int], activation: Any) -> Any:
    """Linear layers of ``sizes`` (inputs first, one output last), each hidden one followed by LayerNorm and
    ``activation``."""
    from torch import nn

    layers: list[Any] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers += [nn.LayerNorm(b), activation()]
    return nn.Sequential(*layers)


@functools.cache
def advantage_critic_policy_class() -> type:
    """:class:`AdvantageCriticPolicy`, built on SB3's ``TD3Policy``."""
    from stable_baselines3.td3.policies import TD3Policy
    from torch import nn

    class AdvantageHead(nn.Module):
        """Q(s, a) = V(s) + κ·A(s, a) from the critic's input [s, a]: two LayerNorm MLPs."""

        def __init__(self, obs_dim: int, act_dim: int, net_arch: list[int], activation: Any, scale: float) -> None:
            super().__init__()
            self.obs_dim, self.scale = obs_dim, float(scale)
            self.value = _layer_norm_mlp([obs_dim, *net_arch, 1], activation)
            self.advantage = _layer_norm_mlp([obs_dim + act_dim, *net_arch, 1], activation)

        def forward(self, x: Any) -> Any:
            return self.value(x[:, : self.obs_dim]) + self.scale * self.advantage(x)

    class AdvantageCriticPolicy(TD3Policy):
        """TD3's policy whose critics are Q = V(s) + κ·A(s, a) (``advantage_scale`` κ), after Tallec, Blier &
        Ollivier 2019: at 10 kHz one sample's action moves the return by a sliver of its state's value, which one
        network fitting both drowns; here V takes the state's value and A, at its own scale, the action's effect
        (the actor's gradient is κ·∇ₐA)."""

        def __init__(self, *args: Any, advantage_scale: float = 0.1, **kwargs: Any) -> None:
            if not (math.isfinite(advantage_scale) and advantage_scale > 0):
                raise ValueError(f"advantage_scale must be a positive number, got {advantage_scale!r}")
            self.advantage_scale = float(advantage_scale)
            super().__init__(*args, **kwargs)

        def _get_constructor_parameters(self) -> dict[str, Any]:
            return {**super()._get_constructor_parameters(), "advantage_scale": self.advantage_scale}

        def make_critic(self, features_extractor: Any = None) -> Any:
            critic = super().make_critic(features_extractor)
            arch = self.critic_kwargs["net_arch"]
            act_dim = int(np.prod(self.action_space.shape))
            for idx, q_net in enumerate(critic.q_networks):
                obs_dim = q_net[0].in_features - act_dim
                new = AdvantageHead(obs_dim, act_dim, arch, self.critic_kwargs["activation_fn"], self.advantage_scale)
                critic.add_module(f"qf{idx}", new)
                critic.q_networks[idx] = new
            return critic

    return _importable(AdvantageCriticPolicy)


#: policy names a hyperparameter YAML may give beside SB3's own
POLICIES = {
    "LayerNormCriticPolicy": layer_norm_critic_policy_class,
    "AdvantageCriticPolicy": advantage_critic_policy_class,
    "KLActorCriticPolicy": kl_policy_class,
}


@functools.cache
def td3_bc_class() -> type:
    """TD3 whose actor loss keeps the demonstrations (TD3+BC, Fujimoto & Gu 2021), for fine-tuning a pretrained
    agent: ``-λ Q(s, π(s)) + w(t) · |π(x) − y|²`` with λ = ``alpha`` / mean |Q| (so the two terms are of one
    scale whatever the reward's), (x, y) drawn from the demonstrations, ``w(t)`` from :meth:`bc_weight`; the actor
    is not updated before ``critic_warmup`` steps; :meth:`pretrain_critic` fits the critic before any step online.
    The model saves and loads as a plain TD3 (same networks)."""
    import torch as th
    import torch.nn.functional as F
    from stable_baselines3 import TD3
    from stable_baselines3.common.utils import polyak_update

    class TD3BC(TD3):
        demo_x: Any = None
        demo_y: Any = None
        alpha: float = 2.5
        critic_warmup: int = 0
        bc_start: float = 1.0
        bc_anneal: int = 0

        def set_demonstrations(self, x: np.ndarray, y: np.ndarray, norm: Normalizer, alpha: float,
                               critic_warmup: int, bc_weight: float, bc_anneal: int) -> None:  # fmt: skip
            self.demo_x, self.demo_y = th.as_tensor(norm(x)), th.as_tensor(y)
            self.alpha, self.critic_warmup = float(alpha), int(critic_warmup)
            self.bc_start, self.bc_anneal = float(bc_weight), int(bc_anneal)

        def bc_weight(self) -> float:
            """The BC term's weight now (:func:`bc_schedule`)."""
            return bc_schedule(self.num_timesteps - self.critic_warmup, self.bc_start, self.bc_anneal)

        def _critic_step(self, data: Any) -> float:
            with th.no_grad():
                noise = data.actions.clone().data.normal_(0, self.target_policy_noise)
                noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                next_actions = (self.actor_target(data.next_observations) + noise).clamp(-1, 1)
                next_q = th.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                next_q, _ = th.min(next_q, dim=1, keepdim=True)
                target_q = data.rewards + (1 - data.dones) * self.gamma * next_q
            current_q = self.critic(data.observations, data.actions)
            critic_loss = sum(F.mse_loss(q, target_q) for q in current_q)
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            return float(critic_loss.detach())

        def _actor_step(self, data: Any, w: float, batch_size: int) -> float:
            q = self.critic.q1_forward(data.observations, self.actor(data.observations))
            actor_loss = -(self.alpha / q.abs().mean().detach().clamp_min(1e-8)) * q.mean()
            if w > 0 and self.demo_x is not None:
                idx = th.randint(len(self.demo_x), (batch_size,))
                actor_loss = actor_loss + w * bc_loss(self.policy, self.demo_x[idx], self.demo_y[idx])
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            return float(actor_loss.detach())

        def _returns_step(self, batch_size: int) -> float:
            """One regression step of both critics on the demonstrations' Monte Carlo returns."""
            d = self.replay_buffer.demos
            rows = np.random.randint(0, len(d), size=batch_size)  # noqa: NPY002 (as SB3's own sampling)
            env = self._vec_normalize_env
            obs = th.as_tensor(np.asarray(env.normalize_obs(d.obs[rows]) if env else d.obs[rows], np.float32))
            act, ret = th.as_tensor(d.actions[rows]), th.as_tensor(d.returns[rows]).reshape(-1, 1)
            loss = sum(F.mse_loss(q, ret) for q in self.critic(obs, act))
            self.critic.optimizer.zero_grad()
            loss.backward()
            self.critic.optimizer.step()
            return float(loss.detach())

        def pretrain_critic(self, steps: int, batch_size: int | None = None, progress: bool = False,
                            target: str = "td") -> list[float]:  # fmt: skip
            """``steps`` updates of the critics with the actor frozen, before any step online: TD updates on
            replay batches (``target="td"``; the demonstrations alone while the online buffer is empty), or
            regression on the demonstrations' Monte Carlo returns (``"returns"``: the values of the policy that
            collected them, without waiting for TD to carry them over γ's horizon). The targets follow.
            Returns the critic loss every 100 steps."""
            from tqdm.auto import tqdm

            if target not in ("td", "returns"):
                raise ValueError(f"critic pretraining target {target!r}: 'td' or 'returns'")
            demos = getattr(self.replay_buffer, "demos", None)
            if target == "returns" and (demos is None or not np.any(demos.returns)):
                raise ValueError("critic pretraining on returns needs demonstrations with their returns in the buffer")
            self.policy.set_training_mode(True)
            losses = []
            size = batch_size or self.batch_size
            for k in tqdm(range(steps), desc="pretraining the critic", disable=not progress, unit="update"):
                if target == "returns":
                    loss = self._returns_step(size)
                else:
                    loss = self._critic_step(self.replay_buffer.sample(size, env=self._vec_normalize_env))
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                if k % 100 == 0:
                    losses.append(loss)
            if target == "returns":  # the TD targets start from the fitted values
                self.critic_target.load_state_dict(self.critic.state_dict())
            self.policy.set_training_mode(False)
            return losses

        def train(self, gradient_steps: int, batch_size: int = 100) -> None:  # SB3's TD3.train, actor loss changed
            self.policy.set_training_mode(True)
            self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
            actor_losses, critic_losses = [], []
            update_actor = self.num_timesteps >= self.critic_warmup
            w = self.bc_weight()
            for _ in range(gradient_steps):
                self._n_updates += 1
                data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
                critic_losses.append(self._critic_step(data))
                if update_actor and self._n_updates % self.policy_delay == 0:
                    actor_losses.append(self._actor_step(data, w, batch_size))
                if self._n_updates % self.policy_delay == 0:
                    polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                    polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
            self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
            self.logger.record("train/bc_weight", w)
            if actor_losses:
                self.logger.record("train/actor_loss", np.mean(actor_losses))
            self.logger.record("train/critic_loss", np.mean(critic_losses))

    return _importable(TD3BC)


def make_callback(model: Any, x: np.ndarray, y: np.ndarray, norm: Normalizer, critic_warmup: int, bc_weight: float,
                  bc_anneal: int, batch_size: int = 256, steps_per_rollout: int | None = None) -> Any:  # fmt: skip
    """The fine-tuning callback (for the algorithms but TD3, which has :func:`td3_bc_class`): the actor frozen for
    ``critic_warmup`` steps, then a behaviour-cloning term of weight :func:`bc_schedule` on the demonstrations,
    ``steps_per_rollout`` gradient steps after each rollout (default: the algorithm's own count)."""

    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    params = actor_parameters(model)
    xt, yt = torch.as_tensor(norm(x)), torch.as_tensor(y)
    if steps_per_rollout is None:
        if hasattr(model, "gradient_steps"):
            steps_per_rollout = max(int(model.gradient_steps), 1)
        else:  # PPO: one BC step per minibatch
            steps_per_rollout = max(model.n_epochs * model.n_steps * model.n_envs // model.batch_size, 1)

    class _Callback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.frozen = False
            self.opt = torch.optim.Adam(params, lr=float(model.lr_schedule(1.0)))
            self.gen = torch.Generator().manual_seed(int(model.seed or 0))

        def _set_frozen(self, frozen: bool) -> None:
            if frozen != self.frozen:
                for p in params:
                    p.requires_grad_(not frozen)
                self.frozen = frozen

        def _on_training_start(self) -> None:
            self._set_frozen(critic_warmup > 0)

        def _on_step(self) -> bool:
            self._set_frozen(self.num_timesteps < critic_warmup)
            return True

        def _on_rollout_end(self) -> None:
            t = self.num_timesteps - critic_warmup
            w = bc_schedule(t, bc_weight, bc_anneal)
            if t < 0 or w <= 0.0:
                return
            policy = model.policy
            for _ in range(steps_per_rollout):
                idx = torch.randint(len(xt), (batch_size,), generator=self.gen)
                loss = w * bc_loss(policy, xt[idx], yt[idx])
                self.opt.zero_grad()
                loss.backward()
                self.opt.step()
            self.logger.record("train/bc_weight", w)
            self.logger.record("train/bc_loss", float(loss.detach()) / w)

        def _on_training_end(self) -> None:
            self._set_frozen(False)

    return _Callback()
