"""Agent configuration: a frozen dataclass whose defaults are the tuned values.

Each field gives the paper's / reference implementation's value ("ref") and the tuned one,
with the reason. The body's geometry defaults are the env's
(:data:`toolreach_env.conditions.DEFAULT_GEOMETRY`). Units inside the agent: angles in units
of 180 deg, lengths in units of the arm length, time in inference time units (``n_iter *
dt`` of them per env step).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any

import numpy as np

from toolreach_env.conditions import DEFAULT_GEOMETRY

EXT_SOLVERS: tuple[str, ...] = ("gauss_newton", "jacobi")
"""The values of :attr:`AgentConfig.ext_solver`; :data:`aif_agent.solvers.SOLVERS` implements each."""
UNIT_SCHEDULES: tuple[str, ...] = ("simultaneous", "base_to_tip")
"""The values of :attr:`AgentConfig.unit_schedule`."""
TRANSITIONS: tuple[str, ...] = ("grasp_on_reach", "position_only")
"""The values of :attr:`AgentConfig.transitions`; :func:`aif_agent.discrete.build_model` builds each."""
INTENTION_TARGETS: tuple[str, ...] = ("paper", "grip", "keep_tool_angle")
"""The values of :attr:`AgentConfig.intention_targets`; :data:`aif_agent.intentions.INTRINSIC_TARGETS`
implements each."""
EXT_SOLVER_ALIASES: Mapping[str, str] = MappingProxyType({"sweep": "gauss_newton"})
"""Former names of :attr:`AgentConfig.ext_solver` values, still accepted (run configurations
stored with them build the same agent): ``"sweep"`` is ``"gauss_newton"``."""


MAX_HORIZON = 6
"""Largest policy length: 3^6 = 729 policies (3^20 would not fit in memory)."""
_KINDS = MappingProxyType(
    {
        "float": "a finite number",
        "int": "an integer",
        "bool": "true or false",
        "str": "a string",
        "tuple[float, ...]": "a list of finite numbers",
    }
)


def _check_type(name: str, value: Any, kind: str) -> None:
    """Raise ``ValueError`` naming the field unless ``value`` is of the field's declared kind."""

    def number(v: Any) -> bool:
        return (
            isinstance(v, int | float | np.integer | np.floating)
            and not isinstance(v, bool | np.bool_)
            and bool(np.isfinite(v))
        )

    ok = {
        "float": lambda v: number(v),
        "int": lambda v: isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_),
        "bool": lambda v: isinstance(v, bool | np.bool_),
        "str": lambda v: isinstance(v, str),
        "tuple[float, ...]": lambda v: isinstance(v, tuple | list) and all(number(x) for x in v),
    }.get(kind)
    if ok is not None and not ok(value):
        raise ValueError(f"{name}={value!r} is invalid: expected {_KINDS[kind]}")


