# SAC for rl-baselines3-zoo, one section per ToolReach id (README, "Train with rl-zoo3"):
#   python -m rl_zoo3.train --algo sac --env toolreach/ToolReachGoal-v1 \
#       --gym-packages toolreach_env --conf-file baselines/zoo/sac.yml -f runs/zoo
# (-f: the zoo's log folder, its models and curves; without it the zoo writes ./logs)
# Every key is the zoo's own (env_wrapper, normalize, n_envs, n_timesteps, monitor_kwargs,
# replay_buffer_*, policy_kwargs as Python strings) or a keyword argument of
# stable_baselines3.SAC. Starting values, not tuned on this task: SB3's SAC defaults
# with a shorter horizon (gamma 0.95: a trial's reward follows the action within tens of
# steps) and 10k random steps before learning.

vector: &vector
  # the Dict observation -> the 35-value vector in [-1, 1] (what MlpPolicy takes)
  env_wrapper: toolreach_env.wrappers.VectorObservation
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  n_envs: 1
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.95
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256])"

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

# The goal-conditioned ids: Dict observation (MultiInputPolicy, every entry already in
# [-1, 1], so no normalisation) and hindsight relabelling of the goals.
goal: &goal
  <<: *vector
  env_wrapper: null
  normalize: false
  policy: MultiInputPolicy
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"

# -v1: the observation holds no goal (use these); -v0 leaks the ball into it (kept to reproduce)
toolreach/ToolReachGoal-v1: *goal
toolreach/ToolReachGoalDense-v1: *goal
toolreach/ToolReachGoal-v0: *goal
toolreach/ToolReachGoalDense-v0: *goal
toolreach/ToolReachGoal-v1: *goal
toolreach/ToolReachGoalDense-v1: *goal
