"""Declared hyperparameter searches of the RL baselines: one YAML per algorithm, read by ``tune-rl --space``.

``baselines/rl/search/<algo>.yml`` states a whole search, so that it is one command
(``toolreach tune-rl --space baselines/rl/search/sac.yml``) and its budget is written down::

    algo: sac                 # a key of baselines.rl.algos.ALGOS
    seeds: [100]              # the tuning training seed (a search trains each point once)
    timesteps: 300000         # env steps per trial
    samples: 12               # points Optuna draws
    objective: score          # success, or tuning_score (success, then picks, then error)
    scheduler: fifo           # fifo, asha or median
    set:                      # hyperparameters fixed for every trial (as --set)
      eval_seed: 100          # evaluations on tuning trials (the benchmark's seeds are 0-9)
    search:                   # hyperparameter: [distribution, arguments...] (as --search)
      gamma: [uniform, 0.95, 0.99]
      n_steps: [choice, 1, 3, 5]

Options given on the command line win over the file's (``--timesteps 2048`` for a quick
try). The tuning seeds must stay apart from the benchmark's: ``seeds`` and ``set.eval_seed``
(and the seeds of the checkpoint selection, :mod:`baselines.rl.selection`) are >= 100.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines.rl.algos import ALGOS
from baselines.rl.hyperparams import HyperparameterError, check_positive_int, read_hyperparameters
from toolreach_env.benchmark.search_space import SearchSpace
from toolreach_env.benchmark.tuning import SCHEDULERS

__all__ = ["FIRST_TUNING_SEED", "SEARCH_DIR", "SearchFile", "read_search_file", "search_path"]

SEARCH_DIR = Path(__file__).with_name("search")
"""Where the committed search files live, one ``<algo>.yml`` per algorithm."""
FIRST_TUNING_SEED = 100
"""Tuning seeds are this and above; the benchmark's comparison seeds are below."""
_KEYS = ("algo", "seeds", "timesteps", "samples", "objective", "scheduler", "set", "search")
_OBJECTIVES = ("success", "score")  # baselines.rl.tune.OBJECTIVES (tune imports this module)


def search_path(algo: str) -> Path:
    """The committed search file of ``algo``: ``search/<algo>.yml``."""
    return SEARCH_DIR / f"{algo}.yml"


@dataclass(frozen=True)
class SearchFile:
    """A declared search (the attributes are the file's keys).

    Attributes:
        algo: a key of :data:`~baselines.rl.algos.ALGOS`.
        seeds: training seeds (>= :data:`FIRST_TUNING_SEED`; one for a search).
        timesteps: env-step budget per trial.
        samples: points drawn.
        objective: ``success`` or ``score``.
        scheduler: one of :data:`~toolreach_env.benchmark.tuning.SCHEDULERS`.
        overrides: hyperparameters every trial gets (``set``).
        space: the varied hyperparameters (``search``).
    """

    algo: str
    seeds: tuple[int, ...]
    timesteps: int
    samples: int
    objective: str
    scheduler: str
    overrides: Mapping[str, Any]
    space: SearchSpace

    @property
    def budget(self) -> int:
        """Env steps of the whole search: ``samples x timesteps`` (fewer if a scheduler stops trials)."""
        return self.samples * self.timesteps

    def values_to_check(self) -> list[dict[str, Any]]:
        """Overrides that reach every choice and both bounds of every distribution (the others at their first)."""
        first = {name: args[0] for name, (_, *args) in self.space.search}
        points = [dict(first)]
        for name, (kind, *args) in self.space.search:
            values = args if kind == "choice" else args[:2]
            points += [{**first, name: value} for value in values]
        return [{**self.overrides, **point} for point in points]


def _choice(path: Path, key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise HyperparameterError(f"{path}: {key}={value!r} is invalid: expected one of {', '.join(allowed)}")
    return str(value)


def _seeds(path: Path, value: Any) -> tuple[int, ...]:
    if not isinstance(value, list) or not value:
        raise HyperparameterError(f"{path}: seeds must be a list of tuning seeds, e.g. [100]")
    for seed in value:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < FIRST_TUNING_SEED:
            raise HyperparameterError(
                f"{path}: seeds: {seed!r} is not a tuning seed (an integer >= {FIRST_TUNING_SEED};"
                " the benchmark's comparison seeds are below)"
            )
    return tuple(value)


def _search(path: Path, value: Any) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    if not isinstance(value, Mapping) or not value:
        raise HyperparameterError(f"{path}: search must map hyperparameters to [distribution, arguments...]")
    for name, dist in value.items():
        if not isinstance(dist, list) or not dist:
            raise HyperparameterError(
                f"{path}: search.{name} must be [distribution, arguments...], got {dist!r}"
            )
    return tuple((str(name), tuple(dist)) for name, dist in value.items())


def read_search_file(path: str | os.PathLike[str]) -> SearchFile:
    """The checked search of ``path``: its keys, its distributions and every value it can draw.

    Raises:
        HyperparameterError: a missing or malformed file, an unknown or missing key, a seed
            below :data:`FIRST_TUNING_SEED`, or a value the algorithm refuses (every choice
            and both bounds of each distribution are tried, with ``set``).
        RunError: a bad distribution.
    """
    import yaml

    source = Path(path)
    if not source.is_file():
        raise HyperparameterError(f"search file {source} does not exist")
    try:
        data = yaml.safe_load(source.read_text())
    except yaml.YAMLError as exc:
        raise HyperparameterError(f"search file {source} is not valid YAML: {exc}") from exc
    if not isinstance(data, Mapping) or sorted(data) != sorted(_KEYS):
        found = sorted(data) if isinstance(data, Mapping) else data
        raise HyperparameterError(
            f"search file {source} must hold exactly the keys {', '.join(_KEYS)}; found {found}"
        )
    overrides = data["set"] or {}
    if not isinstance(overrides, Mapping):
        raise HyperparameterError(f"{source}: set must map hyperparameters to values")
    search = SearchFile(
        algo=_choice(source, "algo", data["algo"], tuple(ALGOS)),
        seeds=_seeds(source, data["seeds"]),
        timesteps=check_positive_int(f"{source}: timesteps", data["timesteps"]),
        samples=check_positive_int(f"{source}: samples", data["samples"]),
        objective=_choice(source, "objective", data["objective"], _OBJECTIVES),
        scheduler=_choice(source, "scheduler", data["scheduler"], SCHEDULERS),
        overrides=dict(overrides),
        space=SearchSpace(search=_search(source, data["search"]), samples=data["samples"]),
    )
    eval_seed = read_hyperparameters(search.algo, overrides=search.overrides)["eval_seed"]
    if eval_seed < FIRST_TUNING_SEED:
        raise HyperparameterError(f"{source}: set.eval_seed must be a tuning seed (>= {FIRST_TUNING_SEED})")
    for values in search.values_to_check():
        read_hyperparameters(search.algo, overrides=values)
    return search
