# Residual SAC on the cascade (mrdamper train --algo sac --residual cascade --config agents/hyperparams/residual-sac.yml).
# As sac.yml but without reward normalisation: the base already tracks to about 1 N, and a normalised reward
# made the correction noisier. Final evaluation line after 150k steps: 1.7 N with sac.yml
# (mrdamper train --algo sac --residual cascade --timesteps 150000), 1.1 N with this file.
MRDamperForceTracking-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: "dict(net_arch=[128, 128])"
