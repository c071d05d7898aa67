"""Baseline agents for the ToolReach benchmark: ``random``, ``oracle`` (and ``ppo``, later).

Each module exposes ``make_policy(batch_size, env_kwargs, **options)``, the factory the
runner finds through the registry in :mod:`toolreach_env.policy`.
"""
