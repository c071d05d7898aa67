"""The deep hybrid active-inference agent: one env step (Algorithm 3) and the thin shell.

Algorithm 3 of Appendix A, per env step: every ``n_tau`` steps the discrete model is updated
(Algorithm 4, with the hidden causes from Bayesian model comparison, :func:`discrete_step`);
then the intrinsic and extrinsic units (Algorithms 5, 6) of the 5 levels x 3 entities are
updated at once by the configured solver (:mod:`aif_agent.solvers`); log evidence is
accumulated (Algorithm 2, :func:`accumulate_evidence`); finally the action follows the
proprioceptive prediction errors, ``a_dot = -dg_p/da^T Pi_p eps_p`` (:func:`motor_command`).

The functions are pure in the sense of "state in, new state out": :func:`step` takes an
:class:`~aif_agent.state.AgentState` and returns ``(new_state, action, record)`` without
writing into the given state's arrays. :class:`AIFAgent` is the shell that keeps the current
state and the last :class:`StepRecord`.

Entities: 0 arm, 1 tool pathway, 2 ball pathway. Levels 0-3 are the joints, level 4 the
virtual (tool) level, which has no arm entity (masked out). Where the intentions act is
described in :mod:`aif_agent.dynamics`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from . import bmr, discrete
from .config import AgentConfig
from .dynamics import Dynamics
from .kinematics import ANGLE_SCALE, chain_forward, wrap_angle
from .observations import Inputs, observation_to_inputs
from .solvers import SOLVERS, Inference
from .state import (
    ARM,
    HAND_LEVEL,
    N_ENTITY,
    N_JOINT,
    N_LEVEL,
    VIRTUAL_LEVEL,
    VIRTUAL_SLICE,
    AgentState,
    Params,
    make_params,
    stay_causes,
)
from .units import Errors

__all__ = [
    "AIFAgent",
    "StepRecord",
    "accumulate_evidence",
    "discrete_step",
    "infer",
    "init_state",
    "motor_command",
    "perceive",
    "step",
]


class StepRecord(NamedTuple):
    """What one step computed besides the new state (for traces and figures).

    errors: prediction errors of the last inference iteration (``eps_ext``, ``eps_vis``, ...,
    :class:`aif_agent.units.Errors`); dynamics: potential dynamics and priors ``eta'``;
    eps_x_ext ``(B, L, E, 3)``, eps_x_int ``(B, L, E, 2)``: dynamics prediction errors;
    eps_prop ``(B, 4)``: the proprioceptive prediction error the action follows (after the
    update; perception only: the one of the last iteration); action ``(B, 4)`` env actions
    in [-1, 1], ``None`` after perception only.
    """

    errors: Errors
    dynamics: Dynamics
    eps_x_ext: np.ndarray
    eps_x_int: np.ndarray
    eps_prop: np.ndarray
    action: np.ndarray | None = None

    @property
    def eps_ext(self) -> np.ndarray:
        """Extrinsic prediction errors ``(B, L, E, 3)``."""
        return self.errors.eps_ext

    @property
    def eps_vis(self) -> np.ndarray:
        """Visual prediction errors ``(B, L, E, 2)`` (zero where unobserved)."""
        return self.errors.eps_vis


def infer(
    state: AgentState,
    inp: Inputs,
    params: Params,
    v4: np.ndarray,
    v5: np.ndarray,
    n_iter: int,
) -> tuple[AgentState, Inference]:
    """Update the units with the solver ``params.cfg.ext_solver`` (:data:`aif_agent.solvers.SOLVERS`)."""
    return SOLVERS[params.cfg.ext_solver].solve(state, inp, params, v4, v5, n_iter)


def init_state(params: Params, inp: Inputs) -> AgentState:
    """The state at the first observations of a batch of trials.

    Beliefs start at the observed arm configuration for every entity (paper, Analysis), the
    virtual link straight with the prior tool length; then ``n_settle`` perception-only
    iterations (every hidden cause at 'stay') infer the potential configurations, and the
    first temporal orders start at zero.
    """
    cfg = params.cfg
    b = inp.y_prop.shape[0]
    mu_int = np.zeros((b, N_LEVEL, N_ENTITY, 2))
    mu_int[:, :N_JOINT, :, 0] = inp.y_prop[:, :, None]
    mu_int[:, :, :, 1] = params.eta_len
    mu_int *= params.ent_mask[None, :, :, None]
    mu_ext = chain_forward(mu_int) * params.ent_mask[None, :, :, None]
    n_pi = len(params.model.policies)
    D = np.broadcast_to(params.model.D0, (b, discrete.N_STATES)).copy()
    state = AgentState(
        mu_int=mu_int,
        mu_int1=np.zeros_like(mu_int),
        mu_ext=mu_ext,
        mu_ext1=np.zeros_like(mu_ext),
        log_ev4=np.zeros((b, 3)),
        log_ev5=np.zeros((b, 2)),
        v4=np.broadcast_to(params.model.A4 @ params.model.D0, (b, 3)).copy(),
        v5=np.broadcast_to(params.model.A5 @ params.model.D0, (b, 2)).copy(),
        s=D.copy(),
        D=D,
        G=np.zeros((b, n_pi)),
        q_pi=np.full((b, n_pi), 1.0 / n_pi),
        a=np.zeros((b, N_JOINT)) if cfg.action_integrate else None,
    )
    stay4, stay5 = stay_causes(b)
    for _ in range(cfg.n_settle):
        state, _ = infer(state, inp, params, stay4, stay5, 1)
    return state._replace(mu_int1=np.zeros_like(state.mu_int1), mu_ext1=np.zeros_like(state.mu_ext1))


def accumulate_evidence(state: AgentState, params: Params, dyn: Dynamics) -> AgentState:
    """Algorithm 2, as Algorithms 5 and 6 call it, in every unit that has hidden causes.

    ``log_ev4`` (stay, reach tool, reach ball) sums the increments
    (:func:`aif_agent.bmr.log_evidence_shifted_means`, times the inference time of a step)
    of the level-4 extrinsic units and of the intrinsic units of levels 1-4 (which share the
    level-4 causes); ``log_ev5`` (stay, reach ball) those of the level-5 extrinsic and intrinsic
    units. Each unit compares its first temporal order with its reduced dynamics under the
    prior and reduced precisions its dynamics use (``Params.pi_x_ext_le``,
    ``Params.pi_x_int_le``; a unit with precision 0 adds nothing), with the posterior
    precision ``P = pi_bmr_post * Pi`` of each unit.
    """
    cfg = params.cfg
    pi_e = params.pi_x_ext_le[..., None]  # (L, E, 1)
    pi_i = params.pi_x_int_le  # (L, E, 1)
    # posterior precision P = pi_bmr_post * Pi (a unit of precision 0 then adds exactly 0)
    P_e, P_i = np.maximum(cfg.pi_bmr_post * pi_e, 1e-12), np.maximum(cfg.pi_bmr_post * pi_i, 1e-12)
    # every reduced prior only moves the mean: Pi_m = Pi (Algorithm 2 with equal precisions)
    ev = bmr.log_evidence_shifted_means
    d4 = ev(
        state.mu_ext1[:, HAND_LEVEL],
        dyn.eta_ext1[:, HAND_LEVEL],
        dyn.f4_ext[:, :, 0],
        P_e[HAND_LEVEL],
        pi_e[HAND_LEVEL],
    )
    # the virtual level without its (masked) arm entity
    d5 = ev(
        state.mu_ext1[:, VIRTUAL_LEVEL, 1:],
        dyn.eta_ext1[:, VIRTUAL_LEVEL, 1:],
        dyn.f5_ext[:, :, 0, 1:],
        P_e[VIRTUAL_LEVEL, 1:],
        pi_e[VIRTUAL_LEVEL, 1:],
    )
    if dyn.f4_int is not None and dyn.f5_int is not None:  # the intrinsic intentions
        d4 = d4 + ev(
            state.mu_int1[:, :N_JOINT, :, :1],
            dyn.eta_int1[:, :N_JOINT, :, :1],
            dyn.f4_int,
            P_i[:N_JOINT],
            pi_i[:N_JOINT],
        )
        d5 = d5 + ev(
            state.mu_int1[:, VIRTUAL_SLICE],
            dyn.eta_int1[:, VIRTUAL_SLICE],
            dyn.f5_int,
            P_i[VIRTUAL_SLICE],
            pi_i[VIRTUAL_SLICE],
        )
    return state._replace(
        log_ev4=state.log_ev4 + cfg.step_time * d4, log_ev5=state.log_ev5 + cfg.step_time * d5
    )


def discrete_step(state: AgentState, inp: Inputs, params: Params) -> AgentState:
    """Algorithm 4: hidden causes by model comparison, state inference, planning, prior.

    ``v = softmax(bmc_precision (gain_prior ln(A D) + gain_evidence l))``: the prior of the causes is the
    prediction ``A D`` of the discrete prior ``D`` the ending period ran under (the causes it
    imposed, Algorithm 4's last loop), and ``l`` the log evidence accumulated over it; then
    :func:`aif_agent.discrete.update` gives ``s, G, q_pi`` and the next prior ``D``. The
    hidden causes of the next ``n_tau`` steps are the prior's predictions ``A D``, and the
    evidence starts again from zero.
    """
    cfg, model = params.cfg, params.model
    # the comparison's precision scales both of its terms (AgentConfig.bmc_precision)
    gains = (cfg.bmc_precision * cfg.gain_prior, cfg.bmc_precision * cfg.gain_evidence)
    v4 = bmr.hidden_causes(model.A4, state.D, state.log_ev4, *gains)
    v5 = bmr.hidden_causes(model.A5, state.D, state.log_ev5, *gains)
    s, G, q_pi, D = discrete.update(state.D, v4, v5, inp.touch, model, cfg.w_bmc, cfg.gamma_policy)
    return state._replace(
        s=s,
        G=G,
        q_pi=q_pi,
        D=D,
        v4=discrete.batched_matvec(model.A4, D),
        v5=discrete.batched_matvec(model.A5, D),
        log_ev4=np.zeros_like(state.log_ev4),
        log_ev5=np.zeros_like(state.log_ev5),
    )


def motor_command(state: AgentState, inp: Inputs, cfg: AgentConfig) -> tuple[np.ndarray, np.ndarray]:
    """The action (Algorithm 3): ``a_dot = -dg_p/da^T Pi_p eps_p`` with ``eps_p = y_p - theta``
    (``dg_p/da = 1``), plus the feed-forward of the arm belief's first order (the generalised
    proprioceptive prediction), converted to the env's action range.

    With ``action_integrate`` the command is ``a + action_gain a_dot`` (Algorithm 3 as
    written, ``a`` the previous command in the state), otherwise ``action_gain a_dot``.
    Returns ``(eps_prop (B, 4), action (B, 4))``, actions = joint speed /
    ``max_joint_speed`` clipped to [-1, 1].
    """
    eps_p = wrap_angle(inp.y_prop - state.mu_int[:, :N_JOINT, ARM, 0])
    cmd = (
        -cfg.action_gain * cfg.pi_prop * eps_p
        + cfg.action_ff * cfg.step_time * (state.mu_int1[:, :N_JOINT, ARM, 0])
    )
    action = cmd * ANGLE_SCALE / cfg.max_joint_speed
    if cfg.action_integrate and state.a is not None:
        action = action + state.a
    return eps_p, np.clip(action, -1.0, 1.0)


def step(state: AgentState, inp: Inputs, params: Params) -> tuple[AgentState, np.ndarray, StepRecord]:
    """One env step of Algorithm 3: ``(new_state, action (B, 4) in [-1, 1], record)``."""
    cfg = params.cfg
    if state.t % cfg.n_tau == 0:
        state = discrete_step(state, inp, params)
    state, out = infer(state, inp, params, state.v4, state.v5, cfg.n_iter)
    state = accumulate_evidence(state, params, out.dynamics)._replace(t=state.t + 1)
    eps_p, action = motor_command(state, inp, cfg)
    if cfg.action_integrate:
        state = state._replace(a=action)
    return state, action, StepRecord(out.errors, out.dynamics, out.eps_x_ext, out.eps_x_int, eps_p, action)


def perceive(state: AgentState, inp: Inputs, params: Params) -> tuple[AgentState, StepRecord]:
    """Perception only: ``n_iter`` inference iterations with every hidden cause at 'stay'
    (no intention), no discrete update, no evidence and no action."""
    stay4, stay5 = stay_causes(inp.y_prop.shape[0])
    state, out = infer(state, inp, params, stay4, stay5, params.cfg.n_iter)
    return state, StepRecord(out.errors, out.dynamics, out.eps_x_ext, out.eps_x_int, out.errors.eps_prop)


class AIFAgent:
    """Deep hybrid active-inference agent for a batch of ToolReach trials.

    ``reset(obs)`` and ``act(obs)`` take env dict observations with a leading batch axis
    (as ``gym.make_vec`` returns them; a single unbatched observation also works for
    ``batch_size=1``); ``act`` returns ``(batch, 4)`` actions in [-1, 1]; ``trace()``
    returns beliefs, errors, evidences, hidden causes, discrete states and policies.

    Attributes: ``config``, ``params`` (:func:`~aif_agent.state.make_params`), ``state``
    (the current :class:`~aif_agent.state.AgentState`, ``None`` before ``reset``) and
    ``record`` (the last :class:`StepRecord`, ``None`` until a step).
    """

    def __init__(self, config: AgentConfig | None = None, batch_size: int = 1) -> None:
        self.config = config or AgentConfig()
        if (
            isinstance(batch_size, bool | np.bool_)
            or not isinstance(batch_size, int | np.integer)
            or batch_size < 1
        ):
            raise ValueError(f"batch_size={batch_size!r} is invalid: expected an integer >= 1")
        self.batch_size = int(batch_size)
        self.params = make_params(self.config)
        self.state: AgentState | None = None
        self.record: StepRecord | None = None

    def _inputs(self, obs: Mapping[str, Any]) -> Inputs:
        return observation_to_inputs(obs, self.config, self.batch_size)

    def reset(self, obs: Mapping[str, Any]) -> None:
        """Start new trials from their first observations."""
        self._start(obs)

    def _start(self, obs: Mapping[str, Any]) -> AgentState:
        self.state = state = init_state(self.params, self._inputs(obs))
        self.record = None
        return state

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """One env step of perception, planning and action; ``(batch, 4)`` actions."""
        state = self.state if self.state is not None else self._start(obs)
        self.state, action, self.record = step(state, self._inputs(obs), self.params)
        return action

    def perceive(self, obs: Mapping[str, Any]) -> None:
        """Update the beliefs from ``obs`` without intentions or action (perception only)."""
        state = self.state if self.state is not None else self._start(obs)
        self.state, self.record = perceive(state, self._inputs(obs), self.params)

    def trace(self) -> dict[str, np.ndarray]:
        """Copies of the current beliefs and discrete variables (for plots).

        Keys: ``mu_int, mu_int1, mu_ext, mu_ext1`` (normalised units), ``log_ev4, log_ev5,
        v4, v5, s, D, G, q_pi``, ``hand_px`` (arm entity's belief of the hand, px), and after
        a step ``eps_ext, eps_vis, eps_prop`` (last iteration) and, after ``act``, ``action``.
        """
        if self.state is None:
            return {}
        st = self.state
        out = {
            name: np.array(value)
            for name, value in zip(st._fields, st, strict=True)
            if isinstance(value, np.ndarray)
        }
        out["hand_px"] = st.mu_ext[:, HAND_LEVEL, ARM, :2] * self.config.arm_length
        rec = self.record
        if rec is not None:
            out["eps_ext"] = rec.eps_ext.copy()
            out["eps_vis"] = rec.eps_vis.copy()
            out["eps_prop"] = rec.eps_prop.copy()
            if rec.action is not None:
                out["action"] = rec.action.copy()
        return out
