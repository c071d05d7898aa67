"""The RL baselines: stable-baselines3 algorithms trained on ToolReach's vector observation.

One module per concept, each thin over stable-baselines3:

* :mod:`~baselines.rl.algos`: algorithm name -> SB3 class, and its hyperparameter file.
* :mod:`~baselines.rl.hyperparams`: reads ``hyperparams/<algo>.yml`` (rl-baselines3-zoo's
  layout: SB3's own keyword arguments plus a few training keys), checks the names, passes
  them through.
* :mod:`~baselines.rl.envs`: the training distribution (mixed conditions, protocol speeds,
  its own seed stream) and the choice of vectorised env.
* :mod:`~baselines.rl.batched`: stable-baselines3's ``VecEnv`` over the batched in-process
  env of :mod:`toolreach_env.vector`.
* :mod:`~baselines.rl.policy`: a trained model and its normalisation statistics as the
  benchmark's policy (the ``ppo`` and ``sac`` agents).
* :mod:`~baselines.rl.callbacks`: learning curve, protocol evaluation and checkpoints at
  rollout ends.
* :mod:`~baselines.rl.saving`: a training directory's models: checkpoints, the final model
  and its digests (a model before its statistics, the state last), written through
  :mod:`toolreach_env.benchmark.files`.
* :mod:`~baselines.rl.train`: the experiment object (``Experiment``: set up or resume, learn,
  save, in rl-baselines3-zoo's spirit), the run directory and its lock; ``train()`` runs one.
* :mod:`~baselines.rl.commands`: the ``toolreach train`` subcommand (alias ``train-ppo``).

Importing the package imports neither torch nor stable-baselines3; each module imports them
when it needs them, so listing agents and commands stays fast.
"""
