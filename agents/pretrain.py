"""Learning from the model-based controllers: behaviour cloning with DAgger, then RL fine-tuning that keeps it.

``mrdamper train --pretrain cascade`` runs, before the RL algorithm learns:

1. **Demonstrations.** The expert (the cascade, :class:`controllers.cascade.CascadePolicy`) drives the training
   env; its executed action is perturbed by correlated noise (an Ornstein–Uhlenbeck process of time constant
   ``noise_tau``, amplitude drawn per row in [0, ``noise_std``]), so the states cover what a learner's errors
   lead to. Because the cascade runs its model on the current actually applied (the observation's previous
   action), its label at a perturbed state is still its answer to that state.
2. **DAgger** (Ross, Gordon & Bagnell 2011). For ``iterations`` rounds the agent drives a share ``1 - beta^j`` of
   the rows itself (the rest the noisy expert), the expert labels every state the agent visits, the data are
   aggregated and the agent's deterministic action is fitted again (mean squared error, in normalised action
   units). The fit trains the SB3 policy's own network (``policy._predict``), so the agent that comes out is a
   plain SB3 model that runs alone: no controller inside it at evaluation.
3. **Observation statistics** are those of the demonstrations, written into VecNormalize and frozen for the
   fine-tuning (the network was fitted to them; drifting statistics would move its inputs).

The fine-tuning that follows (:func:`make_callback`) keeps the actor frozen for ``critic_warmup``
steps while the critic learns the pretrained policy's values, and adds a behaviour-cloning term on the
aggregated demonstrations whose weight anneals linearly to 0 over ``bc_anneal`` steps.

Why not the ``imitation`` library: it pins gymnasium~=0.29 and stable-baselines3~=2.2, which cannot be installed
beside this project's gymnasium 1.x and SB3 2.3+; the pretraining step here is a few dozen lines on the SB3
policy itself.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from agents.residual import RESIDUAL_BASES

#: the experts an agent can learn from (the residual bases but "none")
EXPERTS = tuple(b for b in RESIDUAL_BASES if b != "none")


@dataclass
class PretrainSettings:
    """The behaviour-cloning / DAgger schedule (see the module docstring); sample counts are agent decisions."""

    expert: str = "cascade"
    iterations: int = 4
    samples: int = 300_000
    epochs: int = 2
    batch_size: int = 512
    learning_rate: float = 1e-3
    noise_std: float = 0.3
    noise_tau: float = 0.005
    beta: float = 0.5
    max_samples: int = 2_000_000
    log: list[dict[str, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.expert not in EXPERTS:
            raise ValueError(f"unknown expert {self.expert!r}; accepted: {', '.join(EXPERTS)}")
        for name in ("iterations", "samples", "epochs", "batch_size", "max_samples"):
            value = getattr(self, name)
            least = 0 if name == "iterations" else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"pretraining {name} must be an integer >= {least}, got {value!r}")
        for name in ("learning_rate", "noise_tau"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"pretraining {name} must be a positive number, got {getattr(self, name)!r}")
        if not (0.0 <= self.noise_std <= 2.0):
            raise ValueError(f"pretraining noise_std must lie in [0, 2] (normalised actions), got {self.noise_std!r}")
        if not (0.0 <= self.beta <= 1.0):
            raise ValueError(f"pretraining beta must lie in [0, 1], got {self.beta!r}")

    def describe(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if k != "log"} | {"log": self.log}


def check_demonstrations(env: Any, expert_action: np.ndarray) -> None:
    """A ``ValueError`` when the expert's labels do not fit the agent's action space (n, 1) in [-1, 1]."""
    a = np.asarray(expert_action)
    if a.shape != (env.num_envs, 1) or not np.all(np.isfinite(a)) or np.abs(a).max(initial=0.0) > 1.0 + 1e-6:
        raise ValueError(
            f"the expert's actions do not fit the agent's action space Box(-1, 1, (1,)): shape {a.shape}, "
            f"range [{np.nanmin(a) if a.size else 0:.3g}, {np.nanmax(a) if a.size else 0:.3g}]"
        )


class Normalizer:
    """VecNormalize's observation normalisation with fixed statistics (mean, var), clip ±``clip``."""

    def __init__(self, mean: np.ndarray, var: np.ndarray, clip: float = 10.0, epsilon: float = 1e-8) -> None:
        self.mean, self.var, self.clip, self.epsilon = mean.astype(np.float64), var.astype(np.float64), clip, epsilon
        self._scale = 1.0 / np.sqrt(self.var + self.epsilon)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) * self._scale, -self.clip, self.clip).astype(np.float32)


