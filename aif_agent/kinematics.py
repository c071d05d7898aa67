"""Roto-translation likelihood of the IE hierarchy and its analytic Jacobians.

Paper, "Implementation details": every level ``i`` predicts its extrinsic state from its
intrinsic state and the extrinsic state of its parent,

    T(x_i, x_e) = [p_x + l cos(theta + phi), p_y + l sin(theta + phi), phi + theta],

computed independently for each entity (arm 0, tool t, ball b). Internally angles are
normalised by 180 deg (``ANGLE_SCALE`` rad per unit) and lengths by the arm length, so the
trigonometric argument is ``ANGLE_SCALE * (theta + phi)``.

All functions take arrays with arbitrary leading axes, typically ``(batch, level, entity)``,
followed by the feature axis: intrinsic ``mu_int[..., :] = [theta, l]`` (dim 2) and
extrinsic ``mu_ext[..., :] = [p_x, p_y, phi]`` (dim 3). Nothing loops in Python.
"""

from __future__ import annotations

import numpy as np

ANGLE_SCALE = np.pi
"""Radians per internal angle unit (angles are normalised by 180 deg)."""


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap normalised angles (units of 180 deg) to [-1, 1).

    The world's :func:`toolreach_env.planar.wrap_angle` up to the last bit: the floor form
    costs a sixth of floating-point ``%``, and the agent wraps some twenty arrays a step.
    """
    return a - 2.0 * np.floor((a + 1.0) * 0.5)


def forward(mu_int: np.ndarray, mu_ext_parent: np.ndarray) -> np.ndarray:
    """Extrinsic prediction ``g_e = T(x_i, x_e)`` (paper eq. of the roto-translation).

    mu_int: ``(..., 2)`` [theta, l]; mu_ext_parent: ``(..., 3)`` [p_x, p_y, phi].
    Returns ``(..., 3)``.
    """
    theta = mu_int[..., 0]
    length = mu_int[..., 1]
    phi = mu_ext_parent[..., 2]
    a = ANGLE_SCALE * (theta + phi)
    out = np.empty(np.broadcast_shapes(mu_int.shape[:-1], mu_ext_parent.shape[:-1]) + (3,))
    out[..., 0] = mu_ext_parent[..., 0] + length * np.cos(a)
    out[..., 1] = mu_ext_parent[..., 1] + length * np.sin(a)
    out[..., 2] = phi + theta
    return out


def jacobian_int(mu_int: np.ndarray, mu_ext_parent: np.ndarray) -> np.ndarray:
    """``dT/dx_i``, shape ``(..., 3, 2)`` (rows: p_x, p_y, phi; columns: theta, l)."""
    length = mu_int[..., 1]
    a = ANGLE_SCALE * (mu_int[..., 0] + mu_ext_parent[..., 2])
    c, s = np.cos(a), np.sin(a)
    jac = np.zeros(a.shape + (3, 2))
    jac[..., 0, 0] = -ANGLE_SCALE * length * s
    jac[..., 1, 0] = ANGLE_SCALE * length * c
    jac[..., 2, 0] = 1.0
    jac[..., 0, 1] = c
    jac[..., 1, 1] = s
    return jac


def jacobian_ext(mu_int: np.ndarray, mu_ext_parent: np.ndarray) -> np.ndarray:
    """``dT/dx_e`` (parent extrinsic), shape ``(..., 3, 3)``."""
    length = mu_int[..., 1]
    a = ANGLE_SCALE * (mu_int[..., 0] + mu_ext_parent[..., 2])
    jac = np.zeros(a.shape + (3, 3))
    jac[..., 0, 0] = 1.0
    jac[..., 1, 1] = 1.0
    jac[..., 2, 2] = 1.0
    jac[..., 0, 2] = -ANGLE_SCALE * length * np.sin(a)
    jac[..., 1, 2] = ANGLE_SCALE * length * np.cos(a)
    return jac


def forward_and_vjp(
    mu_int: np.ndarray, mu_ext_parent: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Prediction plus the pieces needed for fast transposed-Jacobian products.

    Returns ``(pred (..., 3), c (...), s (...))`` with ``c, s`` the cosine and sine of the
    trigonometric argument; use :func:`vjp_int` / :func:`vjp_ext` with them.
    """
    theta = mu_int[..., 0]
    length = mu_int[..., 1]
    phi = mu_ext_parent[..., 2]
    a = ANGLE_SCALE * (theta + phi)
    c, s = np.cos(a), np.sin(a)
    pred = np.stack(
        (mu_ext_parent[..., 0] + length * c, mu_ext_parent[..., 1] + length * s, phi + theta),
        axis=-1,
    )
    return pred, c, s


