"""The paper preset: Algorithms 1-6 as written, with the reference parameters.

:data:`PAPER` is the :class:`~aif_agent.config.AgentConfig` registered as the agent
``aif-paper`` (:func:`aif_agent.policy.make_paper_policy`): plain Euler steps of every unit
(the Jacobi solver without preconditioner), ``dt`` 0.3 and one iteration per env step, no
settling at reset, the reference precisions (own-arm vision 0.1, objects 1, extrinsic 0.5 /
1, dynamics 1 in every unit, BMR posterior 2), the reference gains (``lambda_int`` 0.5,
``lambda_ext`` 0.8, ``gain_prior`` 0.5, ``gain_evidence`` 15, ``w_bmc`` 2), intentions that
pull their target's belief too, the same maps at the intrinsic level as at the extrinsic
one, and none of the tuned additions (no velocity observations, no first-order chain
likelihood, no feed-forward of targets or actions, no static priors). The action is
integrated as in Algorithm 3 (``a <- a + dt a_dot``).

Values the paper does not give and this preset has to choose: ``a_precision`` 0.95 (the
probability that a discrete state predicts its own cause), the policy precision 1 (plain
``softmax(-G)``), the discrete constants of :class:`~aif_agent.config.AgentConfig` at their
defaults, and no prior on the virtual link's length.
"""

from __future__ import annotations

from typing import Any

from .config import AgentConfig

__all__ = ["PAPER", "PAPER_OVERRIDES"]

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
    "pi_x_ext": 1.0,
    "pi_x_ext_tool": 1.0,
    "pi_x_free": 1.0,
    "pi_x_target": 1.0,
    "pi_x_int": 1.0,
    "pi_x_pot": 1.0,
    "pi_x_grip": 1.0,
    "pi_vel_obs": 0.0,
    "pi_ext1": 0.0,
    "intention_ff": False,
    "pi_bmr_post": 2.0,
    "lambda_ext": 0.8,
    "lambda_int": 0.5,
    "intrinsic_intentions": True,
    "intention_targets": "paper",
    "pi_body": 0.0,
    "pi_grasp_axis": 0.0,
    "pi_grip": 0.0,
    "pi_in_hand": 0.0,
    "pre_grasp_distance": 0.0,
    "pull_target": True,
    "a_precision": 0.95,
    "gain_prior": 0.5,
    "gain_evidence": 15.0,
    "w_bmc": 2.0,
    "gamma_policy": 1.0,
    "action_gain": 0.3,
    "action_ff": 0.0,
    "action_integrate": True,
}
"""The fields in which the paper preset differs from (or pins) the tuned defaults."""

PAPER = AgentConfig(**PAPER_OVERRIDES)
"""The paper preset (see the module docstring)."""
