"""toolreach_env: the ToolReach Gymnasium environment (pymunk physics, pygame rendering).

Importing the package registers the ids ``toolreach/ToolReach-v0`` (moving tool and ball),
``toolreach/ToolReachStatic-v0``, ``toolreach/ToolReachMovingTool-v0``,
``toolreach/ToolReachMovingBall-v0`` and ``toolreach/ToolReachMovingBoth-v0``.
"""

from types import MappingProxyType

from gymnasium.envs.registration import register, registry

from toolreach_env.env import CONDITIONS, ToolReachEnv, forward_kinematics, sample_start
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
MAX_EPISODE_STEPS = 3000

for _id, _condition in ENV_IDS.items():
    if _id not in registry:
        register(
            id=_id,
            entry_point="toolreach_env.env:ToolReachEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"condition": _condition},
        )

__all__ = [
    "CONDITIONS",
    "ENV_IDS",
    "MAX_EPISODE_STEPS",
    "ToolReachEnv",
    "VectorObservation",
    "forward_kinematics",
    "sample_start",
    "vector_observation",
]