@dataclass(frozen=True)
class AgentConfig:
    """Parameters of the deep hybrid agent (defaults = tuned values)."""

    # --- body and env geometry (px, rad/step): must match the env -----------------------
    link_lengths: tuple[float, ...] = DEFAULT_GEOMETRY.link_lengths
    """Arm link lengths in px, base first (the env's). Their sum is the length unit."""
    tool_length: float = DEFAULT_GEOMETRY.tool_length
    """Prior mean of the virtual link's length, px (the env's tool); the tool pathway infers it."""
    max_joint_speed: float = DEFAULT_GEOMETRY.max_joint_speed
    """The env's joint speed at action 1, rad/step; used to scale actions."""

    # --- integration ---------------------------------------------------------------------
    dt: float = 1.0
    """Time step of the first temporal order per iteration (``mu += dt mu'``). With the
    preconditioned solver gradient steps have their own scale (``lr``), so ``dt`` only sets
    time: ``n_iter * dt = 1`` makes velocities per env step. ref 0.3 (also the learning
    rate of plain Euler steps, which diverge at that rate with any kinematic precision
    above about 1)."""
    n_iter: int = 1
    """Inference iterations per env step (0th order; the first order is updated once per
    step). ref 1. With the Gauss-Newton solver one iteration converges: 1, 2 and 3 gave the
    same success on moving balls (8 trials at 4 and 8 px/step), so 1 (the cheapest)."""
    ext_solver: str = "gauss_newton"
    """How the units are updated (:mod:`aif_agent.solvers`): ``"jacobi"`` = one Euler step
    of Algorithms 5 and 6 per iteration for all levels at once (the paper; information
    crosses one level per iteration, so every stage of the chain lags a moving target);
    ``"gauss_newton"`` = the extrinsic units relaxed to their fixed point by a forward pass
    of predictions (base to tip) and a backward pass of messages (tip to base; vectorised
    cumulative sums), so an observation at the tip reaches every joint in one iteration,
    and damped Gauss-Newton steps on each pathway's joints. The former name ``"sweep"``
    is accepted and stored as ``"gauss_newton"`` (:data:`EXT_SOLVER_ALIASES`)."""
    precondition: bool = True
    """Jacobi solver only: scale each belief's gradient step by the inverse Gershgorin
    bound of its local curvature (a diagonal preconditioner that dominates the
    Gauss-Newton curvature, so it cannot diverge) instead of one learning rate for all.
    Paper/ref: plain Euler (False). The Gauss-Newton solver always uses Gauss-Newton steps."""
    gn_damping: float = 0.2
    """Damping added to the Gauss-Newton curvature of each pathway in the Gauss-Newton solver
    (normalised units): bounds the step near singular postures (as damped least squares).
    0.01 -> 0.2: with 0.01 a pathway whose target is out of reach flips between two
    postures every step (the arm chatters at full speed); measured 10 trials each, moving
    tool 1 px/step 0.8 -> 1.0, moving ball 7 px/step 0.8 -> 1.0."""
    gn_gated_priors: bool = False
    """Whether the Gauss-Newton curvature counts the gated static priors (grasp axis while
    the tool is free, in-hand once it is held, grip with the weight of 'reach ball') with
    their gates' weight (True: the exact curvature, :func:`aif_agent.priors.gated_prior_curvature`)
    or at full weight whatever the gate (False: a fixed preconditioner; the gradients are
    gated either way). On the tuning set (base seeds 100-103, 600 trials per condition) the exact curvature left
    accuracy about as it was (99.5 / 97.2 / 95.8 against 99.2 / 96.8 / 96.5 %) and raised
    reversed grips from 11.1 / 5.4 / 10.2 to 17.2 / 4.5 / 17.1 % (moving_tool / moving_ball
    / moving_both), and on the ablation seed it cost 6 moving_both trials: the in-hand
    prior's curvature of 20 keeps the tool pathway's posture slow while the tool is free,
    so the planned grasp holds still while the arm goes round the tool. Its cost is
    perception alone: with the arm moved by a script, the tool pathway's hand sits up to 37
    px off the origin of a tool near the base (the ablation's six perception layouts; 3 px
    with the exact curvature). Kept fixed; the ablation's row "exact prior curvature"
    measures it."""
    gn_max_step: float = 0.0
    """Trust region: largest joint-space step (norm over levels, units of 180 deg) of a
    pathway per iteration; 0 = none. Tried 0.03 with damping 0.02-0.05 instead of damping
    0.2: the tool pathway lost the tool after the grasp, so off."""
    lr: float = 1.0
    """Fraction of the (Gauss-Newton or Gershgorin-preconditioned) step taken per
    iteration; 1 = the full step."""
    n_settle: int = 0
    """Perception-only iterations at reset (no intention, no action), so that the potential
    configurations start already inferred. ref 0. 60 settling iterations earn nothing: in
    the ablation (base seed 7, 45 trials per condition) 0 instead of 60 cost one trial in
    moving_ball and one in moving_both, within noise, and on the tuning set (base seed 100, 36 trials, with
    lambda_int 0.15) 0 gave moving_both 94.4 % (as 60) and moving_ball 97.2 % (60: 94.4 %).
    So the paper's 0."""

    # --- precisions ----------------------------------------------------------------------
    pi_prop: float = 1.0
    """Proprioceptive precision (joint angles). ref 1.0."""
    pi_vis_arm: float = 1.0
    """Visual precision of the arm's link ends. ref 0.1 -> 1.0: at 0.1 the hand belief
    trails the moving hand (perception alone, the arm moved by a script: 10.6 px against
    2.9 at 1, the ablation's perception table). It costs no trial on its own (base seed 7;
    the tuning set, together with ``pi_len``: see there); it stays for the hand belief."""
    pi_vis_obj: float = 1.0
    """Visual precision of tool origin, tool tip and ball. ref 1.0."""
    pi_vis_origin: float = 5.0
    """Visual precision of the tool origin (the grasp point) for the tool pathway's hand.
    ref 1.0 -> 5: the hand must end within the 15 px grasp radius, so the origin wins a
    conflict with the grasp-axis preference (at 1 that prior held the tool pathway's hand
    13-18 px off the origin in perception tests; at 5, within 4 px)."""
    pi_ext_pos: float = 20.0
    """Extrinsic likelihood precision, positions. ref 0.5 -> 20: a stiff kinematic chain
    (the extrinsic beliefs stay within a few px of the forward kinematics of their
    intrinsic beliefs; the Gauss-Newton solver has no stability limit on it)."""
    pi_ext_phi: float = 20.0
    """Extrinsic likelihood precision, orientation. ref 1.0 -> 20 (as positions)."""
    pi_len: float = 0.0
    """Prior precision of the virtual link's length towards the nominal tool length (the
    body's link lengths are known and not updated by the Gauss-Newton solver). The paper has none
    (0). A precision of 0.1 shows nothing in the ablation: on base seed 7 0 instead of 0.1
    cost no trial, and on the tuning set (base seeds 100-103, 600 trials per
    condition) reverting it together with ``pi_vis_arm`` gave 99.3 / 97.0 / 96.3 % against
    99.2 / 97.0 / 96.8 %; its effect on the perceived grasp point was under 1.5 px on the
    ablation's perception layouts."""
    infer_tool_length: bool = True
    """Whether the virtual link's length (tool and ball pathways) is inferred. The body's
    link lengths are never updated, by either solver (:func:`aif_agent.state.intrinsic_update_mask`).
    The paper's intrinsic states carry a length, and whether it is inferred is not stated;
    the authors' code of the paper (``priorelli/dynamic-planning``,
    ``4.3_flexible_hierarchies/config.py``: ``lr_len = 0``) updates no length at all, the
    virtual link's included, which stays at the configured tool length. Default: inferred
    (the tool pathway fits the seen tool); the paper preset freezes it (False)."""
    pi_x_ext: float = 1.0
    """Extrinsic dynamics precision. ref 1.0."""
    pi_x_ext_tool: float = 0.1
    """Extrinsic dynamics precision of the tool pathway (levels 4, 5), whose extrinsic
    intentions pull it towards the ball configuration (paper). Low: after the grasp the
    tool pathway must stay on the observed tool (it carries the real grip), the arm and
    the ball configuration do the reaching. ref 1.0."""
    pi_x_free: float = 0.0
    """Extrinsic dynamics precision at levels 1-3, which have no intentions (their 'stay'
    prior of zero velocity would brake every velocity of the chain). ref 1.0 -> 0."""
    pi_x_target: float = 0.0
    """Extrinsic dynamics precision of the entities no intention moves at levels 4-5 (the
    ball configuration, which only the ball's observation should place; its 'stay' prior
    would brake it behind a moving ball). ref 1.0 -> 0."""
    pi_x_int: float = 4.0
    """Intrinsic dynamics precision of the arm (how tightly its joint velocity belief
    follows the intention). ref 1.0 -> 4."""
    pi_vel_obs: float = 4.0
    """Precision of observed object velocities on the first temporal order of the observed
    extrinsic units (ball, free tool). The paper's visual observations are positions, its
    hybrid units observe generalised coordinates; the authors' code of the paper
    (``priorelli/dynamic-planning``, ``4.3_flexible_hierarchies/environment/window.py``)
    observes the velocities of the arm's link ends, the tool and the ball at the positions'
    precision (1 for objects: the paper preset's value). 4: see the ablation."""
    observe_arm_velocity: bool = False
    """Observe the velocities of the arm's link ends too, on the first temporal order of the
    arm's extrinsic units, at ``pi_vel_obs x pi_vis_arm / pi_vis_obj`` (the ratio of the arm's
    own vision to the objects'). The env reports joint velocities, not link-end velocities:
    they are computed from the observed joint angles and velocities and the body's link
    lengths. The authors' code of the paper observes them (``environment/window.py``: the
    velocity of every link end, at the arm's visual precision 0.1) and the paper preset
    does; the default does not (False)."""
    pi_ext1: float = 2.0
    """Precision of the first-order (generalised) extrinsic likelihood
    ``x' = dT/dx_i x_i' + dT/dx_e x_e'``: velocities of every link follow the chain, so an
    observed object velocity moves the whole potential configuration along (no lag of the
    inverse kinematics for a target at constant velocity). Not in Algorithms 5-6 (0)."""
    pi_x_pot: float = 0.1
    """Dynamics precision of the potential configurations' intrinsic first order (the arm
    keeps pi_x_int). Low, so that their velocity is set by the first-order likelihood rather
    than by the 'stay' prior of zero velocity. ref 1.0."""
    intention_ff: bool = True
    """Potential dynamics carry the target's own first order:
    ``f_m = lambda (i_m(x) - x) + i_m(x')`` (the intentional state moves with its target).
    Not in the paper (False)."""
    pi_bmr_post: float = 2.0
    """Posterior precision P of the first order in Bayesian model reduction, as a multiple
    of each unit's dynamics (prior) precision: ``P = pi_bmr_post * Pi_x``. ref: P 2.0 with
    the prior precision 1.0 of every unit, the same ratio. A fixed P below a unit's prior
    precision (the arm's intrinsic 4) is not a posterior (it must gather the prior and the
    data) and makes model reduction favour the reduced model with the larger ``|f_m|``."""

    # --- intentions ----------------------------------------------------------------------
    lambda_ext: float = 0.1
    """Gain of extrinsic potential dynamics (levels 4, 5). ref 0.8 -> 0.1: a linear
    attractor to a target hundreds of px away drags the observed beliefs (hand, tool) far
    from their observations (the reference's 45-110 px hand-belief drift, and the tool
    pathway losing the tool after the grasp); the arm is moved by the intrinsic
    intentions instead, the extrinsic ones mainly feed model comparison."""
    lambda_int: float = 0.15
    """Gain of intrinsic potential dynamics (joint space, levels 1-5), per env step: the
    arm closes this fraction of its joint-space gap to the potential configuration per step
    (saturating the motors when far). ref 0.5 per 0.3 time units = 0.15 per step. 0.2
    (tuned on the benchmark's seeds 0 and 1) is no better: the ablation (base seed 7, 45
    trials per condition) found no difference between 0.2 and 0.15 (identical accuracy in
    every condition and band), so the paper's value."""
    intrinsic_intentions: bool = True
    """Intentions also at the intrinsic level: the arm's joint beliefs pursue the potential
    configuration's (paper: 'similar functions can be defined at every level')."""
    pi_body: float = 0.02
    """Precision of a static prior pulling the potential configurations' joint angles
    (levels 1-4, tool and ball pathways) towards the arm's joint beliefs: a potential
    configuration is a posture of this body, so its inverse kinematics should be the one
    nearest the arm's posture. Not in the paper (0). Without it the ball configuration can
    settle on another branch of the inverse kinematics (elbow flipped, joints 50-60 deg
    off the arm's); the arm, pulled towards it in joint space and by the hand's extrinsic
    intention the other way round, then stops with the tool far from the ball. Tuning set,
    with the pre-grasp on (base seed 101, 45 trials per condition; base seed 102, 90):
    0 -> static 45/45 and 83/90, moving_tool 43/45 and 87/90 (the failures this stop);
    0.02 -> 45/45, 90/90, 45/45, 89/90; 0.05 -> as 0.02 on seed 102, one moving_both trial
    fewer on seed 101; 0.2 biases the potential configurations off their targets by tens
    of px."""
    pi_grasp_axis: float = 0.5
    """Prior precision of the tool pathway's virtual joint angle (the grip) towards the
    grip nearest to in line that the arm can take (:func:`aif_agent.kinematics.nearest_grip`:
    0 wherever the wrist point ``origin - l_4 * tool direction`` lies within
    ``grasp_axis_reach`` of the first three links' reach, else the tool direction clipped to
    the reachable cone) while the tool is free: the tool's affordance, to be held at its
    origin in line with the hand, so the grasped tool extends the arm (a reversed grip
    leaves the tip behind the hand). Not in the paper (0). Measured with a simpler target
    (0 inside the reach only): on moving balls at 5/6/7/8 px/step (10 trials each)
    0 -> 0.8/0.9/1.0/0.7, 0.1 -> 1.0/1.0/1.0/1.0; full protocol (seed 0 / seed 1) moving
    ball / moving both 0.1 -> 90.0/86.7 and 92.0/89.3 %, 0.5 -> 94.7/88.0 and 92.7/90.0 %.
    It shapes the planned grasp, not the approach (``pre_grasp_distance`` does that)."""
    pi_x_grip: float = 4.0
    """Intrinsic dynamics precision of the ball configuration's virtual link, which copies
    the tool pathway's (the real grip) under the reach-ball intention. Not in the paper."""
    pi_grip: float = 20.0
    """Precision of the ball configuration's virtual link (angle and length) towards the
    tool pathway's, weighted by the level-5 reach-ball cause: once the tool is held the
    ball configuration must use the real grip; with only the dynamics copy (pi_x_grip) a
    ball out of reach bends the virtual link and the arm follows a posture for a bent
    tool. Not in the paper (0)."""
    pi_in_hand: float = 20.0
    """Precision of the tool pathway's joint angles (levels 1-4) towards the arm's once
    touch reports the grasp: the tool is then held by this arm, so the tool pathway's
    virtual joint is the real grip angle (otherwise it is relative to a different hand
    orientation, and the ball configuration copies a wrong grip). Not in the paper (0)."""
    intention_targets: str = "paper"
    """Which entity each intrinsic intention moves (:data:`aif_agent.intentions.INTRINSIC_TARGETS`).
    ``"paper"`` (default): the extrinsic intentions' maps at every level (reach ball: arm and
    tool pathway pursue the ball configuration; level 5: the tool pathway's virtual link
    pursues the ball configuration's). ``"grip"``: reaching the ball, the tool pathway
    follows the arm (the tool is then part of the arm) and the ball configuration's virtual
    link copies the tool pathway's (the real grip). ``"grip"`` shows no benefit in the
    ablation (base seed 7, 45 trials per condition): ``"paper"`` instead cost one
    moving_both trial and nothing else, and on the tuning set (base seed 100, 36 moving_both
    trials) nothing (94.4 % both); the priors ``pi_in_hand`` and ``pi_grip`` do the same
    work. So the paper's maps. ``"keep_tool_angle"``: the maps of the authors' code of the
    paper (``priorelli/dynamic-planning``, ``4.3_flexible_hierarchies/simulation/brain.py``):
    no intrinsic intention at levels 1-4 (their units keep only the 'stay' prior of zero
    velocity), and at level 5 one map under every cause, the ball configuration's virtual
    link pursuing the tool pathway's ("keep tool angle"), so that the ball is to be reached
    with the tool as it is held. (The pre-grasp's joint offset, ``pre_grasp_distance``, is
    added to the arm's reach-tool dynamics whatever the maps; the paper preset has it off.)"""
    pre_grasp_distance: float = 40.0
    """Pre-grasp phase of 'reach tool' (:func:`aif_agent.intentions.pre_grasp_offsets`): the
    radius (px) of the circle round the tool's origin on which the arm's hand goes round to
    the side behind the planned grasp before it closes on the origin along the grip's
    axis (0 = off, the paper's reach-tool intention, which sends the hand straight at the
    origin). Touch sticks the tool wherever hand and origin meet, so a hand that arrives
    from the tip's side grasps it reversed. Tuning set (base seed 100, 36 trials per moving
    condition; seeds 101-103, 45-90 trials per condition), share of reversed grips (|grip|
    > 90 deg): off 33 % (seed 100), 24 % (seed 101); 60 px with the old axis-only target
    29 % (seed 100); 60 px round the origin 6.5 % (seed 100), 7.8 % (seed 101), 7.6 %
    (seed 103); 40 px 7.8 % (seed 101), 8.1 % (seed 102), 9.5 % (seed 103); 80 px 8.9 %
    (seed 101). Success stays at the level without it (seed 101: off 168/180, 40 px
    175/180), and the grasp comes later (median pick step on moving balls 42 -> 210), as in
    the paper's sample trial (grasp after about 350 steps). 40 px: about as few reversals
    as 60 px, with the hand nearer the tool and earlier grasps (seed 103, median pick step
    over the conditions 213-313 against 207-390)."""
    pre_grasp_angle: float = 45.0
    """Orientation error (deg) from which the full pre-grasp distance applies; below it the
    distance shrinks in proportion, so the hand closes on the origin as it aligns."""
    unit_schedule: str = "simultaneous"
    """Jacobi solver only: the order in which its Euler steps update the levels
    (:data:`UNIT_SCHEDULES`). ``"simultaneous"``: every level at once from the errors of the
    previous iteration. ``"base_to_tip"``: level by level from the base, each from the beliefs
    its parent has just updated (the errors recomputed before each level), the order of the
    authors' code of the paper (``priorelli/dynamic-planning``,
    ``4.3_flexible_hierarchies/simulation/brain.py`` updates its modules in turn); Algorithm 3
    says "for each unit". Costs one evaluation of the errors per level. The Gauss-Newton
    solver has its own order (a forward and a backward pass) and ignores it."""
    pull_target: bool = False
    """Whether an intention's dynamics error also pulls the target entity's belief.
    Paper's gradient: yes; tuned: no (the target belief stays on its observations)."""

    # --- discrete model and model comparison --------------------------------------------
    n_tau: int = 10
    """Continuous steps per discrete step. ref/paper 10."""
    horizon: int = 3
    """Policy length. ref/paper 3."""
    a_precision: float = 0.999
    """Probability that a discrete state predicts its own hidden cause in A (the rest is
    spread over the other causes). Tuned 0.95 -> 0.999: the leaked weight of the other
    intentions (e.g. 2.5 % of 'reach ball' while reaching the tool) pulls the arm off its
    target by tens of px and stops the grasp short."""
    gain_prior: float = 0.5
    """Gain on ln(A s) in the hidden causes. ref 0.5."""
    gain_evidence: float = 15.0
    """Gain on accumulated log evidence in the hidden causes. ref 15. Tuning set (base seed
    100, moving_both, 36 trials), with the evidence of every unit and P = 2 Pi: 15 and 5
    both 94.4 % (and 100 % of trials ending at 'at ball / grasped'); with a fixed P = 2
    (below the arm's intrinsic precision 4): 40 -> 86.1 %, 15 -> 88.9 %, 5 -> 94.4 %."""
    w_bmc: float = 2.0
    """Weight of the hidden causes' message ln A^T v in the discrete state update
    (:func:`aif_agent.discrete.update`). Algorithm 4: 1. The authors' code of the paper has
    a parameter of this name and value 2 that does another job: the precision of the model
    comparison (:attr:`bmc_precision`); its state update weighs ``ln A^T v`` by 1. The
    default's 2 is this package's choice, carried over by name."""
    bmc_precision: float = 1.0
    """Precision of the Bayesian model comparison that gives the hidden causes,
    ``v = softmax(bmc_precision (gain_prior ln(A D) + gain_evidence l))``. Algorithm 4 and
    the hidden-causes equation: 1. The authors' code of the paper (``priorelli/dynamic-planning``,
    ``4.3_flexible_hierarchies/utils.py``, ``bmc``, called with ``w_bmc = 2`` from
    ``simulation/discrete.py``): 2. Default 1; the paper preset 2."""
    gamma_policy: float = 4.0
    """Precision of the policy posterior softmax(-gamma G). ref 1 (implicit) -> 4: sharper
    commitment to the best plan."""
    touch_precision: float = 1e-6
    """Probability that touch reports the other tool status than the state's (A_touch).
    Touch is the env's exact contact flag, so nearly certain: 1e-6 (a log-likelihood of
    -13.8 against a contradicting state, which no hidden-cause message outweighs)."""
    b_success: float = 0.9
    """Probability that a discrete action reaches its next state in one discrete step (B);
    the rest stays. The paper gives no value; 0.9 keeps the plan's prediction D committed
    to the next state while leaving the previous one 10 % for evidence to fall back on.
    The authors' code of the paper (``4.3_flexible_hierarchies/simulation/discrete.py``):
    deterministic B (1, the paper preset's)."""
    transitions: str = "grasp_on_reach"
    """What the discrete actions change (B; :data:`TRANSITIONS`). ``"grasp_on_reach"``
    (default): to-tool goes to the tool, and from the tool with a free tool it grasps the
    tool; to-ball goes to the ball from any state with the tool grasped. ``"position_only"``
    (the authors' code of the paper, ``simulation/discrete.py``, and the paper preset): the
    actions move the position only, to-tool to the tool and to-ball to the ball from "at
    tool / grasped" alone; the tool's status changes only through touch. The paper: "the
    ball can be reached only when the tool has been grasped", both satisfy it."""
    pref_ball: float = 4.0
    """Preference (log C before normalisation) for 'at ball / grasped', the goal."""
    pref_tool: float = 1.0
    """Preference for 'at tool / grasped' (the subgoal) over the other states (0): with a
    policy length of 3 the goal alone already plans tool-then-ball; the subgoal's value
    makes grasping the tool worth more than staying when the ball is beyond the horizon."""
    d0_other: float = 1e-3
    """Initial prior D0: weight of every state but 'start / free' (before normalising; the
    trial starts at the start with a free tool). Nonzero so that no state is impossible.
    The authors' code of the paper: one-hot on the start (0, the paper preset's)."""
    grasp_axis_reach: float = 0.95
    """Fraction of the first three links' reach the wrist may use in the planned grasp
    (``pi_grasp_axis`` and the pre-grasp's grip): a margin from the stretched arm, whose
    Jacobian is singular. 0.99 was tried on the tuning set (base seed 103, 90 trials per
    condition: reversed grips 9.5 -> 8.1 %, tools 400-450 px from the base then held at
    70-85 deg instead of reversed; success unchanged) and not taken: with ``pi_body`` it
    biases the tool pathway's perceived grasp point by up to 11 px (static trials with a
    scripted arm; 5 px at 0.95)."""

    # --- action --------------------------------------------------------------------------
    action_gain: float = 1.0
    """Step of the action update a_dot = -dg_p/da^T Pi_p eps_p per env step (joint angle
    command, units 180 deg, then converted to rad/step / max_joint_speed). Algorithm 3:
    ``dt`` 0.3 times the inverse dynamics ``dg_p/da``, whose scale the paper leaves open; the
    authors' code's command in the env's units: about 0.86
    (:data:`aif_agent.presets.AUTHORS_ACTION_GAIN`, the paper preset's)."""
    action_ff: float = 1.0
    """Feed-forward of the arm belief's first-order (velocity) prediction to the motor
    command (generalised proprioceptive prediction): the motor reflex fulfils the
    predicted joint velocity, the P term removes the remaining position error. ref 0."""

    action_integrate: bool = False
    """Algorithm 3 integrates the action, ``a <- a + dt a_dot`` (the joint-velocity command
    accumulates the proprioceptive errors). Tuned: the command is ``a_dot`` itself (a
    proportional reflex on the joint-angle error), since the env's motors take velocities
    and an integrated command on a velocity-controlled joint is an undamped oscillator."""

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_type(f.name, getattr(self, f.name), str(f.type))
        if self.horizon > MAX_HORIZON:
            raise ValueError(
                f"horizon={self.horizon} is invalid: expected an integer in [1, {MAX_HORIZON}]"
                f" (the plan compares all 3^horizon action sequences every discrete step)"
            )
        for name, accepted in (
            ("intention_targets", INTENTION_TARGETS),
            ("unit_schedule", UNIT_SCHEDULES),
            ("transitions", TRANSITIONS),
        ):
            if getattr(self, name) not in accepted:
                expected = ", ".join(map(repr, accepted))
                raise ValueError(f"{name}={getattr(self, name)!r}: expected one of {expected}")
        if self.ext_solver in EXT_SOLVER_ALIASES:
            # a frozen dataclass: the one place its field is set after __init__
            object.__setattr__(self, "ext_solver", EXT_SOLVER_ALIASES[self.ext_solver])
        if self.ext_solver not in EXT_SOLVERS:
            expected = " or ".join(map(repr, EXT_SOLVERS))
            raise ValueError(f"ext_solver={self.ext_solver!r}: expected {expected}")
        if int(self.n_iter) < 1 or int(self.n_tau) < 1 or int(self.horizon) < 1:
            raise ValueError("n_iter, n_tau and horizon must be >= 1")
        if len(self.link_lengths) != 4 or min(self.link_lengths) <= 0:
            raise ValueError(f"link_lengths={self.link_lengths!r}: expected 4 positive values")

    @property
    def arm_length(self) -> float:
        """Total arm length (px), the length unit."""
        return float(sum(self.link_lengths))

    @property
    def step_time(self) -> float:
        """Inference time per env step."""
        return self.n_iter * self.dt
