# The PPO search (toolreach tune-rl --space baselines/rl/search/ppo.yml): 12 points x 2M env
# steps on tuning seed 100, evaluated on tuning trials (eval_seed 100, every 500k steps),
# ranked by the tuning score. Fixed: a linearly decaying learning rate (lin_<start>, its
# start searched), log_std_init -1 (action std 0.37 at the start instead of 1, which the
# committed PPO collapsed to 0.05-0.08 from), 256x256 policy and value networks. Keys:
# baselines/rl/search.py; values are hyperparameters of baselines/rl/hyperparams/ppo.yml.
algo: ppo
seeds: [100]
timesteps: 2000000
samples: 12
objective: score
scheduler: fifo
set:
  eval_seed: 100
  eval_freq: 500000
  checkpoint_freq: 500000
  speed_zero_fraction: 0.33
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [256, 256]}
    activation_fn: ReLU
    log_std_init: -1.0
    ortho_init: true
search:
  learning_rate: [choice, lin_0.0001, lin_0.0003, lin_0.001]   # linear decay to 0 over the run
  gamma: [uniform, 0.95, 0.99]
  gae_lambda: [choice, 0.9, 0.95, 1.0]     # PPO's multi-step returns (GAE)
  max_episode_steps: [choice, 500, 1000, 3000]
  n_epochs: [choice, 5, 10]                # PPO's update-to-data ratio: passes over each rollout