def vjp_int(err: np.ndarray, length: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``(dT/dx_i)^T err``: ``(..., 3) -> (..., 2)`` without forming the Jacobian."""
    rot = ANGLE_SCALE * length * (c * err[..., 1] - s * err[..., 0])
    return np.stack((rot + err[..., 2], c * err[..., 0] + s * err[..., 1]), axis=-1)


def vjp_ext(err: np.ndarray, length: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``(dT/dx_e)^T err``: ``(..., 3) -> (..., 3)`` without forming the Jacobian."""
    rot = ANGLE_SCALE * length * (c * err[..., 1] - s * err[..., 0])
    return np.stack((err[..., 0], err[..., 1], rot + err[..., 2]), axis=-1)


def chain_forward(mu_int: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """Forward kinematics of a whole chain at once (cumulative sums over the level axis).

    mu_int: ``(batch, level, entity, 2)``. Returns the extrinsic states
    ``(batch, level, entity, 3)`` that make every extrinsic prediction error zero, with the
    base at the origin and orientation 0 (or ``base``, ``(batch, entity, 3)``).
    """
    phi = np.cumsum(mu_int[..., 0], axis=1)
    a = ANGLE_SCALE * phi
    if base is not None:
        phi = phi + base[:, None, :, 2]
        a = ANGLE_SCALE * phi
    px = np.cumsum(mu_int[..., 1] * np.cos(a), axis=1)
    py = np.cumsum(mu_int[..., 1] * np.sin(a), axis=1)
    if base is not None:
        px = px + base[:, None, :, 0]
        py = py + base[:, None, :, 1]
    return np.stack((px, py, phi), axis=-1)


def nearest_grip(origin: np.ndarray, tool_angle: np.ndarray, last_link: float, reach: float) -> np.ndarray:
    """The grip closest to in line that the arm can take on a tool, ``(B,)`` (units of 180 deg).

    A grip is the tool's angle relative to the hand's last link (0: in line, the tool
    extends the arm). Holding the tool's origin with the last link at angle ``phi`` puts the
    wrist at ``origin - last_link e(phi)``, which must lie within ``reach`` of the base:
    ``cos(phi - psi) >= (|o|^2 + l^2 - R^2) / (2 l |o|)`` with ``psi`` the origin's bearing.
    So ``phi`` is the tool's angle clipped to that cone round ``psi``; where the origin is
    beyond reach altogether the cone is ``psi`` alone (the arm stretched towards it).

    origin ``(B, 2)`` and ``last_link``, ``reach`` in the same length unit; tool_angle
    ``(B,)`` in units of 180 deg.
    """
    r = np.maximum(np.linalg.norm(origin, axis=-1), 1e-9)
    psi = np.arctan2(origin[..., 1], origin[..., 0]) / np.pi
    c = (r**2 + last_link**2 - reach**2) / (2.0 * last_link * r)
    half = np.arccos(np.clip(c, -1.0, 1.0)) / np.pi
    phi = psi + np.clip(wrap_angle(tool_angle - psi), -half, half)
    return wrap_angle(tool_angle - phi)
