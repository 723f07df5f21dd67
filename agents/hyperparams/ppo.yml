# PPO hyperparameters for rl-zoo3 (keyed by env id), read by `catapult train --algo ppo`
# and by `python -m rl_zoo3.train --algo ppo --env YCatapult-v0 --gym-packages catapult_env
# --conf-file agents/hyperparams/ppo.yml` alike (docs/rl.md). policy_kwargs is a YAML mapping,
# which rl-zoo3 passes on as it is.
# One-step episodes: the advantage is the reward minus the value of the target, so gamma and
# gae_lambda do not matter.
YCatapult-v0:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 64
  n_epochs: 10
  learning_rate: !!float 1e-3
  gamma: 0.0
  gae_lambda: 1.0
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}
  normalize: false
