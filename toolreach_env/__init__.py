"""toolreach_env: the ToolReach world, a Gymnasium environment (pymunk physics, pygame rendering).

The world knows nothing of agents or of the benchmark; the agent-agnostic harness lives in
:mod:`toolreach_env.benchmark`, which is imported only when asked for.

Importing the package registers the ids ``toolreach/ToolReach-v0`` (moving tool and ball),
``toolreach/ToolReachStatic-v0``, ``toolreach/ToolReachMovingTool-v0``,
``toolreach/ToolReachMovingBall-v0`` and ``toolreach/ToolReachMovingBoth-v0``, and the
goal-conditioned ``toolreach/ToolReachGoal-v1`` (sparse reward) and
``toolreach/ToolReachGoalDense-v1`` (:mod:`toolreach_env.goal`), whose observation holds no
goal, beside their ``-v0`` forms, which leak the goal into the observation (kept so that
results obtained with them reproduce). Every id has a ``-v1``: the world where the walls stop
a held tool (``held_tool_walls=True``, :data:`ID_VERSIONS`); the ``-v0`` ids keep the world in
which it passes through them, so their episodes stay as they were. The goal ids' ``-v1`` are
new in this development version and unreleased, and have both changes. Each id's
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

ID_VERSIONS = MappingProxyType({0: MappingProxyType({}), 1: MappingProxyType({"held_tool_walls": True})})
"""Id version -> the env arguments it fixes (besides the condition or reward mode); any change
that alters episodes is a new version (CHANGELOG.md), the older ones stay as they were."""
_CONDITION_NAMES = {
    "ToolReach": "moving_both",
    "ToolReachStatic": "static",
    "ToolReachMovingTool": "moving_tool",
    "ToolReachMovingBall": "moving_ball",
    "ToolReachMovingBoth": "moving_both",
}
_GOAL_NAMES = {"ToolReachGoal": "sparse", "ToolReachGoalDense": "dense"}
ENV_IDS = MappingProxyType(
    {f"toolreach/{name}-v{v}": c for v in ID_VERSIONS for name, c in _CONDITION_NAMES.items()}
)
"""Ids -> their condition, every version."""
GOAL_ENV_IDS = MappingProxyType(
    {f"toolreach/{name}-v{v}": r for v in ID_VERSIONS for name, r in _GOAL_NAMES.items()}
)
"""Goal-conditioned ids -> their reward mode (condition ``static`` unless given), every version."""
GOAL_LEAKING_ENV_IDS = frozenset({"toolreach/ToolReachGoal-v0", "toolreach/ToolReachGoalDense-v0"})
"""The goal ids whose ``observation`` holds the ball (the goal): use their ``-v1`` forms, which do not."""


def id_kwargs(env_id: str) -> dict[str, object]:
    """The env arguments that version ``-vN`` of ``env_id`` fixes (empty for ``-v0``)."""
    return dict(ID_VERSIONS[int(env_id.rsplit("-v", 1)[1])])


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
            kwargs={"condition": _condition, **id_kwargs(_id)},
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
            kwargs={"reward_mode": _reward, **_goal_free, **id_kwargs(_id)},
        )

__all__ = [
    "CONDITIONS",
    "DEFAULT_GEOMETRY",
    "ENV_IDS",
    "EnvConfig",
    "GOAL_ENV_IDS",
    "GOAL_LEAKING_ENV_IDS",
    "Geometry",
    "ID_VERSIONS",
    "MAX_EPISODE_STEPS",
    "ToolReachEnv",
    "ToolReachGoalEnv",
    "VectorObservation",
    "__version__",
    "forward_kinematics",
    "id_kwargs",
    "sample_start",
    "vector_observation",
    "wrap_angle",
]
