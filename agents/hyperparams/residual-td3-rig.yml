# Residual TD3 on the cascade where the cascade's model is wrong (the rig, its variation, perturbed rigs); the recipe
# and its commands: docs/rl.md. Deterministic actor (its output layer starts at zero: the untrained agent is the
# cascade), Gaussian exploration of 0.1 on the correction, no reward normalisation (--reward log).
MRDamperForceTracking-v0:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"
