"""Fault injection, the arena: with ``held_tool_walls`` (the ``-v1`` ids) a held tool swung at
the walls stays inside them.

The probe of the red-team review: a tool grasped at the edge of ``grasp_radius`` and pointing
along the last link, then the stretched arm swung at a wall, carried the tip 10.8 px beyond
it with every default and 56-108 px with a larger radius (which had no upper bound). The
``-v0`` world (``held_tool_walls=False``, the default) keeps that behaviour, so its episodes
and every record made with it stay as they were.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from toolreach_env import ENV_IDS, GOAL_ENV_IDS
from toolreach_env.config import EnvConfig
from toolreach_env.env import ToolReachEnv
from toolreach_env.vector import ToolReachVectorEnv

REPO = Path(__file__).resolve().parents[1]


WALLS = {"condition": "static", "start_angles": (0, 0, 0, 90), "held_tool_walls": True}
"""The swing's env arguments, in the -v1 world."""


def _swing_at_the_wall(env: gym.Env | ToolReachVectorEnv, radius: float, steps: int = 300) -> float:
    """px: the farthest a held tool got beyond a wall (<= 0: inside) over ``steps`` steps.

    The last link points up, the tool's origin sits 0.99 x ``radius`` above the hand and the
    tool points up too: the first step grasps it, the next hundred straighten the arm
    towards the right wall (the tool in line with it), the rest sweep every joint while the
    last one keeps pushing.
    """
    options = {
        "tool_pos": [420.0, 80.0 + 0.99 * radius],
        "tool_angle": math.pi / 2,
        "ball_pos": [-300.0, -300.0],
    }
    worst = -math.inf
    vector = isinstance(env, ToolReachVectorEnv)
    env.reset(seed=0, options=options)
    for k in range(steps):
        if k < 100:
            action = np.array([0.0, 0.0, 0.0, -1.0])
        else:
            action = np.array([math.sin(k / 7), math.cos(k / 5), math.sin(k / 3), -1.0])
        *_, info = env.step(action[None] if vector else action)
        grasped = bool(np.all(info["grasped"]))
        scene = env.unwrapped._scenes.state[0] if vector else env.unwrapped._scene.state
        if grasped:
            worst = max(worst, float(np.abs(np.asarray(scene[16:20])).max()) - 650.0)
    assert worst > -math.inf, "the tool was never grasped"
    return worst


@pytest.mark.parametrize("radius", [15.0, 60.0])
def test_a_held_tool_swung_at_a_wall_stays_inside_the_arena(radius):
    env = ToolReachEnv(grasp_radius=radius, **WALLS)
    assert _swing_at_the_wall(env, radius) <= 1e-9


def test_the_batched_env_stops_a_held_tool_at_the_wall_as_the_single_env_does():
    kwargs = dict(WALLS, grasp_radius=60.0)
    single = _swing_at_the_wall(ToolReachEnv(**kwargs), 60.0)
    batched = _swing_at_the_wall(ToolReachVectorEnv(1, **kwargs), 60.0)
    assert batched == single and batched <= 1e-9


def test_a_held_tool_touches_the_wall_it_is_pushed_against():
    """The wall stops the tool at the wall, not short of it: the arm moves until the tip touches."""
    env = ToolReachEnv(grasp_radius=15.0, **WALLS)
    assert _swing_at_the_wall(env, 15.0, steps=100) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("radius", [15.0, 60.0])
