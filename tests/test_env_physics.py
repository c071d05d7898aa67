"""Physics behaviour a user relies on: tracking, the sticky grasp, walls, numerical health."""

from __future__ import annotations

import numpy as np

from toolreach_env import ToolReachEnv, physics
from toolreach_env.planar import wrap_angle


def _link_frame(obs: dict) -> tuple[np.ndarray, np.ndarray]:
    """Hand position and the last link's unit direction (the sum of the joint angles)."""
    phi = np.sum(obs["joint_angles"].astype(np.float64))
    return obs["link_positions"][-1].astype(np.float64), np.array([np.cos(phi), np.sin(phi)])


def _to_local(point: np.ndarray, obs: dict) -> np.ndarray:
    hand, u = _link_frame(obs)
    v = np.array([-u[1], u[0]])
    return np.array([(point - hand) @ u, (point - hand) @ v])


def test_commanded_joint_velocity_is_tracked_within_one_percent() -> None:
    env = ToolReachEnv(condition="static")
    obs, _ = env.reset(seed=0)
    command = np.array([0.8, -0.5, 1.0, -0.3])
    prev = obs["joint_angles"].astype(np.float64)
    errors = []
    for k in range(200):
        obs, *_ = env.step(command)
        angles = obs["joint_angles"].astype(np.float64)
        moved = (angles - prev + np.pi) % (2 * np.pi) - np.pi
        prev = angles
        if k >= 5:  # after the motors' start-up transient
            errors.append(
                np.abs(moved - command * env.max_joint_speed) / (np.abs(command) * env.max_joint_speed)
            )
            np.testing.assert_allclose(obs["joint_velocities"], command * env.max_joint_speed, rtol=0.01)
    assert np.max(errors) < 0.01


def _jacobian(angles: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    absolute = np.cumsum(angles)
    jac = np.zeros((2, 4))
    for j in range(4):
        jac[0, j] = -np.sum(lengths[j:] * np.sin(absolute[j:]))
        jac[1, j] = np.sum(lengths[j:] * np.cos(absolute[j:]))
    return jac


def test_tool_sticks_to_hand_at_contact_and_keeps_its_pose() -> None:
    env = ToolReachEnv(condition="static")
    obs, info = env.reset(seed=0, options={"tool_pos": [250.0, 200.0], "tool_angle": 1.0})
    lengths = np.array([100.0, 140.0, 180.0, 80.0])
    target = obs["tool"][0].astype(np.float64)
    for _ in range(1000):  # damped least squares: hand to the tool origin
        hand = obs["link_positions"][-1].astype(np.float64)
        jac = _jacobian(obs["joint_angles"].astype(np.float64), lengths)
        dq = jac.T @ np.linalg.solve(jac @ jac.T + 100.0 * np.eye(2), target - hand)
        obs, _, _, _, info = env.step(np.clip(dq / env.max_joint_speed, -1, 1))
        if info["grasped"]:
            break
    assert info["grasped"] and obs["touch"][0] == 1.0
    assert info["grasp_step"] == env.step_count
    assert info["hand_to_origin"] <= 15.0
    local_origin = _to_local(obs["tool"][0].astype(np.float64), obs)
    local_tip = _to_local(obs["tool"][1].astype(np.float64), obs)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(3000):
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, 4))
        worst = max(
            worst,
            np.linalg.norm(_to_local(obs["tool"][0].astype(np.float64), obs) - local_origin),
            np.linalg.norm(_to_local(obs["tool"][1].astype(np.float64), obs) - local_tip),
        )
    assert info["grasped"]
    assert worst < 0.5
    assert abs(np.linalg.norm(obs["tool"][1] - obs["tool"][0]) - 150.0) < 0.01


