# SAC hyperparameters of the RL baselines, in rl-baselines3-zoo's layout (see ppo.yml): every
# key is a keyword argument of stable_baselines3.SAC, passed through unchanged, or one of the
# training keys (baselines/rl/hyperparams.py:TRAINING_KEYS). See docs/rl.md.
ToolReachMixed-v0:
  # ---- training keys
  n_timesteps: 1000000      # env-step budget; `toolreach train --algo sac --timesteps` overrides it
  n_envs: 16                # scenes stepped at once (batched), or worker processes (subproc)
  vec_env: batched
  normalize:                # VecNormalize, as for PPO (observations; rewards during training)
    norm_obs: true
    norm_reward: true
    clip_obs: 10.0
  conditions: [moving_tool, moving_ball, moving_both]
  speed_levels: 9
  env_kwargs: {}
  max_episode_steps: 3000   # as for PPO: e.g. 1000 for shorter (truncated, bootstrapped) episodes
  speed_zero_fraction: null # as for PPO: e.g. 0.33 oversamples speed 0; null: uniform levels
  checkpoint_freq: 100000
  keep_checkpoints: 2
  save_replay_buffer: true  # the newest checkpoint keeps the buffer (~92 MB at 300k transitions)
  curve_freq: 10000
  eval_freq: 100000
  eval_trials: 9
  eval_steps: 3000
  eval_seed: 1000

  # ---- stable_baselines3.SAC
  # The zoo's continuous-control SAC settings (gSDE-free): 256-unit MLPs, lr 7.3e-4, tau 0.02,
  # automatic entropy; one gradient step per 4 transitions (train_freq 1 vec step = 16
  # transitions, 4 gradient steps) to keep 1M env steps affordable on 2 cores; gamma 0.9
  # as for PPO (the dense reward is a distance, short horizons suffice).
  policy: MlpPolicy
  learning_rate: 0.00073
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  tau: 0.02
  gamma: 0.9
  train_freq: 1
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs:
    net_arch: [256, 256]
