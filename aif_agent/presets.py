"""The paper preset: Algorithms 1-6 and the paper's equations, with the authors' code of the
paper deciding every point the paper leaves open.

:data:`PAPER` is the :class:`~aif_agent.config.AgentConfig` registered as the agent
``aif-paper`` (:func:`aif_agent.policy.make_paper_policy`). The authors' code is the public
``priorelli/dynamic-planning`` repository, folder ``4.3_flexible_hierarchies``. From the
paper: plain Euler steps of every unit (the Jacobi solver without preconditioner), the
hidden causes of levels 4 and 5 apart, ``ln D`` in the state update (Algorithm 4), the
integrated action of Algorithm 3, intentions that pull their target's belief too (the full
gradient of Algorithms 5 and 6). From the authors' code, where the paper is silent: ``dt``
0.3 and one iteration per env step, the units updated level by level from the base, no link
length inferred, deterministic likelihoods A, a one-hot preference for "at ball / grasped",
no intrinsic intention at levels 1-4 and the always-on "keep tool angle" map at level 5,
observed object velocities at the objects' visual precision, the precisions (own-arm
vision 0.1, objects 1, extrinsic 0.5 / 1, dynamics 1, BMR posterior 2), the gains
(``lambda_int`` 0.5, ``lambda_ext`` 0.8, ``gain_prior`` 0.5, ``gain_evidence`` 15) and the
model comparison's precision 2; none of this package's additions (no first-order chain
likelihood, no feed-forward of targets or actions, no static priors, no pre-grasp).

Also from the authors' code: deterministic transitions B that move the position only (the
tool's status changes through touch), a one-hot initial prior D0, the action's gain (their
command in the env's units, :data:`AUTHORS_ACTION_GAIN`), and the velocities of the arm's
link ends besides the objects' (a held tool's velocity is not observed, which is what the
authors' agent sees too: their env zeroes it every step before observing it). The
item-by-item table in ``docs/agent.md`` gives every point and its source.
"""

from __future__ import annotations

import math
from typing import Any

from .config import AgentConfig

__all__ = ["AUTHORS_ACTION_GAIN", "ONE_HOT_PREFERENCE", "PAPER", "PAPER_OVERRIDES"]

ONE_HOT_PREFERENCE = 16.0 * math.log(10.0)
"""``pref_ball`` that makes C one-hot on "at ball / grasped" as the authors' code does: the
other states get ``1e-16`` of it, the floor under which that code's logarithm does not go."""

AUTHORS_ACTION_GAIN = 0.3**2 * 180.0 / 6.0 / math.pi
"""``action_gain`` of the authors' motor command in the env's units (about 0.86). Their code
(``simulation/unit.py``) adds ``dt (-dt eps_p)`` (``dt`` 0.3) to the action each step, in
angles over 180 deg; ``simulation/brain.py`` scales the action by 180 and
``environment/body.py`` sets it as each joint motor's rate, which pymunk reads as rad/s;
each agent step is 1/6 s of physics (``simulation/inference.py``). So a unit of accumulated
error turns a joint by ``0.3**2 x 180 / 6`` rad per step, and this agent's command turns it
by ``action_gain x pi`` (its angles are in units of pi rad)."""

PAPER_OVERRIDES: dict[str, Any] = {
    "ext_solver": "jacobi",
    "precondition": False,
    "dt": 0.3,
    "n_iter": 1,
    "n_settle": 0,
    "pi_prop": 1.0,
    "pi_vis_arm": 0.1,
    "pi_vis_obj": 1.0,
    "pi_vis_origin": 1.0,
    "pi_ext_pos": 0.5,
    "pi_ext_phi": 1.0,
    "pi_len": 0.0,
    "infer_tool_length": False,
    "pi_x_ext": 1.0,
    "pi_x_ext_tool": 1.0,
    "pi_x_free": 1.0,
    "pi_x_target": 1.0,
    "pi_x_int": 1.0,
    "pi_x_pot": 1.0,
    "pi_x_grip": 1.0,
    "pi_vel_obs": 1.0,
    "pi_ext1": 0.0,
    "intention_ff": False,
    "pi_bmr_post": 2.0,
    "lambda_ext": 0.8,
    "lambda_int": 0.5,
    "intrinsic_intentions": True,
    "intention_targets": "keep_tool_angle",
    "pi_body": 0.0,
    "pi_grasp_axis": 0.0,
    "pi_grip": 0.0,
    "pi_in_hand": 0.0,
    "pre_grasp_distance": 0.0,
    "pull_target": True,
    "unit_schedule": "base_to_tip",
    "observe_arm_velocity": True,
    "a_precision": 1.0,
    "touch_precision": 0.0,
    "b_success": 1.0,
    "transitions": "position_only",
    "d0_other": 0.0,
    "gain_prior": 0.5,
    "gain_evidence": 15.0,
    "w_bmc": 1.0,
    "bmc_precision": 2.0,
    "pref_tool": 0.0,
    "pref_ball": ONE_HOT_PREFERENCE,
    "gamma_policy": 1.0,
    "action_gain": AUTHORS_ACTION_GAIN,
    "action_ff": 0.0,
    "action_integrate": True,
}
"""The fields in which the paper preset differs from (or pins) the tuned defaults."""

PAPER = AgentConfig(**PAPER_OVERRIDES)
"""The paper preset (see the module docstring)."""