def test_tool_and_ball_never_leave_the_arena_at_high_speed() -> None:
    env = ToolReachEnv(condition="moving_both", tool_speed=20.0, ball_speed=20.0, grasp_radius=1e-9)
    obs, _ = env.reset(seed=1)
    half, radius = 650.0, 24.0
    bounces = 0
    prev_v = obs["ball_velocity"].copy()
    for _ in range(20_000):
        obs, _, _, _, info = env.step(np.array([0.0, 0.0, 0.0, 0.0]))
        if info["grasped"]:
            break
        assert np.all(np.abs(obs["tool"]) <= half + 1e-3)
        assert np.all(np.abs(obs["ball"]) + radius <= half + 1e-3)
        assert abs(np.linalg.norm(obs["ball_velocity"]) - 20.0) < 1e-3
        assert abs(np.linalg.norm(obs["tool_velocity"]) - 20.0) < 1e-3
        bounces += int(np.any(np.sign(obs["ball_velocity"]) != np.sign(prev_v)))
        prev_v = obs["ball_velocity"].copy()
    assert bounces > 100


def test_free_tool_never_spins() -> None:
    env = ToolReachEnv(condition="moving_tool", tool_speed=15.0, grasp_radius=1e-9)
    obs, _ = env.reset(seed=4)
    direction = obs["tool"][1] - obs["tool"][0]
    for _ in range(2000):
        obs, _, _, _, info = env.step(np.zeros(4))
        if info["grasped"]:
            break
        np.testing.assert_allclose(obs["tool"][1] - obs["tool"][0], direction, atol=1e-2)


def test_no_nan_after_100k_random_steps() -> None:
    env = ToolReachEnv(condition="moving_both", tool_speed=8.0, ball_speed=8.0)
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1.5, 1.5, size=(100_000, 4))
    for a in actions:
        obs, reward, _, _, info = env.step(a)
    assert all(np.all(np.isfinite(v)) for v in obs.values())
    assert np.isfinite(reward) and -2.0 <= reward <= 2.0
    assert env.observation_space.contains(obs)
    assert np.all(np.abs(obs["ball"]) <= 650.0)


def test_joint_limits_option_bounds_the_joints() -> None:
    env = ToolReachEnv(condition="static", joint_limits=[(-90, 90), (-30, 30), (-30, 30), (-30, 30)])
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        obs, *_ = env.step(np.array([-1.0, 1.0, 1.0, -1.0]))
    angles = np.rad2deg(obs["joint_angles"])
    np.testing.assert_allclose(angles, [-90, 30, 30, -30], atol=1.5)


def test_the_state_layout_names_tile_the_26_floats_in_order() -> None:
    names = [physics.ANGLES, physics.SPINS, physics.LINK_ENDS, physics.TOOL_POINTS, physics.TOOL_VELOCITY]
    names += [physics.BALL, physics.BALL_VELOCITY]
    assert [s.start for s in names[1:]] == [s.stop for s in names[:-1]]
    assert names[0].start == 0 and names[-1].stop == physics.STATE_SIZE == 26
    assert physics.HAND == slice(physics.LINK_ENDS.stop - 2, physics.LINK_ENDS.stop)
    assert (physics.TOOL_ORIGIN.start, physics.TOOL_TIP.stop) == (
        physics.TOOL_POINTS.start,
        physics.TOOL_POINTS.stop,
    )
    env = ToolReachEnv(condition="moving_both")
    obs, _ = env.reset(seed=0)
    state = env.unwrapped.scene.state
    np.testing.assert_allclose(state[physics.HAND], obs["link_positions"][-1], atol=1e-3)
    np.testing.assert_allclose(state[physics.TOOL_TIP], obs["tool"][1], atol=1e-3)
    np.testing.assert_allclose(state[physics.BALL], obs["ball"], atol=1e-3)


def test_wrap_angle_gives_floats_and_arrays_the_same_bits() -> None:
    angles = np.random.default_rng(0).uniform(-20.0, 20.0, 1000)
    wrapped = wrap_angle(angles)
    assert all(wrap_angle(float(a)) == w for a, w in zip(angles, wrapped, strict=True))
    assert np.all((wrapped >= -np.pi) & (wrapped < np.pi))
    assert wrap_angle(190.0, 180.0) == -170.0
