# SAC on the MR damper (rl-zoo3 format, keyed by env id). Used by `mrdamper train --algo sac` and by
#   python -m rl_zoo3.train --algo sac --env MRDamperForceTracking-v0 --gym-packages mr_env --conf-file agents/hyperparams/sac.yml
# gamma 0.98 at `mrdamper train`'s default action repeat of 5 (0.5 ms per agent step): a 25 ms horizon. The reward
# (-(e/3000 N)², about 1e-7 for a 1 N error) is normalised by VecNormalize (norm_reward) so the learning signal is not
# drowned by the entropy bonus.
MRDamperForceTracking-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.98)"
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: "dict(net_arch=[128, 128])"
