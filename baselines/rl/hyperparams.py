"""Hyperparameters in rl-baselines3-zoo's layout: one YAML per algorithm, SB3's own arguments.

``hyperparams/<algo>.yml`` holds one section per training env (here :data:`ENV_ID`). Each
key of a section is either a keyword argument of the algorithm's stable-baselines3 class
(``policy``, ``n_steps``, ``gamma``, ``policy_kwargs`` ...), passed through unchanged, or
one of the :data:`TRAINING_KEYS` that say how the model is trained. Names are checked
against the class's signature (and ``policy_kwargs`` against the policy's, ``normalize``
against ``VecNormalize``'s); values of SB3's arguments are SB3's to check, which it does
when the model is built. Two notations of the zoo are understood:

* ``learning_rate: lin_3e-4`` (also ``clip_range``, ``clip_range_vf``): SB3's
  ``LinearSchedule`` from that value to 0 over the run;
* ``policy_kwargs: {activation_fn: ReLU}``: a class of ``torch.nn`` by name (with
  ``impl: sbx``, the ``flax.linen`` function of that name in lower case, ``relu``).

The training key ``impl`` (default ``sb3``) chooses the implementation: ``sbx`` trains an
off-policy algorithm with sbx's JAX class (:data:`~baselines.rl.algos.SBX_ALGOS`), whose
signature the names are then checked against (it lacks ``optimize_memory_usage`` and
``target_update_interval``, and adds ``policy_delay`` and ``qf_learning_rate``).
"""

from __future__ import annotations

import inspect
import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from baselines.rl.algos import ALGOS, IMPLS, algo_class, hyperparams_path
from baselines.rl.envs import ENV_ID
from toolreach_env.benchmark.errors import RunError, did_you_mean
from toolreach_env.conditions import CONDITIONS
from toolreach_env.env import ToolReachEnv

__all__ = [
    "SET_BY_TRAINING",
    "TRAINING_DEFAULTS",
    "TRAINING_KEYS",
    "HyperparameterError",
    "algo_kwargs",
    "check_non_negative_int",
    "check_positive_int",
    "impl_of",
    "normalize_kwargs",
    "parse_value",
    "read_hyperparameters",
]

