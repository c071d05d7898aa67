algo: ppo
env: ToolReachMixed-v0
seed: 2
hyperparams:
  n_timesteps: 10000000
  n_envs: 32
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
  save_replay_buffer: false
  curve_freq: 10000
  eval_freq: 200000
  eval_trials: 9
  eval_steps: 3000
  eval_seed: 1000
  policy: MlpPolicy
  learning_rate: 0.000104
  n_steps: 64
  batch_size: 128
  n_epochs: 5
  gamma: 0.9
  gae_lambda: 1.0
  clip_range: 0.3
  ent_coef: 0.0
  vf_coef: 0.95
  max_grad_norm: 0.9
  target_kl: null
  policy_kwargs:
    net_arch:
      pi:
      - 128
      - 128
      vf:
      - 128
      - 128
    activation_fn: ReLU
    log_std_init: 0.0
    ortho_init: true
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
command: .venv/bin/toolreach train --algo ppo --seed 2 --timesteps 10000000 --out
  models/ppo/seed2 --resume
