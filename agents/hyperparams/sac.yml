# SAC on TT3000ILC-v0 (rl-zoo style). Budget = env steps = ILC trials.
TT3000ILC-v0: &tt3000
  n_timesteps: 50000
  policy: MlpPolicy
  n_envs: 8
  learning_rate: 3.0e-4
  buffer_size: 100000
  learning_starts: 400   # clamped to half the budget
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  policy_kwargs:
    net_arch: [64, 64]
# The vertical arm reuses the TT3000 entry: not tuned separately.
Vertical2LinkILC-v0: *tt3000
# The sampled-data task reuses the TT3000 entry: not tuned separately.
TT3000DigitalILC-v0: *tt3000
