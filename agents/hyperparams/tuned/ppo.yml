# PPO on TT3000DigitalILC-v0, tuned by `ilc-gym rl-search` (rl-zoo3's spaces):
# best of 16 Optuna trials, mean eval return -32.514 on eval seeds [2000, 2001]
# after a run of budget 2000 env steps (training + its evaluation episode) on each of
# training seeds [1000, 1001]; the search spent 65024 ILC trials.
# env kwargs of the search: {"robot_family": "train"}
# n_timesteps is capped by the tuner's trial budget, as in the default file.
TT3000DigitalILC-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 16
  batch_size: 64
  n_steps: 32
  gamma: 0.9724869853341179
  gae_lambda: 0.9780769612166813
  learning_rate: 1.1216419299193598e-05
  ent_coef: 7.930904462173101e-08
  clip_range: 0.4
  n_epochs: 5
  max_grad_norm: 1.5448653410607944
  policy_kwargs:
    net_arch:
      pi:
      - 256
      - 256
      vf:
      - 256
      - 256
