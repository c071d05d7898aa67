"""Finding agents: names registered by installed packages, or a ``"module:factory"`` string.

A package contributes agents through the ``toolreach.agents`` entry-point group of its
``pyproject.toml``, one line per agent::

    [project.entry-points."toolreach.agents"]
    my-agent = "my_package.policy:make_policy"

The module is imported only when the agent is asked for (:func:`load_agent`), so listing
agents and importing the benchmark import no agent code. A ``"module:factory"`` string works
without registering anything (the module must be importable, e.g. a file in the working
directory), and so does the factory itself (a function, a class, a ``functools.partial``).
:func:`load_agent` resolves any of them once into an :class:`Agent`, the value a run, its
workers and its fingerprint use.

A factory may say more about itself with :func:`describe`: the code whose change changes
its results (hashed into each run's configuration), whether it needs a ``model`` file, its
rank as the demo's agent, and the dataclass its ``**options`` fill in.
:func:`agent_options` lists what an agent accepts (its keyword parameters, or the fields of
that dataclass) with their types and defaults; :func:`check_option_names` refuses a name it
does not accept in one line that lists them.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import importlib.util
import inspect
import sys
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeVar, cast

from toolreach_env.benchmark.errors import AgentNotFoundError, RunError, did_you_mean, install_hint
from toolreach_env.benchmark.policy import Policy, PolicyFactory

__all__ = [
    "ENTRY_POINT_GROUP",
    "Agent",
    "AgentInfo",
    "AgentLike",
    "AgentOption",
    "agent_available",
    "agent_info",
    "agent_options",
    "agent_problem",
    "check_option_names",
    "describe",
    "load_agent",
    "load_factory",
    "model_alone",
    "registered_agents",
    "resolve_agent",
]

ENTRY_POINT_GROUP = "toolreach.agents"
"""The entry-point group that names agents."""

F = TypeVar("F", bound=Callable[..., Any])


def model_alone(model: Path) -> tuple[Path, ...]:
    """The files of a model path when the agent names no companions: the file itself."""
    return (Path(model),)


@dataclass(frozen=True)
class AgentInfo:
    """What the benchmark needs to know about an agent beyond its factory.

    Attributes:
        sources: modules or packages whose code determines the agent's results; empty = the
            factory's own module. A package name means every file of the package.
        requires_model: the agent cannot run without a ``model`` option (a file).
        demo_priority: ``toolreach demo`` without ``--agent`` runs the available agent with
            the highest priority.
        requires: top-level modules the agent imports only when it runs (e.g. ``torch``);
            when one is not installed the agent is unavailable and loading it says so.
        extra: the optional-dependency group of the distribution that installs ``requires``,
            named in that message.
        model_files: the files a ``model`` path stands for (the file and e.g. its
            normalisation statistics), in the model's folder; what a backend without a
            shared file system ships to its workers.
        options: for a factory taking ``**options``: the dataclass they fill in (its fields
            are the options), or an instance of it (its values are then the defaults, e.g. a
            preset); None = the factory's keyword parameters are all its options.
    """

    sources: tuple[str, ...] = ()
    requires_model: bool = False
    demo_priority: int = 0
    requires: tuple[str, ...] = ()
    extra: str | None = None
    model_files: Callable[[Path], Sequence[Path]] = model_alone
    options: Any = None


def describe(
    *,
    sources: tuple[str, ...] = (),
    requires_model: bool = False,
    demo_priority: int = 0,
    requires: tuple[str, ...] = (),
    extra: str | None = None,
    model_files: Callable[[Path], Sequence[Path]] = model_alone,
    options: Any = None,
) -> Callable[[F], F]:
    """Decorator attaching an :class:`AgentInfo` to a policy factory (as ``agent_info``)."""
    if options is not None and not dataclasses.is_dataclass(options):
        raise TypeError(f"describe(options={options!r}): expected a dataclass or an instance of one")

    def mark(factory: F) -> F:
        factory.agent_info = AgentInfo(  # type: ignore[attr-defined]
            tuple(sources), requires_model, demo_priority, tuple(requires), extra, model_files, options
        )
        return factory

    return mark


def registered_agents() -> Mapping[str, str]:
    """Installed agents: name -> ``"module:factory"`` (read-only, sorted by name)."""
    found = {ep.name: ep.value for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    return MappingProxyType(dict(sorted(found.items())))


def resolve_agent(agent: str) -> str:
    """The ``"module:factory"`` string of ``agent`` (a registered name or such a string).

    Raises:
        AgentNotFoundError: ``agent`` is neither a registered name nor ``"module:factory"``.
    """
    return _resolve(agent, registered_agents())


def _resolve(agent: str, agents: Mapping[str, str]) -> str:
    if agent in agents:
        return agents[agent]
    module, sep, attr = agent.partition(":")
    if sep and module and attr:
        return agent
    known = ", ".join(agents) or "(none installed)"
    raise AgentNotFoundError(
        f"unknown agent {agent!r}{did_you_mean(agent, agents)}: use one of {known} or a 'module:factory' string"
    )


@dataclass(frozen=True)
class Agent:
    """One agent, resolved once: what a run, its workers, Ray tasks and its fingerprint use.

    Build it with :func:`load_agent` from a registered name, a ``"module:factory"`` string
    or a factory callable.

    Attributes:
        label: what runs, records and messages call the agent: the registered name, the
            ``"module:factory"`` string, or the factory's ``"module:qualname"``.
        factory: ``factory(batch_size, env_kwargs, **options) -> Policy``.
        info: the factory's :class:`AgentInfo`, with ``sources`` filled in.
        spec: the importable ``"module:attr"`` of the factory (the run's ``agent_factory``),
            None for a factory that cannot be imported by name (a ``functools.partial``, a
            closure, a lambda).
        registered: ``label`` is a name of the ``toolreach.agents`` entry points.

    Worker processes receive the Agent pickled (Ray: cloudpickled): a factory defined at a
    module's top level, a class, or a ``functools.partial`` of one with picklable
    arguments runs with any number of workers; a lambda or a closure runs with
    ``workers=1`` (or on Ray) only.
    """

    label: str
    factory: PolicyFactory
    info: AgentInfo
    spec: str | None = None
    registered: bool = False

    @property
    def module(self) -> str:
        """The module holding the factory's code (where a working-directory agent lives)."""
        if self.spec is not None:
            return self.spec.partition(":")[0]
        return _callable_module(self.factory)

    def make(self, batch_size: int, env_kwargs: Mapping[str, Any], **options: Any) -> Policy:
        """A policy of this agent for ``batch_size`` envs of ``env_kwargs``."""
        return self.factory(batch_size, env_kwargs, **options)


AgentLike = str | PolicyFactory | Agent
"""What the harness accepts as an agent: a name, ``"module:factory"``, a factory or an :class:`Agent`."""


def load_agent(agent: AgentLike) -> Agent:
    """Resolve ``agent`` (a registered name, ``"module:factory"``, a factory or an Agent) once.

    An :class:`Agent` is returned as it is. A name or string is looked up and its module
    imported; a callable is taken as the factory.

    Raises:
        AgentNotFoundError: the name is unknown, its module cannot be imported, the module
            has no such callable, a module the factory ``requires`` is not installed (the
            message names the extra that installs it), or ``agent`` is of another type.
    """
    if isinstance(agent, Agent):
        return agent
    if isinstance(agent, str):
        agents = registered_agents()
        spec = _resolve(agent, agents)
        factory = _import_factory(agent, spec)
        return Agent(agent, factory, _filled_info(factory, spec), spec, agent in agents)
    if callable(agent):
        importable = _importable_spec(agent)
        label = importable or _callable_label(agent)
        _check_requires(label, _declared_info(agent))
        return Agent(label, agent, _filled_info(agent, importable), importable)
    raise AgentNotFoundError(
        f"agent={agent!r} is invalid: expected a registered name, a 'module:factory' string,"
        " a factory callable or an Agent"
    )


def _import_factory(agent: str, spec: str) -> PolicyFactory:
    """Import the factory ``spec`` names (``agent`` as the user wrote it, for messages)."""
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module_name.startswith(exc.name):
            raise AgentNotFoundError(
                f"agent {agent!r} is not available: module {module_name!r} is not installed"
            ) from exc
        raise AgentNotFoundError(
            f"agent {agent!r} could not be loaded: {module_name!r} needs missing module {exc.name!r}"
        ) from exc
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise AgentNotFoundError(f"agent {agent!r}: {module_name!r} has no callable {attr!r}")
    _check_requires(agent, _declared_info(factory))
    return cast(PolicyFactory, factory)


def _declared_info(factory: Callable[..., Any]) -> AgentInfo | None:
    """The :class:`AgentInfo` :func:`describe` attached (to the function a partial wraps too)."""
    while isinstance(factory, functools.partial):
        factory = factory.func
    info = getattr(factory, "agent_info", None)
    return info if isinstance(info, AgentInfo) else None


def _check_requires(agent: str, info: AgentInfo | None) -> None:
    if info is None:
        return
    missing = [name for name in info.requires if importlib.util.find_spec(name) is None]
    if missing:
        needs = f"the {info.extra!r} extra" if info.extra else "more packages"
        install = f"; {install_hint(info.extra)}" if info.extra else ""
        raise AgentNotFoundError(
            f"agent {agent!r} is not available: it needs {needs} (missing module"
            f"{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))}){install}"
        )


def _filled_info(factory: Callable[..., Any], spec: str | None) -> AgentInfo:
    info = _declared_info(factory) or AgentInfo()
    if not info.sources:
        module = spec.partition(":")[0] if spec else _callable_module(factory)
        info = dataclasses.replace(info, sources=(module,))
    return info


def _callable_module(factory: Callable[..., Any]) -> str:
    while isinstance(factory, functools.partial):
        factory = factory.func
    module = getattr(factory, "__module__", None) or type(factory).__module__
    return str(module)


def _callable_label(factory: Callable[..., Any]) -> str:
    """``"module:qualname"`` of a factory; a partial as ``partial(<its function's label>)``."""
    if isinstance(factory, functools.partial):
        return f"partial({_callable_label(factory.func)})"
    qualname = getattr(factory, "__qualname__", None) or type(factory).__qualname__
    return f"{_callable_module(factory)}:{qualname}"


def _importable_spec(factory: Callable[..., Any]) -> str | None:
    """``"module:qualname"`` if importing it gives back ``factory`` itself, else None."""
    module_name = getattr(factory, "__module__", None)
    qualname = getattr(factory, "__qualname__", None)
    module = sys.modules.get(module_name) if isinstance(module_name, str) else None
    if module is None or module_name == "__main__" or not isinstance(qualname, str) or "<" in qualname:
        return None  # a script's own module is importable by that name only in its own process
    found: Any = module
    for part in qualname.split("."):
        found = getattr(found, part, None)
    return f"{module_name}:{qualname}" if found is factory else None


def load_factory(agent: str) -> PolicyFactory:
    """Import and return the policy factory of ``agent`` (a name or ``"module:factory"``).

    Raises:
        AgentNotFoundError: as :func:`load_agent`.
    """
    return load_agent(agent).factory


def agent_info(agent: str) -> AgentInfo:
    """The :class:`AgentInfo` of ``agent``, with ``sources`` filled in.

    Raises:
        AgentNotFoundError: as :func:`load_agent`.
    """
    return load_agent(agent).info


def agent_problem(agent: str) -> str | None:
    """Why ``agent`` cannot be loaded here (the :func:`load_agent` message), None if it can."""
    try:
        load_agent(agent)
    except AgentNotFoundError as exc:
        return str(exc)
    return None


def agent_available(agent: str) -> bool:
    """True if :func:`load_agent` would succeed for ``agent``."""
    return agent_problem(agent) is None


@dataclass(frozen=True)
class AgentOption:
    """One option an agent accepts.

    Attributes:
        name: the keyword.
        kind: its annotated type as written (e.g. ``"float"``, ``"tuple[float, ...]"``), or
            ``""`` when not annotated.
        default: its default; :data:`inspect.Parameter.empty` for a required option.
    """

    name: str
    kind: str = ""
    default: Any = inspect.Parameter.empty

    def __str__(self) -> str:
        """``name: kind = default`` (``(required)`` for an option without default)."""
        text = f"{self.name}: {self.kind}" if self.kind else self.name
        if self.default is inspect.Parameter.empty:
            return f"{text} (required)"
        return f"{text} = {self.default!r}"


def _type_text(hint: Any) -> str:
    if isinstance(hint, str):
        return hint
    if isinstance(hint, type) and typing.get_origin(hint) is None:
        return hint.__name__
    return str(hint).replace("typing.", "")


def _hints(target: Any) -> dict[str, Any]:
    try:
        return typing.get_type_hints(target)
    except Exception:  # noqa: BLE001 - an annotation that does not resolve: shown as written
        return dict(getattr(target, "__annotations__", {}))


def _dataclass_options(options: Any) -> tuple[AgentOption, ...]:
    """The fields of a dataclass (or an instance: its values as defaults) as options."""
    cls = options if isinstance(options, type) else type(options)
    hints = _hints(cls)
    found = []
    for field in dataclasses.fields(cls):
        if not field.init:
            continue
        if not isinstance(options, type):
            default = getattr(options, field.name)
        elif field.default is not dataclasses.MISSING:
            default = field.default
        elif field.default_factory is not dataclasses.MISSING:
            default = field.default_factory()
        else:
            default = inspect.Parameter.empty
        found.append(AgentOption(field.name, _type_text(hints.get(field.name, field.type)), default))
    return tuple(found)


def agent_options(agent: AgentLike) -> tuple[AgentOption, ...] | None:
    """The options ``agent`` accepts: its factory's keyword parameters (after ``batch_size``
    and ``env_kwargs``), or for a factory taking ``**options`` the fields of the dataclass
    its :func:`describe` names. None when it takes ``**options`` and names none (any name
    may be valid), or its signature cannot be read.

    Raises:
        AgentNotFoundError: as :func:`load_agent`.
    """
    resolved = load_agent(agent)
    try:
        parameters = list(inspect.signature(resolved.factory).parameters.values())[2:]
    except (TypeError, ValueError):
        return None
    hints = _hints(resolved.factory)
    named = tuple(
        AgentOption(p.name, _type_text(hints[p.name]) if p.name in hints else "", p.default)
        for p in parameters
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    )
    if not any(p.kind is p.VAR_KEYWORD for p in parameters):
        return named
    if resolved.info.options is None:
        return None
    return named + _dataclass_options(resolved.info.options)


def check_option_names(agent: AgentLike, names: Iterable[str], *, flag: str = "option") -> None:
    """Refuse an option name ``agent`` does not accept (:func:`agent_options`; nothing is
    checked when those are not known).

    Args:
        agent: the agent.
        names: the option names given.
        flag: what the message calls an option (e.g. ``"--agent-option"``).

    Raises:
        RunError: one line naming the option, the closest valid name and every valid option
            with its type and default.
        AgentNotFoundError: as :func:`load_agent`.
    """
    options = agent_options(agent)
    if options is None:
        return
    valid = [option.name for option in options]
    for name in names:
        if name not in valid:
            listed = "; ".join(map(str, options)) or "none"
            label = load_agent(agent).label
            raise RunError(
                f"{flag} {name!r}: agent {label!r} has no such option{did_you_mean(name, valid)};"
                f" its options are {listed}"
            )
