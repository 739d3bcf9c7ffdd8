# PPO fine-tuning of a clone with a KL term to it (agents.ppo_kl; the commands: docs/rl.md, "PPO with a KL term to
# the clone"). The policy is a TD3 actor's network with a Gaussian around it (σ₀ = exp(-2.3) ≈ 0.1, white: the
# coil filters it), so --init-from copies the clone in; kl_coef weighs KL(π ‖ π_clone). ent_coef carries the KL
# term (it must be > 0) and is otherwise negligible. No reward normalisation (--reward log --reward-gain 0.01 keeps
# the values O(1)); the observation statistics are the clone's, frozen.
MRDamperForceTracking-v0:
  n_timesteps: !!float 1e6
  policy: 'KLActorCriticPolicy'
  n_envs: 32
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 512
  batch_size: 4096
  n_epochs: 5
  learning_rate: !!float 3e-5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: !!float 1e-4
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-2.3, kl_coef=1.0)"
