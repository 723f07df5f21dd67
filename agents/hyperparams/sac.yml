# SAC hyperparameters for rl-zoo3 (keyed by env id), read by `catapult train --algo sac`
# and by `python -m rl_zoo3.train --algo sac --env YCatapult-v0 --gym-packages catapult_env
# --conf-file agents/hyperparams/sac.yml` alike (docs/rl.md). policy_kwargs is a YAML mapping,
# which rl-zoo3 passes on as it is.
# One-step episodes: every transition is terminal, so gamma never enters the targets. The
# entropy target is below SB3's default (-2, one nat per action component): a wide policy
# averages the critic over a curved valley of zero miss, which biases its mean (measured in
# docs/inverse.md, "Training the policies").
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
  policy_kwargs: {net_arch: [64, 64]}
  normalize: false
# Up to 5 shots at one target, each observed (the history observation): gamma 0.9 weighs the
# later shots' misses, which a hit spares. The entropy target is that of the one-shot env, per
# action component (three with the yaw).
YCatapultMultiShot-v0: &multishot
  n_timesteps: !!float 4e3
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 30000
  batch_size: 128
  learning_starts: 500
  train_freq: 1
  gradient_steps: 2
  gamma: 0.9
  ent_coef: 'auto'
  target_entropy: -9.0
  policy_kwargs: {net_arch: [128, 128]}
  normalize: false
# The residual variant (agents.residual): the same settings; the action is a correction of the
# Broyden solver's shot.
YCatapultMultiShotResidual-v0: *multishot
