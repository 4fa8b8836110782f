# PPO set up as rl-zoo3 sets up low-dimensional continuous control (method ppo-zoo).
# Meant for the residual action mode around good constant gains (ilc-gym rl-study
# passes the task's best constants, chosen on validation seeds, as base_gains).
# Budget = env steps = ILC trials; validation episodes are charged too.
TT3000DigitalILC-v0: &digital
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 128          # 16 x 128 = 2048 steps (51 episodes of 40 trials) per rollout
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch: [64, 64]
    # std exp(-3) = 0.05 of the normalized action: 0.05 decades (12 %) of gain change
    # per trial in the residual mode, where SB3's default (std 1) is a decade; gain
    # noise from trial to trial is costly on this task (rl-zoo3 uses -2 to -3.3 on
    # its low-dimensional tasks, e.g. MountainCarContinuous)
    log_std_init: -3.0
  # observations (log e_max, gains, trial fraction) and rewards on unit scales, as
  # rl-zoo3's `normalize: true`; statistics kept with the model (as JSON)
  normalize: {obs: true, reward: true}
  # the 40th trial ends a tuner's budget: terminal, no bootstrap past it
  end_is_terminal: true
  # PPO's orthogonal init (gain 0.01) already starts the mean at the base gains
  init_at_base: true
  # model selection: every 25,000 steps, the deterministic policy on 32 validation
  # seeds; the best checkpoint is the answer (the test set is never seen)
  validate_every: 25000
  validation_seeds: 32
TT3000ILC-v0: *digital
Vertical2LinkILC-v0: *digital
