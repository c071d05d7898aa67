"""Deep hybrid active-inference agent (Priorelli & Stoianov) for ToolReach.

Public API: :class:`AIFAgent` (``reset``, ``act``, ``trace``), :class:`AgentConfig`
(tuned defaults), :func:`make_policy` (the runner's factory, ``aif_agent:make_policy``).
Math lives in pure-function modules: ``kinematics``, ``units``, ``intentions``, ``bmr``,
``discrete``; ``agent`` holds the state and one step of Algorithm 3.
"""

from .adapter import make_policy
from .agent import AIFAgent
from .config import AgentConfig

__all__ = ["AIFAgent", "AgentConfig", "make_policy"]
