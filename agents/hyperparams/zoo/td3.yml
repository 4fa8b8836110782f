# TD3 set up as rl-zoo3 sets up low-dimensional continuous control (method td3-zoo).
# Meant for the residual action mode around good constant gains (ilc-gym rl-study).
# Budget = env steps = ILC trials; validation episodes are charged too.
TT3000DigitalILC-v0: &digital
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  learning_rate: 1.0e-3
  buffer_size: 300000
  learning_starts: 2000   # no gradient step before; the actions come from the policy
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 2
  noise_type: normal      # Gaussian action noise on the normalized action:
  noise_std: 0.05         # 0.05 decades of gain change in the residual mode
  policy_kwargs:
    net_arch: [64, 64]
  warmup: policy
  init_at_base: true
  normalize: {obs: true, reward: true}
  end_is_terminal: true
  validate_every: 25000
  validation_seeds: 32
TT3000ILC-v0: *digital
Vertical2LinkILC-v0: *digital
