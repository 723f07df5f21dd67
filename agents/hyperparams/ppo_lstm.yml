# RecurrentPPO (sb3-contrib, rl-zoo3's `ppo_lstm`) hyperparameters for rl-zoo3 (keyed by env
# id), read by `catapult train-seeds --algos ppo_lstm` (agents.training) and by
# `python -m rl_zoo3.train --algo ppo_lstm --env YCatapultMultiShot-v0 --gym-packages
# catapult_env --conf-file agents/hyperparams/ppo_lstm.yml` alike (docs/rl.md).
# The multi-shot env, up to 5 shots at one target: the LSTM carries what the shots so far
# taught (the observation holds them too). gamma 0.9 weighs the later shots' misses, which a hit
# spares; rollouts of 512 shots, about 150 episodes.
YCatapultMultiShot-v0:
  n_timesteps: !!float 4e3
  policy: 'MlpLstmPolicy'
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  learning_rate: !!float 1e-3
  gamma: 0.9
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], lstm_hidden_size: 64, log_std_init: -1.0}
  normalize: false
