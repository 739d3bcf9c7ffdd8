# CrossQ (sb3-contrib; Bhatt et al. 2024: batch-renormalised critics, no target networks, one gradient step per
# transition) on the MR damper, rl-zoo3 format keyed by env id; see sac.yml for the commands.
MRDamperForceTracking-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], qf=[1024, 1024]))"
