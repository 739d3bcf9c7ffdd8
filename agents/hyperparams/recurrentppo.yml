# RecurrentPPO (sb3-contrib, an LSTM policy: memory instead of a stacked history) on the MR damper, rl-zoo3 format
# keyed by env id; see sac.yml for the commands.
MRDamperForceTracking-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpLstmPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], lstm_hidden_size=64, log_std_init=-1.0)"
