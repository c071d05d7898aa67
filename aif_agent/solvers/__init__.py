"""Solvers of the intrinsic and extrinsic units (Algorithms 5 and 6), one module each.

* ``"gauss_newton"`` (:mod:`aif_agent.solvers.gauss_newton`, the default): the extrinsic
  units at their fixed point and damped Gauss-Newton steps on each pathway's joints (its
  former name ``"sweep"`` is an alias, :data:`aif_agent.config.EXT_SOLVER_ALIASES`);
* ``"jacobi"`` (:mod:`aif_agent.solvers.jacobi`): Algorithms 5 and 6 as written, one Euler
  step of every unit per iteration.

:data:`SOLVERS` maps ``AgentConfig.ext_solver`` to its :class:`~aif_agent.solvers.base.Solver`;
every caller (the agent's step, perception, the settling at reset, the trace recorder) goes
through it.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from . import gauss_newton, jacobi
from .base import Inference, Solver

__all__ = ["SOLVERS", "Inference", "Solver"]

SOLVERS: Mapping[str, Solver] = MappingProxyType({s.name: s for s in (gauss_newton.SOLVER, jacobi.SOLVER)})
"""``AgentConfig.ext_solver`` -> its solver (the names of :data:`aif_agent.config.EXT_SOLVERS`)."""
