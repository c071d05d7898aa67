"""toolreach_env: the ToolReach world, a Gymnasium environment (pymunk physics, pygame rendering).

The world knows nothing of agents or of the benchmark; the agent-agnostic harness lives in
:mod:`toolreach_env.benchmark`, which is imported only when asked for.

Importing the package registers the ids ``toolreach/ToolReach-v0`` (moving tool and ball),
``toolreach/ToolReachStatic-v0``, ``toolreach/ToolReachMovingTool-v0``,
``toolreach/ToolReachMovingBall-v0`` and ``toolreach/ToolReachMovingBoth-v0``, and the
goal-conditioned ``toolreach/ToolReachGoal-v1`` (sparse reward) and
``toolreach/ToolReachGoalDense-v1`` (:mod:`toolreach_env.goal`), whose observation holds no
goal, beside their ``-v0`` forms, which leak the goal into the observation (kept so that
results obtained with them reproduce). Each id's
``vector_entry_point`` is the batched env (:mod:`toolreach_env.vector`, and its goal form), so
``gym.make_vec(id, num_envs=8, vectorization_mode="vector_entry_point")`` steps 8 scenes in
one call.
"""

from importlib import metadata
from types import MappingProxyType

from gymnasium.envs.registration import register, registry

from toolreach_env.conditions import CONDITIONS, DEFAULT_GEOMETRY, MAX_EPISODE_STEPS, Geometry
from toolreach_env.config import EnvConfig
from toolreach_env.env import ToolReachEnv
from toolreach_env.goal import ToolReachGoalEnv
from toolreach_env.layout import sample_start
from toolreach_env.planar import forward_kinematics, wrap_angle
from toolreach_env.wrappers import VectorObservation, vector_observation

ENV_IDS = MappingProxyType(
    {
        "toolreach/ToolReach-v0": "moving_both",
        "toolreach/ToolReachStatic-v0": "static",
        "toolreach/ToolReachMovingTool-v0": "moving_tool",
        "toolreach/ToolReachMovingBall-v0": "moving_ball",
        "toolreach/ToolReachMovingBoth-v0": "moving_both",
    }
)
GOAL_ENV_IDS = MappingProxyType(
    {
        "toolreach/ToolReachGoal-v0": "sparse",
        "toolreach/ToolReachGoalDense-v0": "dense",
        "toolreach/ToolReachGoal-v1": "sparse",
        "toolreach/ToolReachGoalDense-v1": "dense",
    }
)
"""Goal-conditioned ids -> their reward mode (condition ``static`` unless given)."""
GOAL_LEAKING_ENV_IDS = frozenset({"toolreach/ToolReachGoal-v0", "toolreach/ToolReachGoalDense-v0"})
"""The goal ids whose ``observation`` holds the ball (the goal): use their ``-v1`` forms, which do not."""

try:
    __version__ = metadata.version("toolreach")
except metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

for _id, _condition in ENV_IDS.items():
    if _id not in registry:
        register(
            id=_id,
            entry_point="toolreach_env.env:ToolReachEnv",
            vector_entry_point="toolreach_env.vector:ToolReachVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"condition": _condition},
        )
for _id, _reward in GOAL_ENV_IDS.items():
    if _id not in registry:
        # -v0's kwargs stay what they were (the class default keeps the goal in the observation)
        _goal_free = {} if _id in GOAL_LEAKING_ENV_IDS else {"goal_in_observation": False}
        register(
            id=_id,
            entry_point="toolreach_env.goal:ToolReachGoalEnv",
            vector_entry_point="toolreach_env.goal:ToolReachGoalVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"reward_mode": _reward, **_goal_free},
        )

__all__ = [
    "CONDITIONS",
    "DEFAULT_GEOMETRY",
    "ENV_IDS",
    "EnvConfig",
    "GOAL_ENV_IDS",
    "GOAL_LEAKING_ENV_IDS",
    "Geometry",
    "MAX_EPISODE_STEPS",
    "ToolReachEnv",
    "ToolReachGoalEnv",
    "VectorObservation",
    "__version__",
    "forward_kinematics",
    "sample_start",
    "vector_observation",
    "wrap_angle",
]
