# TD3 on the MR damper (rl-zoo3 format, keyed by env id); see sac.yml for the commands.
MRDamperForceTracking-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.98)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: "dict(net_arch=[128, 128])"
