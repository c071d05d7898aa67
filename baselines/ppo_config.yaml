# Hyperparameters of the PPO baseline (baselines/ppo.py). Every key is checked: an unknown
# key is an error. See docs/ppo.md for where these values come from and what was tried.
train:
  # One model for the whole benchmark: each episode draws its condition uniformly from this
  # list; a moving object's speed is uniform in [0, 8] px/step at each reset (the env default).
  conditions: [moving_tool, moving_ball, moving_both]
  env_kwargs: {}            # extra ToolReachEnv arguments (obs_mode is always "vector")
  max_episode_steps: 3000   # env steps per training episode (the protocol's trial length)
  n_envs: 4                 # SubprocVecEnv workers (2 per core on this machine)
  norm_obs: true            # VecNormalize observation statistics (saved beside the model)
  norm_reward: true         # VecNormalize return scaling during training only
  clip_obs: 10.0
  checkpoint_freq: 100000   # env steps between checkpoints (rounded up to whole rollouts)
  keep_checkpoints: 2
  eval_freq: 250000         # env steps between protocol evaluations (0 = off)
  eval_trials: 9            # trials per condition of the fixed evaluation set (one per speed 0..8)
  eval_steps: 3000          # env steps per evaluation trial
  eval_seed: 1000           # base seed of the evaluation set (the benchmark uses seed 0)

ppo:
  # Starting point: the rl-zoo style settings for MuJoCo reaching tasks (normalised
  # observations, small tanh MLP, lambda 0.95, 10 epochs), with a longer horizon because
  # our episodes last 3000 steps, not 50.
  learning_rate: 0.0003
  lr_schedule: linear       # constant or linear (decays to 0 over the run)
  n_steps: 1024             # per env; rollout = n_steps x n_envs = 4096 env steps
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: null
  net_arch: [128, 128]
  activation: tanh          # tanh or relu
  log_std_init: -0.5
  ortho_init: true