SET_BY_TRAINING = ("self", "env", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model")
"""Arguments of the SB3 class that training sets itself; a hyperparameter file may not."""
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
"""Arguments that may be written ``lin_<value>`` (a linear decay to 0)."""
_POLICY_SET = ("self", "observation_space", "action_space", "lr_schedule")


class HyperparameterError(RunError):
    """A bad hyperparameter file, key or value; the message names it."""


def check_positive_int(name: str, value: Any) -> int:
    """``value`` if it is an int > 0 (not a bool), else :class:`HyperparameterError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise HyperparameterError(f"{name} must be a positive integer, got {value!r}")
    return value


def check_non_negative_int(name: str, value: Any) -> int:
    """``value`` if it is an int >= 0 (not a bool), else :class:`HyperparameterError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise HyperparameterError(f"{name} must be a non-negative integer, got {value!r}")
    return value


def _positive_count(name: str, value: Any) -> int:
    if isinstance(value, float) and value.is_integer():  # the zoo writes !!float 2e6
        value = int(value)
    return check_positive_int(name, value)


def _conditions(name: str, value: Any) -> list[str]:
    if not isinstance(value, list | tuple) or not value:
        raise HyperparameterError(f"{name} must name at least one condition, got {value!r}")
    for condition in value:
        if condition not in CONDITIONS:
            raise HyperparameterError(f"{name}: unknown condition {condition!r}, use {', '.join(CONDITIONS)}")
    return list(value)


def _env_kwargs(name: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise HyperparameterError(f"{name} must be a mapping of ToolReachEnv arguments, got {value!r}")
    for key, item in value.items():
        if key in ("obs_mode", "condition", "render_mode"):
            raise HyperparameterError(f"{name} may not set {key!r}: training sets it")
        if key == "reward_mode" and item != "dense":
            raise HyperparameterError(f"{name}: the RL baselines train on the dense reward")
    return dict(value)


def _normalize(name: str, value: Any) -> bool | dict[str, Any]:
    if isinstance(value, bool):
        return value
    if not isinstance(value, Mapping):
        raise HyperparameterError(
            f"{name} must be true, false or a mapping of VecNormalize arguments, got {value!r}"
        )
    from stable_baselines3.common.vec_env import VecNormalize

    _check_names(name, value, _parameters(VecNormalize, ("self", "venv", "gamma")), "VecNormalize")
    return dict(value)


def _vec_env(name: str, value: Any) -> str:
    from baselines.rl.envs import VEC_ENVS

    if value not in VEC_ENVS:
        raise HyperparameterError(f"{name}={value!r} is invalid: expected one of {', '.join(VEC_ENVS)}")
    return str(value)


def _bool(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise HyperparameterError(f"{name}={value!r} is invalid: expected true or false")
    return value


def _speed_levels(name: str, value: Any) -> int | None:
    return None if value is None else _positive_count(name, value)


def _fraction(name: str, value: Any) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
        raise HyperparameterError(f"{name}={value!r} is invalid: expected a number in [0, 1] or null")
    return float(value)


def _impl(name: str, value: Any) -> str:
    if value not in IMPLS:
        raise HyperparameterError(f"{name}={value!r} is invalid: expected one of {', '.join(IMPLS)}")
    return str(value)


TRAINING_KEYS: Mapping[str, tuple[Callable[[str, Any], Any], str]] = {
    "n_timesteps": (_positive_count, "env-step budget (toolreach train --timesteps overrides it)"),
    "n_envs": (_positive_count, "scenes stepped at once (batched) or worker processes (subproc)"),
    "vec_env": (
        _vec_env,
        "batched (all scenes in one process) or subproc (one worker each); --vec-env overrides it",
    ),
    "speed_levels": (
        _speed_levels,
        "moving objects move at an integer speed uniform in 0..speed_levels-1 px/step (null: uniform in [0, 8])",
    ),
    "speed_zero_fraction": (
        _fraction,
        "training variant: the fraction of episodes whose moving objects have speed 0, the others"
        " uniform over 1..speed_levels-1 (null: every level equally likely; needs speed_levels)",
    ),
    "normalize": (_normalize, "VecNormalize: true, false, or its keyword arguments"),
    "conditions": (_conditions, "conditions each training episode draws from, uniformly"),
    "env_kwargs": (_env_kwargs, "extra ToolReachEnv arguments (obs_mode is always 'vector')"),
    "max_episode_steps": (
        _positive_count,
        "env steps per training episode (the protocol's trials are 3000; a shorter training episode"
        " is truncated, flagged TimeLimit.truncated, which SB3 bootstraps; the evaluation is unchanged)",
    ),
    "checkpoint_freq": (_positive_count, "env steps between checkpoints (at the next rollout end)"),
    "keep_checkpoints": (_positive_count, "how many of the newest checkpoints are kept"),
    "eval_freq": (check_non_negative_int, "env steps between protocol evaluations (0 = none)"),
    "eval_trials": (_positive_count, "trials per condition of the fixed evaluation set"),
    "eval_steps": (_positive_count, "env steps per evaluation trial"),
    "eval_seed": (
        check_non_negative_int,
        "base seed of the evaluation set (the benchmark uses 0-9, tuning 100+)",
    ),
    "curve_freq": (_positive_count, "env steps between lines of curve.jsonl (at the next rollout end)"),
    "save_replay_buffer": (_bool, "checkpoints of an off-policy algorithm include its replay buffer"),
    "impl": (_impl, "sb3 (stable-baselines3, torch) or sbx (its JAX port; SAC and TQC only)"),
}
"""The keys of a section that are not SB3 arguments: name -> (check, meaning). All required but :data:`TRAINING_DEFAULTS`."""
TRAINING_DEFAULTS: Mapping[str, Any] = {"speed_zero_fraction": None, "impl": "sb3"}
"""Training keys a section may omit, and the value it then has (today's training, unchanged)."""


def _parameters(cls: Any, exclude: tuple[str, ...] = ()) -> list[str]:
    """The keyword arguments of ``cls``'s constructor, without ``exclude``."""
    params = inspect.signature(cls.__init__).parameters.values()
    return [
        p.name
        for p in params
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in exclude
    ]


def _check_names(where: str, values: Mapping[str, Any], known: list[str], owner: str) -> None:
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise HyperparameterError(f"{where}: unknown key(s) {unknown}; {owner} takes {', '.join(known)}")


def impl_of(hyperparams: Mapping[str, Any]) -> str:
    """The implementation a hyperparameter section trains with (``impl``; a section without it: ``sb3``)."""
    return str(hyperparams.get("impl", TRAINING_DEFAULTS["impl"]))


def _algo_class(algo: str, impl: str, where: str) -> Any:
    """:func:`~baselines.rl.algos.algo_class`, its refusal a :class:`HyperparameterError` naming ``where``."""
    try:
        return algo_class(algo, _impl("impl", impl))
    except ValueError as exc:
        raise HyperparameterError(f"{where}: {exc}") from None


def _check_known(algo: str, keys: Any, where: str, impl: str = "sb3") -> None:
    """Every top-level name of ``keys`` (``a`` of ``a.b``) is an argument of the class or a training key."""
    cls = _algo_class(algo, impl, where)
    sb3_names = _parameters(cls, SET_BY_TRAINING)
    unknown = sorted(key for key in keys if key.split(".")[0] not in (*sb3_names, *TRAINING_KEYS))
    if unknown:
        hint = did_you_mean(unknown[0].split(".")[0], (*sb3_names, *TRAINING_KEYS))
        raise HyperparameterError(
            f"{where}: unknown hyperparameter(s) {unknown}{hint}; use the arguments of {cls.__module__.split('.')[0]}"
            f" {cls.__name__} ({', '.join(sb3_names)}) or the training keys ({', '.join(TRAINING_KEYS)})"
        )


def _check(algo: str, section: Mapping[str, Any], where: str) -> dict[str, Any]:
    cls = _algo_class(algo, impl_of(section), where)
    _check_known(algo, section, where, impl_of(section))
    missing = [key for key in TRAINING_KEYS if key not in section and key not in TRAINING_DEFAULTS]
    if missing:
        raise HyperparameterError(f"{where}: missing training key(s) {missing}; see {hyperparams_path(algo)}")
    checked = dict(section)
    for key, (check, _) in TRAINING_KEYS.items():
        checked[key] = check(key, section.get(key, TRAINING_DEFAULTS.get(key)))
    if checked["speed_zero_fraction"] is not None and checked["speed_levels"] is None:
        raise HyperparameterError(
            f"{where}: speed_zero_fraction needs speed_levels (the protocol's speed levels, e.g. 9)"
        )
    policy_kwargs = section.get("policy_kwargs") or {}
    if not isinstance(policy_kwargs, Mapping):
        raise HyperparameterError(f"{where}: policy_kwargs must be a mapping, got {policy_kwargs!r}")
    policy = section.get("policy", "MlpPolicy")
    policy_cls = cls.policy_aliases.get(policy) if isinstance(policy, str) else None
    if policy_cls is not None:
        _check_names(f"{where}: policy_kwargs", policy_kwargs, _parameters(policy_cls, _POLICY_SET), policy)
    try:
        ToolReachEnv(condition=checked["conditions"][0], obs_mode="vector", **checked["env_kwargs"]).close()
    except (TypeError, ValueError) as exc:
        raise HyperparameterError(f"{where}: env_kwargs: {exc}") from exc
    return checked


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON (``1e-4``, ``[32, 32]``), else YAML (``{pi: [64]}``), else the text."""
    import yaml

    try:
        return json.loads(text)
    except json.JSONDecodeError:
        pass
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _override(section: dict[str, Any], key: str, value: Any) -> None:
    """Set ``key`` (``name``, or ``name.inner`` into a mapping) in ``section``."""
    *parents, leaf = key.split(".")
    target = section
    for depth, name in enumerate(parents):
        inner = target.get(name)
        if inner is None:
            inner = {}
        if not isinstance(inner, Mapping):
            raise HyperparameterError(
                f"override {key!r}: {'.'.join(parents[: depth + 1])!r} is not a mapping"
            )
        target[name] = dict(inner)
        target = target[name]
    target[leaf] = value


def read_hyperparameters(
    algo: str,
    path: str | os.PathLike[str] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The checked hyperparameter section of ``algo`` for :data:`ENV_ID`.

    Args:
        algo: a key of :data:`~baselines.rl.algos.ALGOS`.
        path: a YAML file in the layout of ``hyperparams/<algo>.yml`` (default that file).
        overrides: ``{key: value}`` replacing single settings; ``a.b`` reaches into a
            mapping (``policy_kwargs.net_arch``, ``normalize.norm_reward``).

    Raises:
        HyperparameterError: the file is missing or malformed, has no :data:`ENV_ID`
            section, or holds an unknown key or a bad training value.
    """
    import yaml

    if algo not in ALGOS:
        raise HyperparameterError(f"unknown algorithm {algo!r}: use one of {', '.join(ALGOS)}")
    source = Path(path) if path is not None else hyperparams_path(algo)
    if not source.is_file():
        raise HyperparameterError(f"hyperparameter file {source} does not exist")
    try:
        data = yaml.safe_load(source.read_text()) or {}
    except yaml.YAMLError as exc:
        raise HyperparameterError(f"hyperparameter file {source} is not valid YAML: {exc}") from exc
    if not isinstance(data, Mapping) or not isinstance(data.get(ENV_ID), Mapping):
        raise HyperparameterError(
            f"hyperparameter file {source} must hold a section {ENV_ID}: (a mapping of hyperparameters)"
        )
    section = dict(data[ENV_ID])
    section = _check(algo, section, str(source))
    if overrides:
        _check_known(algo, overrides, "overrides", str(overrides.get("impl", impl_of(section))))
        for key, value in overrides.items():
            _override(section, key, value)
        section = _check(algo, section, "overrides")
    return section


def normalize_kwargs(hyperparams: Mapping[str, Any]) -> dict[str, Any]:
    """``VecNormalize`` keyword arguments: ``normalize`` (false = a pass-through) and ``gamma``.

    The statistics file is saved beside every model, so a model trained without
    normalisation is wrapped too, with ``norm_obs`` and ``norm_reward`` off.
    """
    normalize = hyperparams["normalize"]
    kwargs = dict(normalize) if isinstance(normalize, Mapping) else {}
    if normalize is False:
        kwargs = {"norm_obs": False, "norm_reward": False}
    if "gamma" in hyperparams:
        kwargs["gamma"] = hyperparams["gamma"]
    return kwargs


def algo_kwargs(hyperparams: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of the algorithm's class: the section without :data:`TRAINING_KEYS`, zoo notations resolved.

    Raises:
        HyperparameterError: a ``lin_`` value that is not a number, or an unknown
            ``torch.nn`` class (``flax.linen`` function with ``impl: sbx``).
    """
    from stable_baselines3.common.utils import LinearSchedule

    kwargs = {k: v for k, v in hyperparams.items() if k not in TRAINING_KEYS}
    for key in SCHEDULE_KEYS:
        value = kwargs.get(key)
        if isinstance(value, str) and value.startswith("lin_"):
            try:
                start = float(value.removeprefix("lin_"))
            except ValueError:
                raise HyperparameterError(f"{key}: {value!r} is not lin_<number>") from None
            if not math.isfinite(start):
                raise HyperparameterError(f"{key}: {value!r} is not lin_<number>")
            kwargs[key] = LinearSchedule(start, 0.0, 1.0)
    policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
    activation = policy_kwargs.get("activation_fn")
    if isinstance(activation, str):
        policy_kwargs["activation_fn"] = _activation(activation.removeprefix("nn."), impl_of(hyperparams))
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


def _activation(name: str, impl: str) -> Any:
    """The activation named ``name``: a ``torch.nn`` class, or (sbx) the ``flax.linen`` function ``name.lower()``."""
    if impl == "sbx":
        import flax.linen

        function = getattr(flax.linen, name.lower(), None)
        if not callable(function) or isinstance(function, type):
            raise HyperparameterError(f"policy_kwargs.activation_fn: {name!r} is not a flax.linen activation")
        return function
    import torch

    found = getattr(torch.nn, name, None)
    if not (isinstance(found, type) and issubclass(found, torch.nn.Module)):
        raise HyperparameterError(f"policy_kwargs.activation_fn: {name!r} is not a torch.nn class")
    return found
