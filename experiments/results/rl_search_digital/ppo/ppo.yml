# PPO on TT3000DigitalILC-v0, tuned by `ilc-gym rl-search` (rl-zoo3's spaces):
# best of 16 Optuna trials, mean eval return -12.910 on eval seeds [2000, 2001]
# after a run of budget 2000 env steps (training + its evaluation episode) on each of
# training seeds [1000, 1001]; the search spent 65024 ILC trials.
# n_timesteps is capped by the tuner's trial budget, as in the default file.
TT3000DigitalILC-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 16
  batch_size: 512
  n_steps: 32
  gamma: 0.9893826278318353
  gae_lambda: 0.9976433079542188
  learning_rate: 1.137327087954724e-05
  ent_coef: 9.96577836291203e-07
  clip_range: 0.1
  n_epochs: 20
  max_grad_norm: 1.4737095583457787
  policy_kwargs:
    net_arch:
      pi:
      - 64
      - 64
      vf:
      - 64
      - 64
