# TD3 fine-tuning of an agent pretrained on the cascade (mrdamper train --algo td3 --config agents/hyperparams/td3-bc.yml
# --pretrain cascade ...; the recipe and its commands: docs/rl.md). No reward normalisation: the training reward is a
# fixed transform (--reward log); the observation statistics are the demonstrations', frozen.
MRDamperForceTracking-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 32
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
  noise_std: 0.05
  policy_kwargs: "dict(net_arch=[256, 256])"
