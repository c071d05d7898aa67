# PPO for rl-baselines3-zoo, one section per ToolReach id (README, "Train with rl-zoo3"):
#   python -m rl_zoo3.train --algo ppo --env toolreach/ToolReachStatic-v0 \
#       --gym-packages toolreach_env --conf-file baselines/zoo/ppo.yml -f runs/zoo
# (-f: the zoo's log folder, its models and curves; without it the zoo writes ./logs)
# Every key is the zoo's own (env_wrapper, normalize, n_envs, n_timesteps, monitor_kwargs,
# policy_kwargs as a Python string) or a keyword argument of stable_baselines3.PPO.
# The values are those of the committed PPO baseline (baselines/rl/hyperparams/ppo.yml,
# docs/rl.md), which was trained on the three moving conditions at once; here each id is
# trained on its own condition, with no further tuning.

vector: &vector
  # the Dict observation -> the 35-value vector in [-1, 1] (what MlpPolicy takes)
  env_wrapper: toolreach_env.wrappers.VectorObservation
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  n_envs: 4
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  learning_rate: !!float 1.04e-4
  n_steps: 512
  batch_size: 128
  n_epochs: 5
  gamma: 0.9
  gae_lambda: 1.0
  clip_range: 0.3
  ent_coef: 0.0
  vf_coef: 0.95
  max_grad_norm: 0.9
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.ReLU, log_std_init=0.0, ortho_init=True)"

toolreach/ToolReach-v0: *vector
toolreach/ToolReachStatic-v0: *vector
toolreach/ToolReachMovingTool-v0: *vector
toolreach/ToolReachMovingBall-v0: *vector
toolreach/ToolReachMovingBoth-v0: *vector
# -v1: the same world but the walls stop a held tool (held_tool_walls=True); the same settings
toolreach/ToolReach-v1: *vector
toolreach/ToolReachStatic-v1: *vector
toolreach/ToolReachMovingTool-v1: *vector
toolreach/ToolReachMovingBall-v1: *vector
toolreach/ToolReachMovingBoth-v1: *vector

# The goal-conditioned ids keep their Dict observation (MultiInputPolicy); every entry is
# already in [-1, 1], so only rewards are normalised.
goal: &goal
  <<: *vector
  env_wrapper: null
  normalize: {norm_obs: false, norm_reward: true}
  policy: MultiInputPolicy

# -v1: the observation holds no goal (use these); -v0 leaks the ball into it (kept to reproduce)
toolreach/ToolReachGoal-v1: *goal
toolreach/ToolReachGoalDense-v1: *goal
toolreach/ToolReachGoal-v0: *goal
toolreach/ToolReachGoalDense-v0: *goal
toolreach/ToolReachGoal-v1: *goal
toolreach/ToolReachGoalDense-v1: *goal
