# SAC on TT3000DigitalILC-v0, tuned by `ilc-gym rl-search` (rl-zoo3's spaces):
# best of 8 Optuna trials, mean eval return -37.753 on eval seeds [2000, 2001]
# after a run of budget 2000 env steps (training + its evaluation episode) on each of
# training seeds [1000, 1001]; the search spent 32640 ILC trials.
# env kwargs of the search: {"robot_family": "train"}
# n_timesteps is capped by the tuner's trial budget, as in the default file.
TT3000DigitalILC-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  n_envs: 8
  buffer_size: 100000
  learning_starts: 400
  gamma: 0.9961526476377193
  learning_rate: 2.137274057677315e-05
  batch_size: 2048
  train_freq: 2
  gradient_steps: 2
  tau: 0.009842928171182245
  policy_kwargs:
    net_arch:
    - 400
    - 300
