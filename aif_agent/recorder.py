"""Per-step traces of chosen trials of a batch, for figures and videos of the agent's beliefs.

:class:`TraceRecorder` reads an :class:`~aif_agent.agent.AIFAgent`'s state and last
:class:`~aif_agent.agent.StepRecord` after each ``act`` (read only: the agent's behaviour is
unchanged) and keeps, for the chosen batch rows, one float32 slot per step of preallocated
arrays, so memory is fixed when it is created.

Per step and row (default config, horizon 3 = 27 policies) it stores 688 float32 values:
**2752 bytes per step in memory**, 8.26 MB for a 3000-step trial, allocated when the
recorder is made (``TraceRecorder.bytes_per_step`` computes it for any config). The file is
compressed (``numpy.savez_compressed``) and smaller: 3000-step traces of the protocol's
trials (base seed 0, default config, the sizes ``toolreach trace`` prints) measured 3.0-3.3
MB with still objects (trial 0 of moving_tool, moving_ball and moving_both) and 4.4 MB with
moving ones (moving_both trials 4 and 8, at 4 and 8 px/step). The arrays:

========================  ===================  ====================================================
key                       shape per step       meaning
========================  ===================  ====================================================
mu_int, mu_int1           (5, 3, 2)            intrinsic beliefs [theta, l], both temporal orders
mu_ext, mu_ext1           (5, 3, 3)            extrinsic beliefs [p_x, p_y, phi], both orders
eps_ext                   (5, 3, 3)            extrinsic prediction errors
eps_vis                   (5, 3, 2)            visual prediction errors (0 where unobserved)
eps_prop                  (4,)                 proprioceptive prediction errors
eps_x_ext, eps_x_int      (5, 3, 3), (5, 3, 2) dynamics prediction errors ``mu' - eta'``
log_ev4, log_ev5          (3,), (2,)           accumulated log evidence (reset every n_tau steps)
v4, v5                    (3,), (2,)           hidden causes of levels 4 and 5
s                         (6,)                 discrete posterior (position x tool status)
q_pi                      (n_policies,)        policy probabilities
p_action                  (3,)                 probabilities of the next discrete action
action                    (4,)                 env action
f4_ext, f5_ext            (3, 3, 3), (2, 3, 3) extrinsic potential dynamics [cause, entity, dim]
eta_ext1                  (5, 3, 3)            their mixture (prior of the 1st order)
update                    (5, 5, 3, 3)         terms of the extrinsic update [term, level, entity,
                                               dim], see :data:`aif_agent.units.UPDATE_COMPONENTS`
joints, tool, ball        (5, 2), (2, 2), (2,) true scene (px), when ``record(env=...)`` gets it
grasped, hand_to_origin,  ()                   env info (px)
tip_to_ball
========================  ===================  ====================================================

Beliefs are in the agent's normalised units (lengths / arm length, angles / 180 deg). Levels
are 0-based in arrays (:data:`~aif_agent.state.HAND_LEVEL` = 3 is the paper's level 4, the
hand; :data:`~aif_agent.state.VIRTUAL_LEVEL` = 4 its level 5, the virtual link); entities
arm 0, tool 1, ball 2 (``meta["entities"]``, ``meta["levels"]``). Evidence accumulated over one discrete step is the value at
steps ``n_tau * k + n_tau - 1``.

The extrinsic update terms are those of Algorithm 6 evaluated on the state of the step. With
the default Gauss-Newton solver (``ext_solver="gauss_newton"``) the 0th-order extrinsic beliefs sit
at their fixed point, so the three error terms (previous level, next level, visual) cancel,
and the backward dynamics term is the paper's ``d eta'/d mu^T Pi_x eps_x`` which this solver
applies through the intrinsic units instead; with ``ext_solver="jacobi"`` the sum of the
terms is the Euler step taken.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from toolreach_env.benchmark.files import atomic_path

from . import discrete, units
from .agent import AIFAgent, StepRecord
from .discrete import STATE_NAMES
from .dynamics import backward_error_ext
from .solvers import SOLVERS
from .state import ARM, BALL, HAND_LEVEL, N_ENTITY, N_JOINT, N_LEVEL, TOOL, VIRTUAL_LEVEL, AgentState, Params

__all__ = ["ENV_SHAPES", "TraceRecorder", "extrinsic_components", "load_trace"]


def extrinsic_components(state: AgentState, record: StepRecord, params: Params) -> np.ndarray:
    """Terms of the extrinsic update of a step, ``(B, 5, L, E, 3)``.

    Pure function of the state after the step, the step's record (its errors and dynamics
    errors) and the params; see :func:`aif_agent.units.extrinsic_update_components`. The
    backward dynamics error ``d eta'/d mu_ext^T Pi_x eps_x`` is evaluated at levels 4 and 5
    with the precisions of the solver in use.
    """
    cfg = params.cfg
    w_x = SOLVERS[cfg.ext_solver].ext_dynamics_precision(params) * record.eps_x_ext
    g = backward_error_ext(w_x, state.v4, state.v5, cfg)
    g *= params.ent_mask[None, :, :, None]
    return units.extrinsic_update_components(
        state.mu_int, state.mu_ext1, record.errors, params.pi_ext, params.pi_vis, g
    )


def _agent_shapes(n_policies: int) -> dict[str, tuple[int, ...]]:
    le2, le3 = (N_LEVEL, N_ENTITY, 2), (N_LEVEL, N_ENTITY, 3)
    return {
        "mu_int": le2,
        "mu_int1": le2,
        "mu_ext": le3,
        "mu_ext1": le3,
        "eps_ext": le3,
        "eps_vis": le2,
        "eps_prop": (N_JOINT,),
        "eps_x_ext": le3,
        "eps_x_int": le2,
        "log_ev4": (3,),
        "log_ev5": (2,),
        "v4": (3,),
        "v5": (2,),
        "s": (discrete.N_STATES,),
        "q_pi": (n_policies,),
        "p_action": (3,),
        "action": (N_JOINT,),
        "f4_ext": (3, N_ENTITY, 3),
        "f5_ext": (2, N_ENTITY, 3),
        "eta_ext1": le3,
        "update": (len(units.UPDATE_COMPONENTS),) + le3,
    }


ENV_SHAPES: dict[str, tuple[int, ...]] = {
    "joints": (N_JOINT + 1, 2),
    "tool": (2, 2),
    "ball": (2,),
    "grasped": (),
    "hand_to_origin": (),
    "tip_to_ball": (),
}


class TraceRecorder:
    """Fixed-size float32 traces of ``rows`` of an agent's batch over ``n_steps`` steps.

    Call :meth:`record` once after every ``agent.act(obs)`` (optionally with the true scene
    and info of each recorded row), then :meth:`save`. Memory: ``len(rows) * n_steps *
    bytes_per_step`` bytes, allocated at construction.
    """

    def __init__(self, agent: AIFAgent, n_steps: int, rows: Sequence[int] = (0,)) -> None:
        if n_steps <= 0:
            raise ValueError(f"n_steps={n_steps} is invalid: expected a positive integer")
        self.rows = np.asarray(list(rows), dtype=int)
        if self.rows.size == 0 or self.rows.min() < 0 or self.rows.max() >= agent.batch_size:
            raise ValueError(f"rows={list(rows)} out of range for batch_size={agent.batch_size}")
        self.agent = agent
        self.n_steps = int(n_steps)
        self.t = 0
        self._policies = agent.params.model.policies
        shapes = {**_agent_shapes(len(self._policies)), **ENV_SHAPES}
        self.data = {k: np.zeros((len(self.rows), self.n_steps) + s, np.float32) for k, s in shapes.items()}

    @staticmethod
    def bytes_per_step(n_policies: int = 27, rows: int = 1) -> int:
        """Bytes stored per env step for ``rows`` trials (``n_policies = 3 ** horizon``)."""
        shapes = {**_agent_shapes(n_policies), **ENV_SHAPES}
        return 4 * rows * sum(int(np.prod(s)) for s in shapes.values())

    def record(self, env: Sequence[dict[str, Any]] | None = None) -> None:
        """Store the agent's state after its last ``act``.

        env: optional, one dict per recorded row with ``scene_state()`` keys (``joints``,
        ``tool``, ``ball``) and/or info keys (``grasped``, ``hand_to_origin``, ``tip_to_ball``).
        """
        if self.t >= self.n_steps:
            raise RuntimeError(f"the recorder is full ({self.n_steps} steps)")
        st, rec, r, t, d = self.agent.state, self.agent.record, self.rows, self.t, self.data
        if st is None or rec is None or rec.action is None:
            raise RuntimeError("record() must follow agent.act()")
        for key in ("mu_int", "mu_int1", "mu_ext", "mu_ext1", "log_ev4", "log_ev5", "v4", "v5", "s", "q_pi"):
            d[key][:, t] = getattr(st, key)[r]
        d["eps_ext"][:, t] = rec.eps_ext[r]
        d["eps_vis"][:, t] = rec.eps_vis[r]
        d["eps_prop"][:, t] = rec.eps_prop[r]
        d["eps_x_ext"][:, t] = rec.eps_x_ext[r]
        d["eps_x_int"][:, t] = rec.eps_x_int[r]
        d["action"][:, t] = rec.action[r]
        d["p_action"][:, t] = discrete.action_probabilities(st.q_pi[r], self._policies)
        d["f4_ext"][:, t] = rec.dynamics.f4_ext[r][:, :, 0]
        d["f5_ext"][:, t] = rec.dynamics.f5_ext[r][:, :, 0]
        d["eta_ext1"][:, t] = rec.dynamics.eta_ext1[r]
        d["update"][:, t] = extrinsic_components(st, rec, self.agent.params)[r]
        for i, item in enumerate(env or ()):
            for key in ENV_SHAPES:
                if key in item:
                    d[key][i, t] = np.asarray(item[key], dtype=np.float32)
        self.t += 1

    def save(self, path: str | os.PathLike[str], **meta: Any) -> Path:
        """Write the recorded steps to a compressed ``.npz`` at exactly ``path`` (meta:
        JSON-serialisable values), atomically: a kill leaves the previous file or none."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        cfg = self.agent.config
        info = {
            "rows": self.rows.tolist(),
            "n_steps": self.t,
            "n_tau": cfg.n_tau,
            "arm_length": cfg.arm_length,
            "state_names": list(STATE_NAMES),
            "update_components": list(units.UPDATE_COMPONENTS),
            "entities": {"arm": ARM, "tool": TOOL, "ball": BALL},
            "levels": {"hand": HAND_LEVEL, "virtual": VIRTUAL_LEVEL},
            "config": asdict(cfg),
            **meta,
        }
        payload: dict[str, Any] = {"meta": np.array(json.dumps(info)), "policies": self._policies}
        payload.update((k, v[:, : self.t]) for k, v in self.data.items())
        # a file object, not a name: numpy would append ".npz" to a name without it
        with atomic_path(path) as tmp, tmp.open("wb") as handle:
            np.savez_compressed(handle, **payload)
        return path


def load_trace(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``(arrays, meta)`` of a trace written by :meth:`TraceRecorder.save`; arrays keep the
    row axis first, ``(rows, steps, ...)``."""
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files if k != "meta"}
        meta = json.loads(str(f["meta"]))
    return arrays, meta