def deterministic_action(policy: Any, obs: Any) -> Any:
    """The policy's deterministic action (torch, differentiable) for normalised observations: ``_predict`` is
    what SB3's ``predict`` calls under ``no_grad`` (PPO: the Gaussian's mean; SAC, CrossQ: tanh of it; TD3: the
    actor)."""
    return policy._predict(obs, deterministic=True).reshape(-1, 1)


def bc_loss(policy: Any, x: Any, y: Any) -> Any:
    """Behaviour cloning's loss: the mean squared error of the deterministic action on normalised ``x`` against
    the labels ``y`` (torch tensors), in normalised action units."""
    import torch.nn.functional as F

    return F.mse_loss(deterministic_action(policy, x), y)


def actor_parameters(model: Any) -> list[Any]:
    """The parameters that make the action: the actor of an off-policy model, PPO's policy branch."""
    if getattr(model, "actor", None) is not None:
        return list(model.actor.parameters())
    policy = model.policy
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    if hasattr(policy, "log_std"):
        params.append(policy.log_std)
    return params


def collect(
    env: Any,
    act: Any,
    samples: int,
    expert_share: float,
    settings: PretrainSettings,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """(stacked observations, expert labels) at ``samples`` decisions of ``env`` (an AgentVecEnv with an
    expert); a share ``expert_share`` of the rows is driven by the noisy expert, the rest by ``act(obs)``."""
    n = env.num_envs
    steps = max(math.ceil(samples / n), 1)
    xs = np.empty((steps, n, env.observation_space.shape[0]), dtype=np.float32)
    ys = np.empty((steps, n, 1), dtype=np.float32)
    expert_rows = (rng.random(n) < expert_share)[:, None]
    sigma = rng.uniform(0.0, settings.noise_std, (n, 1)) * expert_rows
    rho = math.exp(-env.ts * env.action_repeat / settings.noise_tau)
    noise = np.zeros((n, 1))
    obs = env.reset()
    for k in range(steps):
        label = env.expert_action
        if k == 0:
            check_demonstrations(env, label)
        xs[k], ys[k] = obs, label
        a = label if expert_rows.all() else np.where(expert_rows, label, act(obs))
        noise = rho * noise + math.sqrt(1 - rho**2) * sigma * rng.standard_normal((n, 1))
        obs, _, _, _ = env.step(np.clip(a + noise, -1.0, 1.0).astype(np.float32))
    return xs.reshape(-1, xs.shape[-1]), ys.reshape(-1, 1)


def fit(model: Any, x: np.ndarray, y: np.ndarray, norm: Normalizer, settings: PretrainSettings, rng) -> float:
    """``settings.epochs`` passes of Adam (step size falling linearly to a tenth) on the mean squared error of the
    deterministic action; returns the last epoch's mean loss."""
    import torch

    policy = model.policy
    policy.set_training_mode(True)
    params = actor_parameters(model)
    opt = torch.optim.Adam(params, lr=settings.learning_rate)
    steps = settings.epochs * math.ceil(len(x) / settings.batch_size)
    # the step size falls linearly to a tenth over the round: the last steps refine instead of jitter
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 1.0 - 0.9 * min(k / steps, 1.0))
    xt, yt = torch.as_tensor(norm(x)), torch.as_tensor(y)
    loss_sum = 0.0
    for _ in range(settings.epochs):
        order = torch.as_tensor(rng.permutation(len(x)))
        loss_sum, batches = 0.0, 0
        for i in range(0, len(x), settings.batch_size):
            idx = order[i : i + settings.batch_size]
            loss = bc_loss(policy, xt[idx], yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            loss_sum, batches = loss_sum + float(loss.detach()), batches + 1
        loss_sum /= max(batches, 1)
    policy.set_training_mode(False)
    return loss_sum


def agent_actor(model: Any, norm: Normalizer):
    """``obs -> action`` (n, 1) of the model's deterministic policy on raw stacked observations (NumPy inference
    of the network as it is now, where :func:`agents.policy.numpy_actor` covers it)."""
    import torch

    from agents.policy import numpy_actor

    fast = numpy_actor(model)
    if fast is not None:
        return lambda obs: np.clip(fast(norm(obs)), -1.0, 1.0)

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            a = deterministic_action(model.policy, torch.as_tensor(norm(obs)))
        return np.clip(a.numpy(), -1.0, 1.0)

    return act


def pretrain(
    model: Any,
    env: Any,
    settings: PretrainSettings,
    seed: int = 0,
    evaluate: Any | None = None,
    progress: bool = True,
) -> tuple[Normalizer, np.ndarray, np.ndarray]:
    """Behaviour cloning on the expert's noisy demonstrations, then ``settings.iterations`` DAgger rounds on
    ``env`` (an :class:`agents.envs.AgentVecEnv` with the expert). ``evaluate(norm)`` (optional) returns the
    closed-loop RMSE (N) after each round, logged in ``settings.log``. Returns the observation statistics and
    the aggregated demonstrations (observations, labels)."""
    from tqdm.auto import tqdm

    rng = np.random.default_rng(seed)
    rounds = settings.iterations + 1
    bar = tqdm(total=rounds, desc=f"pretraining on the {settings.expert}", disable=not progress, unit="round")
    x, y = collect(env, None, settings.samples, 1.0, settings, rng)
    norm = Normalizer(x.mean(axis=0), x.var(axis=0))
    for j in range(rounds):
        if j:
            share = settings.beta**j
            xj, yj = collect(env, agent_actor(model, norm), settings.samples, share, settings, rng)
            x, y = np.concatenate([x, xj]), np.concatenate([y, yj])
            if len(x) > settings.max_samples:  # keep a uniform subsample of the aggregate
                keep = np.sort(rng.choice(len(x), settings.max_samples, replace=False))
                x, y = x[keep], y[keep]
        loss = fit(model, x, y, norm, settings, rng)
        entry = {"round": j, "samples": len(x), "loss": loss}
        if evaluate is not None:
            entry["rmse"] = float(evaluate(norm))
        settings.log.append(entry)
        bar.set_postfix({k: f"{v:.3g}" for k, v in entry.items() if k != "round"})
        bar.update()
    bar.close()
    return norm, x, y


def bc_schedule(t: int, weight: float, anneal: int) -> float:
    """The BC term's weight ``t`` steps after the critic's warm-up ended: ``weight`` (also before), falling
    linearly to 0 over ``anneal`` steps; ``anneal = 0`` keeps it constant."""
    if anneal <= 0 or t <= 0:
        return float(weight)
    return float(weight) * max(0.0, 1.0 - t / anneal)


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


def td3_bc_class() -> type:
    """TD3 whose actor loss keeps the demonstrations (TD3+BC, Fujimoto & Gu 2021), for fine-tuning a pretrained
    agent: ``-λ Q(s, π(s)) + w(t) · |π(x) − y|²`` with λ = ``alpha`` / mean |Q| (so the two terms are of one
    scale whatever the reward's), (x, y) drawn from the demonstrations, ``w(t)`` from :meth:`bc_weight`; the actor
    is not updated before ``critic_warmup`` steps. The model saves and loads as a plain TD3 (same networks)."""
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

        def train(self, gradient_steps: int, batch_size: int = 100) -> None:  # SB3's TD3.train, actor loss changed
            self.policy.set_training_mode(True)
            self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
            actor_losses, critic_losses = [], []
            update_actor = self.num_timesteps >= self.critic_warmup
            w = self.bc_weight()
            for _ in range(gradient_steps):
                self._n_updates += 1
                data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
                with th.no_grad():
                    noise = data.actions.clone().data.normal_(0, self.target_policy_noise)
                    noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                    next_actions = (self.actor_target(data.next_observations) + noise).clamp(-1, 1)
                    next_q = th.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                    next_q, _ = th.min(next_q, dim=1, keepdim=True)
                    target_q = data.rewards + (1 - data.dones) * self.gamma * next_q
                current_q = self.critic(data.observations, data.actions)
                critic_loss = sum(F.mse_loss(q, target_q) for q in current_q)
                critic_losses.append(critic_loss.item())
                self.critic.optimizer.zero_grad()
                critic_loss.backward()
                self.critic.optimizer.step()
                if update_actor and self._n_updates % self.policy_delay == 0:
                    q = self.critic.q1_forward(data.observations, self.actor(data.observations))
                    actor_loss = -(self.alpha / q.abs().mean().detach().clamp_min(1e-8)) * q.mean()
                    if w > 0 and self.demo_x is not None:
                        idx = th.randint(len(self.demo_x), (batch_size,))
                        actor_loss = actor_loss + w * bc_loss(self.policy, self.demo_x[idx], self.demo_y[idx])
                    actor_losses.append(actor_loss.item())
                    self.actor.optimizer.zero_grad()
                    actor_loss.backward()
                    self.actor.optimizer.step()
                if self._n_updates % self.policy_delay == 0:
                    polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                    polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
            self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
            self.logger.record("train/bc_weight", w)
            if actor_losses:
                self.logger.record("train/actor_loss", np.mean(actor_losses))
            self.logger.record("train/critic_loss", np.mean(critic_losses))

    return TD3BC