def test_by_default_a_held_tool_passes_the_wall_by_its_grasp_offset_as_in_v0(radius):
    """The -v0 world (the default): arm and tool stretched reach the half-width exactly, so a
    tool grasped 0.99 x radius beyond the hand ends about that far beyond the wall, in the
    single and the batched env alike."""
    kwargs = dict(WALLS, grasp_radius=radius, held_tool_walls=False)
    default = {k: v for k, v in kwargs.items() if k != "held_tool_walls"}
    single = _swing_at_the_wall(ToolReachEnv(**default), radius)
    assert single == _swing_at_the_wall(ToolReachEnv(**kwargs), radius)
    assert single == _swing_at_the_wall(ToolReachVectorEnv(1, **default), radius)
    assert single == pytest.approx(0.99 * radius, abs=0.01 * radius)


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_the_v1_ids_stop_a_held_tool_at_the_walls_and_the_v0_ids_let_it_pass(version):
    ids = [env_id for env_id in (*ENV_IDS, *GOAL_ENV_IDS) if env_id.endswith(version)]
    assert len(ids) == 7
    for env_id in ids:
        env = gym.make(env_id).unwrapped
        inner = env._env if env_id in GOAL_ENV_IDS else env
        assert inner.config.held_tool_walls is (version == "v1")
        envs = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point")
        batched = envs._vec if env_id in GOAL_ENV_IDS else envs
        assert batched.config.held_tool_walls is (version == "v1")
    swing = gym.make(f"toolreach/ToolReachStatic-{version}", grasp_radius=60.0, start_angles=(0, 0, 0, 90))
    beyond = _swing_at_the_wall(swing, 60.0)
    assert beyond <= 1e-9 if version == "v1" else beyond > 59.0


@pytest.mark.parametrize("value", [1, 0, 1.0, "true", None])
def test_a_held_tool_walls_other_than_a_bool_is_refused_in_one_line(value):
    with pytest.raises(ValueError, match=r"^held_tool_walls=.* is invalid: expected True or False$"):
        ToolReachEnv(held_tool_walls=value)
    assert EnvConfig(held_tool_walls=np.bool_(True)).held_tool_walls is True


@pytest.mark.parametrize("radius", [60.0001, 100.0, 1e9])
def test_a_grasp_radius_beyond_the_start_clearance_is_refused_naming_the_bound(radius):
    with pytest.raises(
        ValueError, match=r"grasp_radius=.* is invalid: expected a float in \(0, 60\] px"
    ) as err:
        EnvConfig(grasp_radius=radius)
    assert "\n" not in str(err.value) and "60 px from the hand" in str(err.value)


def _soak_module():
    spec = importlib.util.spec_from_file_location("soak_arena", REPO / "scripts" / "soak_arena.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules["soak_arena"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_a_short_arena_soak_finds_nothing_outside_the_walls():
    soak = _soak_module()
    results = soak.soak(total_steps=3200, seed=1, batch=20, show_progress=False)
    assert [r["setting"] for r in results] == [s.name for s in soak.SETTINGS]
    assert all(r["steps"] == 400 and r["grasps"] > 0 for r in results)
    assert sum(r["violations"] for r in results) == 0
    worst = max(v for r in results for part in r["max_excursion_px"].values() for v in part.values())
    assert worst <= soak.TOLERANCE
    largest = max(r["largest_grasp_offset_px"] for r in results)
    assert 0.99 * 60.0 < largest <= 60.0  # the soak grasps at the edge of the largest radius


def test_the_soak_check_sees_each_part_beyond_each_wall():
    """The check the soak runs every step: a point just beyond a wall is seen at that wall only."""
    soak = _soak_module()
    state = np.zeros((1, 26))
    state[0, 8:16] = [100.0, 0.0, 200.0, 0.0, 300.0, 0.0, 400.0, 0.0]  # the arm along x
    state[0, 16:20] = [400.0, 10.0, 400.0, 160.0]  # tool
    state[0, 22:24] = [-100.0, -100.0]  # ball
    inside = soak.excursions(state, np.array([True]), 650.0, 24.0)
    assert inside.max() < 0
    for part, column, value, wall in [
        ("arm", 14, 651.0, "right"),
        ("held tool", 19, 651.0, "top"),
        ("ball", 22, -627.0, "left"),
    ]:
        moved = state.copy()
        moved[0, column] = value
        out = soak.excursions(moved, np.array([True]), 650.0, 24.0)
        p, w = soak.PARTS.index(part), soak.WALLS.index(wall)
        assert out[p, w] == pytest.approx(1.0) and np.delete(out.ravel(), p * 4 + w).max() < 0
    free = soak.excursions(state + np.eye(26)[17] * -800.0, np.array([False]), 650.0, 24.0)
    assert free[soak.PARTS.index("free tool"), soak.WALLS.index("bottom")] == pytest.approx(140.0)
