# Residual SAC on the cascade where the cascade's model is wrong: the rig, its plant variation and rigs with their
# Bouc–Wen parameters perturbed (the recipe and its commands: docs/rl.md). No reward normalisation: the training
# reward is a fixed transform (--reward log --reward-error-scale 3); small initial exploration (log_std_init) so the
# untrained agent stays near its base.
MRDamperForceTracking-v0:
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 500000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: "auto_0.01"
  policy_kwargs: "dict(net_arch=[256, 256])"
