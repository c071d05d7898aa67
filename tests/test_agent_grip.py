"""The agent's grip: the nearest reachable in-line grip and the pre-grasp orbit round the origin."""

from __future__ import annotations

import numpy as np

from aif_agent.intentions import ARM, TOOL_E, pre_grasp_offsets
from aif_agent.kinematics import nearest_grip

LAST, REACH = 80.0, 400.0


def test_a_tool_within_reach_is_planned_in_line_whatever_its_direction():
    origin = np.tile([[250.0, 0.0]], (8, 1))
    angles = np.linspace(-1.0, 1.0, 8, endpoint=False)
    assert np.allclose(nearest_grip(origin, angles, LAST, REACH), 0.0)


def test_at_the_edge_of_the_reach_the_grip_is_the_smallest_one_whose_wrist_is_reachable():
    origin = np.array([[450.0, 0.0]])
    inward = np.array([1.0])  # the tool points at the base
    grip = nearest_grip(origin, inward, LAST, REACH)[0]
    phi = np.pi * (inward[0] - grip)  # the hand's orientation at the grasp
    wrist = origin[0] - LAST * np.array([np.cos(phi), np.sin(phi)])
    assert np.isclose(np.linalg.norm(wrist), REACH)
    # the in-line hand (pointing at the base) would put the wrist beyond the reach
    assert np.linalg.norm(origin[0] + LAST * np.array([1.0, 0.0])) > REACH
    assert 0.5 < abs(grip) < 1.0  # reversed here, but less than the 180 deg of a radial hand


def test_beyond_reach_the_hand_points_at_the_origin():
    origin = np.array([[0.0, 700.0]])
    grip = nearest_grip(origin, np.array([0.0]), LAST, REACH)[0]
    assert np.isclose(grip, -0.5)  # tool along +x, hand along +y (the origin's bearing)


def _beliefs(
    hand_xy: tuple[float, float], hand_phi: float, origin=(300.0, 0.0), tool_angle=0.0
) -> np.ndarray:
    mu_ext = np.zeros((1, 5, 3, 3))
    # the tool pathway: a straight arm along +x reaching the origin, the virtual link along the tool
    mu_ext[0, :4, TOOL_E, 0] = np.linspace(origin[0] / 4, origin[0], 4)
    mu_ext[0, 3, TOOL_E, :2] = origin
    mu_ext[0, 4, TOOL_E, 2] = tool_angle
    mu_ext[0, 3, ARM, :2] = hand_xy
    mu_ext[0, 3, ARM, 2] = hand_phi
    return mu_ext / np.array([500.0, 500.0, 1.0])


def test_a_hand_on_the_tips_side_is_sent_round_the_origin_not_through_it():
    distance = 40.0 / 500.0
    d_ext, _ = pre_grasp_offsets(_beliefs((400.0, 0.0), 1.0), distance, 0.25, LAST / 500.0, REACH / 500.0)
    offset = d_ext[0, :2] * 500.0
    assert np.isclose(np.linalg.norm(offset), 40.0)  # on the circle round the origin
    bearing = np.degrees(np.arctan2(offset[1], offset[0]))
    assert np.isclose(abs(bearing), 60.0)  # turned from the tip's side (0 deg) by the orbit step


def test_a_hand_behind_the_origin_and_aligned_closes_on_it():
    d_ext, d_theta = pre_grasp_offsets(
        _beliefs((260.0, 0.0), 0.0), 40.0 / 500.0, 0.25, LAST / 500.0, REACH / 500.0
    )
    assert np.allclose(d_ext, 0.0) and np.allclose(d_theta, 0.0)
