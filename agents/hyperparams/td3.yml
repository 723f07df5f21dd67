# TD3 hyperparameters for rl-zoo3 (keyed by env id), read by `catapult train --algo td3`
# and by `python -m rl_zoo3.train --algo td3 --env YCatapult-v0 --gym-packages catapult_env
# --conf-file agents/hyperparams/td3.yml` alike (docs/rl.md). policy_kwargs is a YAML mapping,
# which rl-zoo3 passes on as it is.
# One-step episodes: every transition is terminal, so gamma never enters the targets. The
# target policy noise is small because the miss is a sharp V in the action: smoothing the
# critic over a wide band blurs where its minimum lies.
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
  noise_type: 'normal'
  noise_std: 0.1
  target_policy_noise: 0.05
  target_noise_clip: 0.1
  policy_kwargs: {net_arch: [64, 64]}
  normalize: false
# Up to 5 shots at one target, each observed (the history observation): gamma 0.9 weighs the
# later shots' misses, which a hit spares.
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
  noise_type: 'normal'
  noise_std: 0.1
  target_policy_noise: 0.05
  target_noise_clip: 0.1
  policy_kwargs: {net_arch: [128, 128]}
  normalize: false
# The residual variant (agents.residual): the same settings; the action is a correction of the
# Broyden solver's shot, so the random actions before learning_starts explore around its aim.
YCatapultMultiShotResidual-v0: *multishot
