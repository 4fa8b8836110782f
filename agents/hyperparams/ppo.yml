# PPO on TT3000ILC-v0 (rl-zoo style: one entry per env id). Budget = env steps = ILC trials.
TT3000ILC-v0: &tt3000
  n_timesteps: 200000  # capped by the tuner's trial budget
  policy: MlpPolicy
  n_envs: 16           # batched kernel runs per env step
  n_steps: 128         # 16 x 128 = 2048 steps per rollout (clamped to fit small budgets)
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch: [64, 64]
# The vertical arm reuses the TT3000 entry: not tuned separately.
Vertical2LinkILC-v0: *tt3000
# The sampled-data task reuses the TT3000 entry: not tuned separately.
TT3000DigitalILC-v0: *tt3000
