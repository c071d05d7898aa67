algo: sac
env: ToolReachMixed-v0
seed: 1
hyperparams:
  n_timesteps: 1000000
  n_envs: 16
  vec_env: batched
  normalize:
    norm_obs: true
    norm_reward: true
    clip_obs: 10.0
  conditions:
  - moving_tool
  - moving_ball
  - moving_both
  speed_levels: 9
  env_kwargs: {}
  max_episode_steps: 3000
  checkpoint_freq: 100000
  keep_checkpoints: 2
  save_replay_buffer: true
  curve_freq: 10000
  eval_freq: 100000
  eval_trials: 9
  eval_steps: 3000
  eval_seed: 1000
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
    net_arch:
    - 256
    - 256
system_info:
  OS: 'Linux-6.18.44-fc-v2771-x86_64-with-glibc2.36 # 1 SMP PREEMPT_DYNAMIC @0'
  Python: 3.11.7
  Stable-Baselines3: 2.9.2
  PyTorch: 2.13.0+cpu
  GPU Enabled: 'False'
  Numpy: 2.4.6
  Cloudpickle: 3.1.3
  Gymnasium: 1.4.0
  pymunk: 7.4.0
command: .venv/bin/toolreach train --algo sac --seed 1 --timesteps 1000000 --out models/sac/seed1
  --resume
