"""Baseline agents for the ToolReach benchmark: ``random``, ``oracle`` (and ``ppo``, later).

Each module exposes ``make_policy(batch_size, env_kwargs, **options)``, the factory the
benchmark finds through the ``toolreach.agents`` entry points.
"""
