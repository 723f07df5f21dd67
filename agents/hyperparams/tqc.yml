# TQC (sb3-contrib) hyperparameters for rl-zoo3 (keyed by env id), read by
# `catapult train-seeds --algos tqc` (agents.training) and by `python -m rl_zoo3.train --algo tqc
# --env YCatapult-v0 --gym-packages catapult_env --conf-file agents/hyperparams/tqc.yml` alike
# (docs/rl.md). policy_kwargs is a YAML mapping, which rl-zoo3 passes on as it is.
# SAC's settings (sac.yml, and why), with TQC's distributional critics: 2 critics of 25
# quantiles each, the top 2 quantiles of each dropped from the target (TQC's default), which
# removes the critics' overestimation without a second minimum.
YCatapult-v0:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 30000
  batch_size: 128
  learning_starts: 300
  train_freq: 1
  gradient_steps: 2
  gamma: 0.0
  ent_coef: 'auto'
  target_entropy: -6.0
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: {net_arch: [64, 64], n_critics: 2, n_quantiles: 25}
  normalize: false
# The multi-shot env: SAC's settings for it (sac.yml), with the critics above, and one gradient
# step per shot, not two: an update of the quantile critics (2 x 25 quantiles) is the costly part.
YCatapultMultiShot-v0: &multishot
  n_timesteps: !!float 4e3
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 30000
  batch_size: 128
  learning_starts: 500
  train_freq: 1
  gradient_steps: 1
  gamma: 0.9
  ent_coef: 'auto'
  target_entropy: -9.0
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: {net_arch: [128, 128], n_critics: 2, n_quantiles: 25}
  normalize: false
# The residual variant (agents.residual): the same settings; the action is a correction of the
# Broyden solver's shot.
YCatapultMultiShotResidual-v0: *multishot
