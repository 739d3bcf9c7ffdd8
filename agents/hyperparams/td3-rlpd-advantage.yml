# td3-rlpd.yml with critics Q = V(s) + 0.1·A(s, a) (agents.finetune.AdvantageCriticPolicy; Tallec et al. 2019). TD3 fine-tuning of a cloned agent, after RLPD (Ball et al. 2023): the pretraining's transitions seed the buffer
# (--demo-ratio 0.5 of every batch), LayerNorm critics, one update per transition collected (gradient_steps =
# n_envs), exploration noise correlated over the coil's 5 ms, target smoothing below the exploration, no uniform-
# random warm-up (learning_starts 0: the clone acts from the first step). The actor's net_arch is the clone's
# (agents/hyperparams/td3-bc.yml). Recipe and commands: docs/rl.md.
MRDamperForceTracking-v1:
  n_timesteps: !!float 1.5e5
  policy: 'AdvantageCriticPolicy'
  n_envs: 8
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-4
  buffer_size: 500000
  batch_size: 256
  learning_starts: 0
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 8
  policy_delay: 2
  target_policy_noise: 0.05
  target_noise_clip: 0.1
  noise_type: correlated
  noise_std: 0.1
  noise_tau: 0.005
  policy_kwargs: "dict(net_arch=[256, 256], advantage_scale=0.1)"
