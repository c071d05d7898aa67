"""What a solver of the units is: its signature, its result, and its table entry."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..dynamics import Dynamics
from ..observations import Inputs
from ..state import AgentState, Params
from ..units import Errors

__all__ = ["Inference", "Solver"]


class Inference(NamedTuple):
    """Prediction errors and dynamics of one env step's inference.

    errors: the prediction errors of the last iteration (:class:`aif_agent.units.Errors`,
    evaluated before that iteration's update); dynamics: the potential dynamics and the
    priors ``eta'`` of that iteration; eps_x_ext ``(B, L, E, 3)``, eps_x_int ``(B, L, E,
    2)``: the dynamics prediction errors ``mu' - eta'`` (each solver says at which point of
    its update).
    """

    errors: Errors
    dynamics: Dynamics
    eps_x_ext: np.ndarray
    eps_x_int: np.ndarray


@dataclass(frozen=True)
class Solver:
    """One way of updating the intrinsic and extrinsic units of Algorithms 5 and 6.

    solve: ``(state, inputs, params, v4, v5, n_iter) -> (new state, Inference)``, one env
    step of inference with the hidden causes ``v4`` ``(B, 3)`` and ``v5`` ``(B, 2)`` and
    ``n_iter`` iterations; only the beliefs ``mu_int, mu_int1, mu_ext, mu_ext1`` change, and
    the given state's arrays are not written into.
    ext_dynamics_precision: ``params -> Pi_x`` of the extrinsic dynamics errors as the solver
    weighs them, broadcastable to ``(B, L, E, 3)``.
    """

    name: str
    solve: Callable[[AgentState, Inputs, Params, np.ndarray, np.ndarray, int], tuple[AgentState, Inference]]
    ext_dynamics_precision: Callable[[Params], np.ndarray]
