"""Minari datasets of an agent's episodes on the training distribution (``toolreach dataset``).

An episode is played as the RL baselines train: the vector observation, the condition
drawn uniformly from ``conditions`` and a moving object's speed uniform in
``0 .. speed_levels - 1`` px/step, both by the env's own generators
(:class:`~toolreach_env.vector.ToolReachVectorEnv` with ``mix_single=True``, the draw of
the training env). Episode ``i`` is reset with the seed :func:`episode_seed` gives, a
stream of its own (disjoint from the benchmark's trial seeds and from training's), so an
episode is replayed by resetting the dataset's env (:func:`dataset_env`, what
``MinariDataset.recover_environment()`` builds) with the seed stored beside it.

Episodes run in batches of one condition (the agent's factory is told its condition, as in
a benchmark run), every episode for ``max_episode_steps`` steps (ToolReach episodes never
terminate: the last step is a truncation). What is stored per episode, in Minari's layout
(``T`` = ``max_episode_steps``): ``observations`` ``(T + 1, 35)`` float32 (the vector
observation, whatever observation the agent reads), ``actions`` ``(T, 4)`` float32 (as the
env applies them: clipped to [-1, 1]), ``rewards``, ``terminations``, ``truncations``
``(T,)``, and ``infos``: every key of the env's info ``(T + 1,)`` (the reset's first). Its
metadata holds the seed, the condition, the speeds and the benchmark's success rule
applied to the episode; the dataset's metadata (``toolreach`` key) the agent, its options,
the model's digest, the seeds, the env arguments and the toolreach version.

The dataset is built under a temporary folder of the root and renamed into place when
complete, so a dataset is whole or absent; an interrupted collection leaves nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import shlex
import shutil
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolreach_env import MAX_EPISODE_STEPS, __version__
from toolreach_env.benchmark.agents import Agent, check_option_names, load_agent
from toolreach_env.benchmark.arguments import (
    MODEL_HELP,
    add_key_values,
    agent_help,
    conditions,
    env_argument_names,
    non_negative_int,
    positive_int,
)
from toolreach_env.benchmark.errors import RunError, RunInterrupted, install_hint
from toolreach_env.benchmark.files import TMP_MARK, fsync_dir, raise_on_signals, shield_signals, write_json
from toolreach_env.benchmark.policy import Policy, SeedablePolicy, obs_mode_of
from toolreach_env.benchmark.progress import ProgressBar, progress
from toolreach_env.benchmark.protocol import DEFAULT_CONDITIONS, ProtocolConfig, trial_metrics
from toolreach_env.benchmark.provenance import file_sha256
from toolreach_env.benchmark.runner import RunConfig, check_agent
from toolreach_env.observation import vector_observation
from toolreach_env.vector import SingleView, ToolReachVectorEnv

__all__ = [
    "DATASET_ENV_ID",
    "DEFAULT_BATCH",
    "DatasetConfig",
    "DatasetResult",
    "Episode",
    "add_command",
    "collect",
    "dataset_env",
    "default_dataset_id",
    "env_spec",
    "episode_seed",
    "make_dataset",
]

DATASET_ENV_ID = "toolreach/ToolReachMixed-v0"
"""The id of the dataset's env spec (the training env's name; not a registered id: the spec
carries its entry point, :func:`dataset_env`, and its arguments)."""
DEFAULT_BATCH = 30
"""Episodes collected together (then written), at most; each batch is split by condition."""
_DATASET_STREAM = 0x64617461  # the spawn key of dataset seeds (the benchmark's keys are condition indices)
_NAMESPACE_FILE = "namespace_metadata.json"  # Minari's record that a folder is a namespace


def episode_seed(seed: int, index: int) -> int:
    """The reset seed of episode ``index`` of a dataset with base seed ``seed`` (a stream of its own)."""
    sequence = np.random.SeedSequence(seed, spawn_key=(_DATASET_STREAM, index))
    return int(sequence.generate_state(1)[0])


def dataset_env(
    conditions: Sequence[str] = DEFAULT_CONDITIONS,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    speed_levels: int | None = ProtocolConfig.speed_levels,
    speed_zero_fraction: float | None = None,
    **env_kwargs: Any,
) -> SingleView:
    """The training distribution as one ``gym.Env``: the entry point of a dataset's env spec.

    One sub-env of the batched env (vector observation, the condition and the speed drawn
    at each reset as training draws them, truncation after ``max_episode_steps``): reset
    with an episode's ``seed`` it replays that episode of the dataset.
    """
    # SingleView hands its first argument to ToolReachVectorEnv as the conditions
    return SingleView(
        tuple(conditions),  # type: ignore[arg-type]
        max_episode_steps=max_episode_steps,
        speed_levels=speed_levels,
        speed_zero_fraction=speed_zero_fraction,
        mix_single=True,
        obs_mode="vector",
        **env_kwargs,
    )


@dataclass(frozen=True)
class DatasetConfig:
    """What a dataset holds: which episodes, how long, of which env.

    Attributes:
        episodes: episodes to collect (> 0).
        max_episode_steps: env steps per episode (default the protocol's 3000).
        seed: base seed of the episodes' seeds (:func:`episode_seed`).
        conditions: the conditions episodes draw from (default the protocol's three).
        speed_levels: the speed levels drawn per episode (the protocol's 9).
        env_kwargs: extra ``ToolReachEnv`` arguments.
        agent_options: keyword options of the agent's factory, ``(name, value)`` pairs.
        batch_size: episodes collected together, at most.

    Raises:
        RunError: a value out of range, naming it.
    """

    episodes: int
    max_episode_steps: int = MAX_EPISODE_STEPS
    seed: int = 0
    conditions: tuple[str, ...] = DEFAULT_CONDITIONS
    speed_levels: int = ProtocolConfig.speed_levels
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    agent_options: tuple[tuple[str, Any], ...] = ()
    batch_size: int = DEFAULT_BATCH

    def __post_init__(self) -> None:
        for name in ("episodes", "max_episode_steps", "speed_levels", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise RunError(f"{name}={value!r} is invalid: expected an integer > 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise RunError(f"seed={self.seed!r} is invalid: expected an integer >= 0")
        object.__setattr__(self, "conditions", conditions(self.conditions))
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))

    @property
    def options(self) -> dict[str, Any]:
        """The agent's options as a dict."""
        return dict(self.agent_options)

    def env_arguments(self) -> dict[str, Any]:
        """The keyword arguments of :func:`dataset_env` (JSON values: the env spec's kwargs)."""
        return {
            "conditions": list(self.conditions),
            "max_episode_steps": self.max_episode_steps,
            "speed_levels": self.speed_levels,
            **self.env_kwargs,
        }


def env_spec(config: DatasetConfig) -> Any:
    """The gymnasium ``EnvSpec`` of the dataset's env: ``gym.make(spec)`` builds :func:`dataset_env`."""
    from gymnasium.envs.registration import EnvSpec

    return EnvSpec(
        id=DATASET_ENV_ID,
        entry_point=f"{__name__}:dataset_env",
        max_episode_steps=config.max_episode_steps,
        kwargs=config.env_arguments(),
    )


def default_dataset_id(agent_label: str) -> str:
    """``toolreach/<agent>-v0``: the agent's label with what a Minari name cannot hold made ``_``."""
    return f"toolreach/{re.sub(r'[^-_A-Za-z0-9]', '_', agent_label)}-v0"


@dataclass(frozen=True)
class Episode:
    """One collected episode (``T`` steps), in Minari's layout.

    Attributes:
        index: its index in the dataset.
        seed: the seed its env was reset with.
        condition: its condition.
        observations: ``(T + 1, 35)`` float32 vector observations, the reset's first.
        actions: ``(T, 4)`` float32 actions as applied (clipped to [-1, 1]).
        rewards: ``(T,)`` float64.
        truncations: ``(T,)`` bool, the last True.
        infos: each info key -> ``(T + 1,)`` values (the reset's first).
    """

    index: int
    seed: int
    condition: str
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    truncations: np.ndarray
    infos: dict[str, np.ndarray]

    def metadata(self) -> dict[str, Any]:
        """The episode's metadata: condition, speeds (px/step), grasp and the benchmark's success rule."""
        metrics = trial_metrics(self.infos["tip_to_ball"][1:], self.infos["grasped"][1:])
        return {
            "condition": self.condition,
            "tool_speed": float(self.infos["tool_speed"][0]),
            "ball_speed": float(self.infos["ball_speed"][0]),
            "picked": metrics.picked,
            "success": metrics.success,
            "error": metrics.error,
        }

    def buffer(self) -> Any:
        """The episode as a Minari ``EpisodeBuffer``."""
        from minari.data_collector import EpisodeBuffer

        infos = {
            key: (value.tolist() if value.dtype.kind == "U" else value) for key, value in self.infos.items()
        }
        return EpisodeBuffer(
            seed=self.seed,
            observations=self.observations,
            actions=self.actions,
            rewards=self.rewards,
            terminations=np.zeros_like(self.truncations),
            truncations=self.truncations,
            infos=infos,
        )


@dataclass
class _Collector:
    """Plays episodes with one agent, caching one policy per (condition, size) and env per (size, mode)."""

    agent: Agent
    config: DatasetConfig
    _policies: dict[tuple[str, int], Policy] = field(default_factory=dict)
    _envs: dict[tuple[int, str], ToolReachVectorEnv] = field(default_factory=dict)

    def env(self, size: int, obs_mode: str) -> ToolReachVectorEnv:
        key = (size, obs_mode)
        if key not in self._envs:
            cfg = self.config
            self._envs[key] = ToolReachVectorEnv(
                size,
                cfg.conditions,
                max_episode_steps=cfg.max_episode_steps,
                autoreset_mode="disabled",
                speed_levels=cfg.speed_levels,
                mix_single=True,
                obs_mode=obs_mode,
                **cfg.env_kwargs,
            )
        return self._envs[key]

    def policy(self, condition: str, size: int) -> Policy:
        key = (condition, size)
        if key not in self._policies:
            env_kwargs = {"condition": condition, **self.config.env_kwargs}
            self._policies[key] = self.agent.make(size, env_kwargs, **self.config.options)
        return self._policies[key]

    def conditions_of(self, seeds: Sequence[int]) -> list[str]:
        """Each seed's episode condition (a reset only: the draw comes first)."""
        env = self.env(len(seeds), "vector")
        env.reset(seed=list(seeds))
        return env.active_conditions

    def close(self) -> None:
        for env in self._envs.values():
            env.close()

    def play(self, indices: Sequence[int], condition: str, bar: ProgressBar) -> list[Episode]:
        """Episodes ``indices`` (all of ``condition``) played together."""
        seeds = [episode_seed(self.config.seed, i) for i in indices]
        policy = self.policy(condition, len(seeds))
        env = self.env(len(seeds), obs_mode_of(policy))
        obs, info = env.reset(seed=seeds)
        if env.active_conditions != [condition] * len(seeds):
            raise RuntimeError("an episode's condition differs from the one drawn for it")
        if isinstance(policy, SeedablePolicy):
            policy.seed(seeds)
        policy.reset(obs)
        steps = _Steps(len(seeds), self.config.max_episode_steps)
        steps.record(0, self._vector(env, obs), info)
        for t in range(self.config.max_episode_steps):
            actions = np.asarray(policy.act(obs))
            if actions.shape != (len(seeds), 4):
                raise RunError(
                    f"agent {self.agent.label!r} returned actions of shape {actions.shape},"
                    f" expected {(len(seeds), 4)}"
                )
            try:
                obs, reward, _, truncated, info = env.step(actions)
            except ValueError as exc:  # NaN or unreadable actions: the env's message names them
                raise RunError(f"agent {self.agent.label!r}: {exc}") from None
            steps.record(t + 1, self._vector(env, obs), info, actions, reward, truncated)
            bar.update(len(seeds))
        return steps.episodes(indices, seeds, condition)

    @staticmethod
    def _vector(env: ToolReachVectorEnv, obs: Any) -> np.ndarray:
        if isinstance(obs, dict):  # the same bits as the env's vector observation
            return vector_observation(obs, env.config.half_width, env.config.max_joint_speed)
        return np.array(obs, dtype=np.float32)


class _Steps:
    """The arrays of a batch of ``size`` episodes of ``steps`` steps, filled step by step."""

    def __init__(self, size: int, steps: int) -> None:
        self.observations = np.empty((steps + 1, size, 35), dtype=np.float32)
        self.actions = np.empty((steps, size, 4), dtype=np.float32)
        self.rewards = np.empty((steps, size), dtype=np.float64)
        self.truncations = np.empty((steps, size), dtype=bool)
        self.infos: dict[str, np.ndarray] = {}
        self._steps = steps

    def record(
        self,
        t: int,
        obs: np.ndarray,
        info: Mapping[str, Any],
        actions: np.ndarray | None = None,
        reward: np.ndarray | None = None,
        truncated: np.ndarray | None = None,
    ) -> None:
        """Row ``t`` of the observations and infos (and, after a step, row ``t - 1`` of the rest)."""
        self.observations[t] = obs
        for key, value in info.items():
            if key.startswith("_"):
                continue
            column = np.asarray(value)
            if key not in self.infos:
                self.infos[key] = np.empty((self._steps + 1, *column.shape), dtype=column.dtype)
            self.infos[key][t] = column
        if actions is not None and reward is not None and truncated is not None:
            self.actions[t - 1] = np.clip(actions.astype(np.float64), -1.0, 1.0)
            self.rewards[t - 1] = reward
            self.truncations[t - 1] = truncated

    def episodes(self, indices: Sequence[int], seeds: Sequence[int], condition: str) -> list[Episode]:
        return [
            Episode(
                index,
                seed,
                condition,
                self.observations[:, j].copy(),
                self.actions[:, j].copy(),
                self.rewards[:, j].copy(),
                self.truncations[:, j].copy(),
                {key: value[:, j].copy() for key, value in self.infos.items()},
            )
            for j, (index, seed) in enumerate(zip(indices, seeds, strict=True))
        ]


def collect(agent: Agent, config: DatasetConfig, bar: ProgressBar) -> Iterator[list[Episode]]:
    """The dataset's episodes, a batch of up to ``config.batch_size`` at a time, in index order.

    Each batch of consecutive indices is played as one group per condition.

    Raises:
        RunError: the agent returned actions of the wrong shape.
    """
    collector = _Collector(agent, config)
    try:
        for start in range(0, config.episodes, config.batch_size):
            indices = list(range(start, min(start + config.batch_size, config.episodes)))
            drawn = collector.conditions_of([episode_seed(config.seed, i) for i in indices])
            played: list[Episode] = []
            for condition in dict.fromkeys(drawn):
                group = [i for i, c in zip(indices, drawn, strict=True) if c == condition]
                played += collector.play(group, condition, bar)
            yield sorted(played, key=lambda episode: episode.index)
    finally:
        collector.close()


@dataclass(frozen=True)
class DatasetResult:
    """A written dataset.

    Attributes:
        dataset_id: its Minari id.
        root: the Minari datasets root it is under (``MINARI_DATASETS_PATH``).
        path: its folder, ``root / dataset_id``.
        episodes: episodes written.
        steps: env steps written.
        successes: episodes that meet the benchmark's success rule.
    """

    dataset_id: str
    root: Path
    path: Path
    episodes: int
    steps: int
    successes: int


def _check_env(config: DatasetConfig) -> None:
    """Build the dataset's env once, so that a bad env argument is refused before any episode runs."""
    try:
        dataset_env(**config.env_arguments()).close()
    except (ValueError, TypeError) as exc:
        raise RunError(f"--env: {exc}") from None


def _import_minari() -> Any:
    try:
        import minari
    except ImportError as exc:
        raise RunError(f"datasets need the minari package ({exc}); {install_hint('data')}") from None
    return minari


def _check_dataset_id(dataset_id: str) -> None:
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        namespace, _, _ = parse_dataset_id(dataset_id)
    except (ValueError, TypeError):
        namespace = None
    if namespace is None or "-v" not in dataset_id:
        raise RunError(
            f"--name {dataset_id!r} is invalid: expected NAMESPACE/NAME-vVERSION (e.g. toolreach/oracle-v0;"
            " letters, digits, '-' and '_')"
        )


@contextlib.contextmanager
def _minari_root(root: Path) -> Iterator[None]:
    """Point Minari (which reads ``MINARI_DATASETS_PATH`` at each call) at ``root`` for the block."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if before is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def _staging(root: Path, dataset_id: str) -> Path:
    """The temporary root a dataset is built under (beside its final place, on the same disk)."""
    return root / f".{dataset_id.replace('/', '_')}{TMP_MARK}{os.getpid()}"


def _remove_stale_staging(root: Path, dataset_id: str) -> None:
    """Remove what killed collections of ``dataset_id`` left (their process is gone)."""
    prefix = f".{dataset_id.replace('/', '_')}{TMP_MARK}"
    for leftover in root.glob(f"{prefix}*"):
        pid = leftover.name[len(prefix) :]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(leftover, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _metadata(agent: Agent, config: DatasetConfig, command: str | None) -> dict[str, Any]:
    """The ``toolreach`` entry of the dataset's metadata: what a user needs to know and redo it."""
    options = config.options
    model = options.get("model")
    return {
        "toolreach_version": __version__,
        "agent": agent.label,
        "agent_factory": agent.spec,
        "agent_options": options,
        "model_sha256": file_sha256(Path(model)) if model is not None else None,
        "seed": config.seed,
        "episode_seeds": (
            "episode i's env was reset with SeedSequence(seed, spawn_key=(0x64617461, i))."
            "generate_state(1)[0], stored as its metadata's seed"
        ),
        "conditions": list(config.conditions),
        "speed_levels": config.speed_levels,
        "max_episode_steps": config.max_episode_steps,
        "env_id": DATASET_ENV_ID,
        "env_kwargs": dict(config.env_kwargs),
        "observation": "the 35-value vector observation (toolreach_env.observation.VECTOR_OBS_LAYOUT)",
        "command": command,
    }


def _description(agent: Agent, config: DatasetConfig) -> str:
    return (
        f"{config.episodes} episodes of {config.max_episode_steps} steps of the ToolReach agent"
        f" {agent.label!r} on the training distribution (conditions {', '.join(config.conditions)};"
        f" speeds uniform in 0..{config.speed_levels - 1} px/step), vector observations."
    )


def _write(
    minari: Any, staging: Path, dataset_id: str, agent: Agent, config: DatasetConfig, bar: ProgressBar
) -> tuple[Any, list[dict[str, Any]]]:
    """Collect and write the dataset under ``staging``; its Minari dataset and the episodes' metadata."""
    import warnings

    dataset = None
    metadata: list[dict[str, Any]] = []
    with _minari_root(staging), warnings.catch_warnings():
        # author, e-mail, permalink and eval_env are optional; Minari warns for each one left out
        warnings.filterwarnings("ignore", message=r"`\w+` is set to None", category=UserWarning)
        for batch in collect(agent, config, bar):
            buffers = [episode.buffer() for episode in batch]
            if dataset is None:
                dataset = minari.create_dataset_from_buffers(
                    dataset_id,
                    buffers,
                    env=env_spec(config),
                    algorithm_name=agent.label,
                    description=_description(agent, config),
                    requirements=[f"toolreach=={__version__}"],
                )
            else:
                dataset.update_dataset_from_buffer(buffers)
            metadata += [episode.metadata() for episode in batch]
    return dataset, metadata


def _publish(staging: Path, root: Path, dataset_id: str, force: bool) -> Path:
    """Move the built dataset from ``staging`` to ``root / dataset_id`` (an old one replaced with ``force``)."""
    final = root / dataset_id
    namespace = final.parent
    namespace.mkdir(parents=True, exist_ok=True)
    marker = namespace / _NAMESPACE_FILE
    if not marker.exists():
        write_json(marker, {"description": "ToolReach datasets written by `toolreach dataset`"})
    old = None
    if final.exists():
        if not force:
            raise RunError(f"dataset {dataset_id!r} appeared in {root} meanwhile: add --force to replace it")
        old = staging / "replaced"
        os.replace(final, old)
    os.replace(staging / dataset_id, final)
    fsync_dir(namespace)
    return final


def make_dataset(
    agent: Agent | str,
    config: DatasetConfig,
    root: str | os.PathLike[str],
    *,
    dataset_id: str | None = None,
    force: bool = False,
    show_progress: bool = True,
    command: str | None = None,
) -> DatasetResult:
    """Collect ``config.episodes`` episodes of ``agent`` and write them as a Minari dataset.

    Args:
        agent: the agent (a name, ``"module:factory"`` or an Agent).
        config: the episodes.
        root: the Minari datasets root (as ``MINARI_DATASETS_PATH``); the dataset is the
            folder ``root / dataset_id``.
        dataset_id: ``NAMESPACE/NAME-vVERSION``; default :func:`default_dataset_id`.
        force: replace an existing dataset of that id (only once the new one is complete).
        show_progress: report progress on stderr.
        command: the command line that made it, stored in the metadata.

    Raises:
        RunError: minari is not installed, a bad id or option, a missing model, an existing
            dataset without ``force``.
        RunInterrupted: SIGINT or SIGTERM; nothing is written.
    """
    minari = _import_minari()
    resolved = load_agent(agent)
    dataset_id = dataset_id or default_dataset_id(resolved.label)
    _check_dataset_id(dataset_id)
    check_option_names(resolved, config.options, flag="--agent-option")
    check_agent(RunConfig(resolved, agent_options=config.agent_options, workers=1, progress=False))
    _check_env(config)
    root = Path(root)
    if (root / dataset_id).exists() and not force:
        raise RunError(
            f"dataset {dataset_id!r} already exists in {root}: add --force to replace it, or choose another --name"
        )
    root.mkdir(parents=True, exist_ok=True)
    _remove_stale_staging(root, dataset_id)
    staging = _staging(root, dataset_id)
    total = config.episodes * config.max_episode_steps
    try:
        with raise_on_signals(lambda signum: RunInterrupted(f"stopped by signal {signum}")):
            with progress(total, desc=f"dataset {dataset_id}", enabled=show_progress) as bar:
                dataset, episodes = _write(minari, staging, dataset_id, resolved, config, bar)
            dataset.storage.update_episode_metadata(episodes)
            dataset.storage.update_metadata({"toolreach": _metadata(resolved, config, command)})
            with shield_signals():  # a replaced dataset is never half moved
                path = _publish(staging, root, dataset_id, force)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    successes = sum(bool(episode["success"]) for episode in episodes)
    return DatasetResult(dataset_id, root, path, config.episodes, total, successes)


# ---------------------------------------------------------------- the command


def add_command(commands: Any) -> None:
    """Register ``toolreach dataset`` on the ``toolreach`` subparsers."""
    parser = commands.add_parser(
        "dataset",
        help="write a Minari dataset of an agent's episodes on the training distribution",
        description=(
            "Collect --episodes episodes of an agent as the RL baselines train (vector observations;"
            " each episode's condition and speed drawn as training draws them) and write them as a"
            " Minari dataset OUT/NAMESPACE/NAME-vN (load it with MINARI_DATASETS_PATH=OUT and"
            " minari.load_dataset(ID); dataset.recover_environment() rebuilds its env)."
        ),
    )
    parser.add_argument("--agent", required=True, help=agent_help())
    parser.add_argument("--episodes", type=positive_int, required=True, help="episodes to collect")
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="the Minari datasets root (what MINARI_DATASETS_PATH names); the dataset is OUT/ID",
    )
    parser.add_argument("--name", help="the dataset's id NAMESPACE/NAME-vN (default: toolreach/AGENT-v0)")
    parser.add_argument(
        "--max-episode-steps",
        type=positive_int,
        default=MAX_EPISODE_STEPS,
        help=f"env steps per episode (default {MAX_EPISODE_STEPS}, the protocol's and training's)",
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="base seed of the episodes' seeds (default 0)"
    )
    parser.add_argument(
        "--conditions",
        nargs="+",
        metavar="COND",
        help=f"conditions episodes draw from (default: {' '.join(DEFAULT_CONDITIONS)})",
    )
    parser.add_argument(
        "--batch-size",
        type=positive_int,
        default=DEFAULT_BATCH,
        help=f"episodes collected (and written) together, at most (default {DEFAULT_BATCH})",
    )
    parser.add_argument("--model", type=Path, help=MODEL_HELP)
    add_key_values(
        parser, "--agent-option", "extra keyword option for the agent factory (JSON value), repeatable"
    )
    add_key_values(
        parser, "--env", "extra ToolReachEnv argument (JSON value), repeatable", keys=env_argument_names()
    )
    parser.add_argument("--force", action="store_true", help="replace an existing dataset of that id")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.set_defaults(handler=_dataset)


def _command(args: argparse.Namespace, config: DatasetConfig) -> str:
    """The command line that makes the dataset again, every choice explicit."""
    words = ["toolreach", "dataset", "--agent", args.agent, "--episodes", str(config.episodes)]
    words += ["--out", str(args.out), "--name", args.name or default_dataset_id(load_agent(args.agent).label)]
    words += ["--max-episode-steps", str(config.max_episode_steps), "--seed", str(config.seed)]
    words += ["--conditions", *config.conditions]
    for flag, pairs in (("--agent-option", args.agent_option), ("--env", args.env)):
        for key, value in pairs:
            words += [flag, f"{key}={json.dumps(value)}"]
    if args.model is not None:
        words += ["--model", str(args.model)]
    return shlex.join(words)


def _dataset(args: argparse.Namespace) -> int:
    options = dict(args.agent_option)
    if args.model is not None:
        options["model"] = str(args.model)
    config = DatasetConfig(
        args.episodes,
        args.max_episode_steps,
        args.seed,
        tuple(args.conditions or ()),
        env_kwargs=dict(args.env),
        agent_options=tuple(options.items()),
        batch_size=args.batch_size,
    )
    try:
        result = make_dataset(
            args.agent,
            config,
            args.out,
            dataset_id=args.name,
            force=args.force,
            show_progress=not args.no_progress,
            command=_command(args, config),
        )
    except RunInterrupted:
        print("toolreach: dataset interrupted; nothing was written", file=sys.stderr)
        return 130
    print(
        f"wrote {result.dataset_id}: {result.episodes} episodes, {result.steps} steps"
        f" ({result.successes} meet the benchmark's success rule) in {result.path}/"
    )
    print(f"load it with MINARI_DATASETS_PATH={result.root} and minari.load_dataset({result.dataset_id!r})")
    return 0
