# PPO hyperparameters of the RL baselines, in rl-baselines3-zoo's layout: one section per
# training env; in it, every key is a keyword argument of stable_baselines3.PPO, passed
# through unchanged, or one of the training keys (baselines/rl/hyperparams.py:TRAINING_KEYS).
# Names are checked: an unknown key is an error. See docs/rl.md for where the values come
# from and what was tried.
ToolReachMixed-v0:
  # ---- training keys
  n_timesteps: 10000000     # env-step budget; `toolreach train --timesteps` overrides it
  n_envs: 32                # scenes stepped at once (batched), or worker processes (subproc)
  vec_env: batched          # every scene in the learner's process; `--vec-env subproc`: one worker each
  normalize:                # VecNormalize arguments (statistics saved beside the model;
    norm_obs: true          # rewards are scaled during training only)
    norm_reward: true
    clip_obs: 10.0
  # One model for the whole benchmark: each episode draws its condition uniformly from this
  # list, and its moving objects' speed like the protocol: an integer uniform in 0..8 px/step
  # (speed 0 starts them within reach, as the protocol's speed-0 trials).
  conditions: [moving_tool, moving_ball, moving_both]
  speed_levels: 9
  env_kwargs: {}            # extra ToolReachEnv arguments (obs_mode is always "vector")
  max_episode_steps: 3000   # env steps per training episode (the protocol's trial length); shorter
                            # episodes (e.g. 1000) are truncated, flagged, and bootstrapped
  speed_zero_fraction: null # training variant: fraction of episodes at speed 0, e.g. 0.33 (the others
                            # uniform over 1..8); null: all 9 levels equally likely. The evaluation
                            # always runs the protocol's trials.
  checkpoint_freq: 100000   # env steps between checkpoints (at the next rollout end)
  keep_checkpoints: 2
  save_replay_buffer: false # (off-policy algorithms only)
  curve_freq: 10000         # env steps between lines of curve.jsonl
  eval_freq: 200000         # env steps between protocol evaluations (0 = off)
  eval_trials: 9            # trials per condition of the fixed evaluation set (one per speed 0..8)
  eval_steps: 3000          # env steps per evaluation trial
  eval_seed: 1000           # base seed of the evaluation set (the benchmark uses seed 0)

  # ---- stable_baselines3.PPO
  # Tuned briefly (docs/rl.md): the rl-zoo PPO settings for Reacher (short horizon
  # gamma 0.9, lambda 1.0, lr 1.04e-4, clip 0.3, 5 epochs, vf_coef 0.95, max_grad_norm 0.9)
  # beat the MuJoCo-style defaults (gamma 0.99 / 0.995) on 200k-step runs; relu MLP with
  # 128 units (the 256-unit version tried does not fit 3 models in the 5 MB budget).
  policy: MlpPolicy
  learning_rate: 0.000104   # or lin_0.000104: decays linearly to 0 over the run
  n_steps: 64               # per env; rollout = n_steps x n_envs = 2048 env steps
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
    net_arch: {pi: [128, 128], vf: [128, 128]}
    activation_fn: ReLU     # a torch.nn class
    log_std_init: 0.0
    ortho_init: true
