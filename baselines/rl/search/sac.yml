# The SAC search (toolreach tune-rl --space baselines/rl/search/sac.yml): 12 points x 300k env
# steps, each trained once on tuning seed 100 and evaluated on tuning trials (eval_seed 100:
# 9 trials per condition, one per speed, every 100k steps), ranked by the tuning score
# (success, then pick rate, then final error). The benchmark's comparison seeds (0-9) are
# never trained or evaluated here. Keys: baselines/rl/search.py; values of `set` and `search`
# are hyperparameters of baselines/rl/hyperparams/sac.yml (SB3's SAC arguments and the
# training keys).
algo: sac
seeds: [100]
timesteps: 300000
samples: 12
objective: score
scheduler: fifo
set:
  impl: sbx                 # sbx (JAX) trains the same SAC faster (results/bench_rl.json)
  eval_seed: 100
  eval_freq: 100000
  checkpoint_freq: 100000
  speed_zero_fraction: 0.33 # the training variant: a third of the episodes at speed 0
search:
  gamma: [uniform, 0.95, 0.99]             # horizon 20-100 steps (the time to the ball is 144-192)
  n_steps: [choice, 1, 3, 5]               # n-step returns (SB3's NStepReplayBuffer)
  max_episode_steps: [choice, 500, 1000, 3000]  # training episode length (truncations are bootstrapped)
  gradient_steps: [choice, 4, 8, 16]       # update-to-data ratio 0.25, 0.5, 1 (16 envs, train_freq 1)
  learning_rate: [loguniform, 0.0001, 0.001]
