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
  eval_freq: 200000         # env steps between protocol evaluations (0 = off)
  eval_trials: 9            # trials per condition of the fixed evaluation set (one per speed 0..8)
  eval_steps: 3000          # env steps per evaluation trial
  eval_seed: 1000           # base seed of the evaluation set (the benchmark uses seed 0)

ppo:
  # Tuned briefly (docs/ppo.md): the rl-zoo PPO settings for Reacher (short horizon
  # gamma 0.9, lambda 1.0, lr 1.04e-4, clip 0.3, 5 epochs, vf_coef 0.95, max_grad_norm 0.9)
  # beat the MuJoCo-style defaults (gamma 0.99 / 0.995) on 200k-step runs; relu MLP with
  # 128 units (the 256-unit version tried does not fit 3 models in the 5 MB budget).
  learning_rate: 0.000104
  lr_schedule: constant     # constant or linear (decays to 0 over the run)
  n_steps: 512              # per env; rollout = n_steps x n_envs = 2048 env steps
  batch_size: 128
  n_epochs: 5
  gamma: 0.9
  gae_lambda: 1.0
  clip_range: 0.3
  ent_coef: 0.0
  vf_coef: 0.95
  max_grad_norm: 0.9
  target_kl: null
  net_arch: [128, 128]
  activation: relu          # tanh or relu
  log_std_init: 0.0
  ortho_init: true
