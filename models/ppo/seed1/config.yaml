seed: 1
timesteps: 2000000
train:
  conditions:
  - moving_tool
  - moving_ball
  - moving_both
  env_kwargs: {}
  max_episode_steps: 3000
  n_envs: 4
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  checkpoint_freq: 100000
  keep_checkpoints: 2
  eval_freq: 200000
  eval_trials: 9
  eval_steps: 3000
  eval_seed: 1000
ppo:
  learning_rate: 0.000104
  lr_schedule: constant
  n_steps: 512
  batch_size: 128
  n_epochs: 5
  gamma: 0.9
  gae_lambda: 1.0
  clip_range: 0.3
  ent_coef: 0.0
  vf_coef: 0.95
  max_grad_norm: 0.9
  target_kl: null
  net_arch:
  - 128
  - 128
  activation: relu
  log_std_init: 0.0
  ortho_init: true
versions:
  python: 3.11.7
  numpy: 2.4.6
  gymnasium: 1.4.0
  pymunk: 7.4.0
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
command: /work/main/toolreach_env/cli.py train-ppo --seed 1 --timesteps 2000000 --out
  /work/main/models/ppo/seed1
env_id_note: MixedConditionEnv over ToolReachEnv(obs_mode='vector')
