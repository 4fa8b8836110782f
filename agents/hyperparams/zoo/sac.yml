# SAC set up as rl-zoo3 sets up low-dimensional continuous control (method sac-zoo).
# Meant for the residual action mode around good constant gains (ilc-gym rl-study).
# Budget = env steps = ILC trials; validation episodes are charged too.
TT3000DigitalILC-v0: &digital
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 2000   # no gradient step before; the actions come from the policy
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -3.0    # SB3's SAC default: std 0.05 of the normalized action
  # the warm-up acts with the policy's own noisy actions around the base, not SB3's
  # uniform draws over the whole action box (random gains, many divergences)
  warmup: policy
  # the actor's last layer scaled by 0.01, bias 0: the mean starts at the base gains
  init_at_base: true
  normalize: {obs: true, reward: true}
  end_is_terminal: true
  validate_every: 25000
  validation_seeds: 32
TT3000ILC-v0: *digital
Vertical2LinkILC-v0: *digital
