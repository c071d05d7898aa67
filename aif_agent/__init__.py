"""Deep hybrid active-inference agent (Priorelli & Stoianov) for ToolReach.

Public API: :class:`AIFAgent` (``reset``, ``act``, ``perceive``, ``trace``),
:class:`AgentConfig` (tuned defaults), :func:`make_policy` (the benchmark's factory,
registered as the agent ``aif``; ``aif-paper`` is the paper preset).

Modules, one concept each:

* pure maths: ``kinematics`` (the roto-translation and its Jacobians), ``units``
  (Algorithms 5 and 6, and the forward and backward passes to their fixed point),
  ``intentions`` (potential dynamics), ``bmr`` (Bayesian model reduction, Algorithm 2),
  ``discrete`` (the POMDP, Algorithms 1 and 4);
* the agent: ``config`` (:class:`AgentConfig`), ``presets`` (the paper preset, agent
  ``aif-paper``), ``state`` (the levels and entities, the state and static parameters),
  ``observations`` (env observations -> normalised inputs), ``dynamics`` (where the
  intentions act in the hierarchy), ``priors`` (the tuned static priors, shared by both
  solvers), ``solvers`` (``gauss_newton``: the extrinsic fixed point and Gauss-Newton
  steps; ``jacobi``: Euler steps of Algorithms 5-6), ``agent`` (one step of Algorithm 3 and
  the :class:`AIFAgent` shell);
* around it: ``policy`` (the benchmark policy and the video overlay), ``recorder``
  (per-step traces), ``figures`` (the paper's figures), ``commands`` (``toolreach trace``
  and ``toolreach figures``).
"""

from .agent import AIFAgent
from .config import AgentConfig
from .policy import make_policy

__all__ = ["AIFAgent", "AgentConfig", "make_policy"]
