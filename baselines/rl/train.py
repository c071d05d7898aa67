"""Training an RL baseline into a run directory, and resuming it: the experiment object.

As rl-baselines3-zoo's ``ExperimentManager`` (``setup_experiment``, ``learn``,
``save_trained_model``), an :class:`Experiment` holds what one run is (algorithm,
hyperparameter section of :mod:`baselines.rl.hyperparams`, run directory, budget, seed,
options) and does it in three steps: :meth:`~Experiment.setup` builds the algorithm on
``VecNormalize(VecMonitor(...))`` of the mixed-condition training env
(:func:`baselines.rl.envs.training_vec_env`: batched in one process by default, or
subprocess workers), or resumes the newest complete saved state; :meth:`~Experiment.learn`
trains to the step budget with the callbacks of :mod:`baselines.rl.callbacks`;
:meth:`~Experiment.save` publishes the final model and the state (:mod:`baselines.rl.saving`).
:meth:`~Experiment.run` does the three holding the directory's lock; :func:`train` is that
call. A run directory holds::

    train.lock                           the pid of the one process training here (the lock
                                         is the directory's own flock)
    config.yaml                          algorithm, seed, hyperparameters, system info
    model.zip                            the final model (a copy of the newest checkpoint)
    model.vecnormalize.pkl               its VecNormalize statistics
    checkpoints/model_<N>_steps.zip      checkpoints, each with model_vecnormalize_<N>_steps.pkl
                                         (and, for SAC, model_replay_buffer_<N>_steps.pkl, the
                                         newest checkpoint's only); the newest few are kept
    curve.jsonl                          training episodes: env steps, mean return
    eval.jsonl                           one line per evaluation: env steps, success per condition
    tb/session_<k>/                      TensorBoard event files (SB3's logger, one per session)
    train_state.json                     num_timesteps, the sha256 of the saved model and
                                         statistics and of each checkpoint's files, wall time
                                         and throughput of each session

Safety. The lock is taken before anything in the directory is read, so two trainings never
share one. Every file is written atomically (:mod:`toolreach_env.benchmark.files`), a model
before its statistics, and ``train_state.json`` last, naming the sha256 of the model and
statistics it describes: a final model counts only if its files have those digests, a
checkpoint only if its statistics (written after it) exist and its files have the digests
recorded for it when it was saved. ``resume=True`` continues from the newest intact state
(the final model or a checkpoint; a newer file of another run, or damaged, is skipped with
one line saying why), checks that the loaded model is of the run's algorithm and at the
step count its name gives (else it refuses in one line), or starts over when a run was
stopped before its first checkpoint; model, optimiser, step count and normalisation
statistics (and SAC's replay buffer, when saved) are restored, the envs start fresh
episodes. Every state is saved at a rollout start (the last update done, the step count
that of the transitions stored), and the final model is a copy of the newest checkpoint,
so an off-policy run always resumes a state together with its replay buffer, and never
from one without it (it refuses instead). An interruption (Ctrl-C, SIGTERM) takes effect
at the next rollout start and saves a checkpoint of that state first. Everything a
resume reads is in the run directory: a copy of it, elsewhere, resumes as well.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines.rl.algos import algo_class
from baselines.rl.envs import ENV_ID, training_vec_env
from baselines.rl.hyperparams import (
    TRAINING_DEFAULTS,
    HyperparameterError,
    algo_kwargs,
    check_non_negative_int,
    check_positive_int,
    impl_of,
    normalize_kwargs,
)
from baselines.rl.policy import replay_buffer_path, stats_path
from baselines.rl.saving import (
    CHECKPOINT_DIR,
    MODEL_FILE,
    STATE_FILE,
    final_model_intact,
    latest_checkpoint,
    newest_state,
    publish_final,
    read_state,
    save_checkpoint,
    save_model,
    write_state,
)
from toolreach_env.benchmark.files import (
    DirectoryLocked,
    directory_lock,
    remove_stale_temporaries,
    shield_signals,
    write_atomic,
)

__all__ = [
    "OutDirError",
    "CHECKPOINT_DIR",
    "CONFIG_FILE",
    "CURVE_FILE",
    "EVAL_FILE",
    "LOCK_FILE",
    "MODEL_FILE",
    "STATE_FILE",
    "Experiment",
    "Session",
    "TrainResult",
    "TrainingInterrupted",
    "build_model",
    "latest_checkpoint",
    "save_model",
    "train",
    "training_lock",
]

CONFIG_FILE = "config.yaml"
CURVE_FILE = "curve.jsonl"
EVAL_FILE = "eval.jsonl"
LOCK_FILE = "train.lock"
TB_DIR = "tb"
TB_LOG_NAME = "session"
_RESUME_KEYS = ("algo", "env", "seed", "hyperparams")
# may change between sessions (save_replay_buffer false: an explicit refill of an empty buffer)
_FREE_ON_RESUME = ("n_timesteps", "vec_env", "save_replay_buffer")


class TrainingInterrupted(RuntimeError):
    """Training stopped by Ctrl-C or SIGTERM; its state was saved first (the message says where)."""


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` leaves.

    Attributes:
        out_dir: the run directory.
        model_path: the final model (statistics at :func:`~baselines.rl.policy.stats_path`).
        num_timesteps: env steps trained in total (whole rollouts, so >= the budget).
        session_steps: env steps trained in this call.
        wall_time: seconds spent in this call.
        steps_per_second: ``session_steps / wall_time`` (including evaluations).
    """

    out_dir: Path
    model_path: Path
    num_timesteps: int
    session_steps: int
    wall_time: float
    steps_per_second: float


class OutDirError(HyperparameterError):
    """A run directory training cannot use (another run's, locked, damaged, not a directory).

    ``str()`` words it for the Python API (``out_dir='...'``, ``resume=True``);
    :meth:`worded` for a caller with other names for them (the command: ``--out``, ``--resume``).

    Attributes:
        out: the run directory.
        template: the message with ``{where}`` (the directory as the caller names it),
            ``{option}`` (the argument naming a directory) and ``{resume}`` (how to resume).
    """

    def __init__(self, out: Path, template: str) -> None:
        self.out, self.template = out, template
        super().__init__(self.worded(f"out_dir={str(out)!r}", "out_dir", "resume=True"))

    def worded(self, where: str, option: str, resume: str) -> str:
        """The message with the caller's names for the directory, its argument and resuming."""
        return self.template.format(where=where, option=option, resume=resume)


def _literal(text: str) -> str:
    """``text`` inside an :class:`OutDirError` template (its braces kept as they are)."""
    return text.replace("{", "{{").replace("}", "}}")


@contextlib.contextmanager
def training_lock(out: Path) -> Iterator[None]:
    """Hold the lock of run directory ``out`` for the block; another holder is a clear error.

    The lock is the directory's own (:func:`~toolreach_env.benchmark.files.directory_lock`);
    ``train.lock`` only names its holder (``pid N``) for the message the next one gets.
    Holding it, the temporary files of killed writers in ``out`` and its checkpoints are
    removed.
    """
    with contextlib.ExitStack() as held:
        try:
            held.enter_context(directory_lock(out))
        except DirectoryLocked:
            raise OutDirError(
                out,
                "{where} is being trained by " + _literal(_lock_holder(out)) + "; wait for it to finish"
                " or choose another {option}",
            ) from None
        # what killed writers left (a torn model save can be tens of MB): no live writer now
        remove_stale_temporaries(out)
        if (out / CHECKPOINT_DIR).is_dir():
            remove_stale_temporaries(out / CHECKPOINT_DIR)
        write_atomic(out / LOCK_FILE, f"pid {os.getpid()}")
        yield


def _lock_holder(out: Path) -> str:
    try:
        return (out / LOCK_FILE).read_text().strip() or "another process"
    except OSError:
        return "another process"


def build_model(
    algo: str,
    hyperparams: Mapping[str, Any],
    seed: int = 0,
    *,
    verbose: int = 0,
    tensorboard_log: str | None = None,
) -> Any:
    """A fresh model of ``algo`` on a new ``VecNormalize(VecMonitor(...))`` of the training env.

    The caller owns the env (``model.get_env().close()``); :meth:`Experiment.setup` uses this.

    Raises:
        HyperparameterError: SB3 rejected a value (the env is closed then).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    kwargs = algo_kwargs(hyperparams)
    venv = VecNormalize(training_vec_env(hyperparams), **normalize_kwargs(hyperparams))
    cls = algo_class(algo, impl_of(hyperparams))
    try:
        return cls(
            env=venv, seed=seed, device="cpu", verbose=verbose, tensorboard_log=tensorboard_log, **kwargs
        )
    except (AssertionError, TypeError, ValueError) as exc:
        venv.close()
        raise HyperparameterError(
            f"{cls.__module__.split('.')[0]} {cls.__name__} rejected the hyperparameters: {exc}"
        ) from exc


def _restore_replay_buffer(model: Any, start: Path, saved: bool) -> None:
    """Load the replay buffer saved beside ``start`` into an off-policy ``model`` (``saved``: the run saves it).

    :meth:`Experiment.starting_state` chose ``start`` for having its buffer. A run that does
    not save its buffer (``save_replay_buffer: false``, chosen in its config) refills an
    empty one for ``learning_starts`` steps before its updates resume.
    """
    if not hasattr(model, "load_replay_buffer"):
        return
    if saved:
        model.load_replay_buffer(replay_buffer_path(start))
    else:
        model.learning_starts = int(model.num_timesteps) + int(model.learning_starts)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _system_info() -> dict[str, str]:
    import pymunk
    from stable_baselines3.common.utils import get_system_info

    info = {**get_system_info(print_info=False)[0], "pymunk": pymunk.version}
    return {key: str(value) for key, value in info.items()}


def _read_yaml(path: Path) -> Any:
    import yaml

    return yaml.safe_load(path.read_text()) or {}


def _write_yaml(path: Path, data: Mapping[str, Any]) -> None:
    import yaml

    write_atomic(path, yaml.safe_dump(dict(data), sort_keys=False))


def _truncate_jsonl(path: Path, max_steps: int) -> None:
    """Drop lines logged after ``max_steps`` (a resumed run redoes them)."""
    if not path.exists():
        return
    kept = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line)["steps"] <= max_steps:
                kept.append(line)
        except (json.JSONDecodeError, KeyError, TypeError):
            continue
    write_atomic(path, "".join(line + "\n" for line in kept))


def _stored_config(out: Path) -> Mapping[str, Any]:
    """``out``'s ``config.yaml``, once it is known to be one this version can resume."""
    config_path = out / CONFIG_FILE
    if not config_path.is_file():
        raise OutDirError(out, "{resume}: {where} holds no training run (no " + CONFIG_FILE + ")")
    try:
        stored = _read_yaml(config_path)
    except Exception as exc:  # noqa: BLE001 - a damaged file of any kind
        raise OutDirError(
            out,
            "{resume}: "
            + _literal(
                f"{config_path} is damaged ({type(exc).__name__}); restore it from the run's command line"
            )
            + " or train into another {option}",
        ) from None
    if not isinstance(stored, Mapping):
        raise HyperparameterError(f"resume: {config_path} is damaged (not a mapping)")
    if "hyperparams" not in stored:
        raise OutDirError(
            out,
            "{resume}: {where} was written by an older version of the RL baselines (its "
            + CONFIG_FILE
            + " has 'train' and 'ppo' sections) and cannot be resumed; its model still evaluates,"
            " or train a new run",
        )
    return stored


def _comparable(config: Mapping[str, Any]) -> Any:
    """What must not change between sessions: the :data:`_RESUME_KEYS` without :data:`_FREE_ON_RESUME`.

    A training key at its :data:`~baselines.rl.hyperparams.TRAINING_DEFAULTS` value counts as
    absent (a run from before the key existed trained with that value).
    """
    subset = {k: config.get(k) for k in _RESUME_KEYS}
    subset["hyperparams"] = {
        k: v
        for k, v in dict(subset["hyperparams"] or {}).items()
        if k not in _FREE_ON_RESUME and not (k in TRAINING_DEFAULTS and v == TRAINING_DEFAULTS[k])
    }
    return json.loads(json.dumps(subset))


def _flat(config: Any, prefix: str = "") -> dict[str, Any]:
    """A nested mapping as ``{"hyperparams.learning_rate": value, ...}`` (an empty one kept as a value)."""
    if not isinstance(config, Mapping) or not config:
        return {prefix: config}
    flat: dict[str, Any] = {}
    for key, value in config.items():
        flat.update(_flat(value, f"{prefix}.{key}" if prefix else str(key)))
    return flat


def _differences(stored: Any, now: Any) -> str:
    """The keys whose values differ, as ``key: stored there, new now`` (``-`` for an absent one)."""
    before, after = _flat(stored), _flat(now)
    keys = sorted(k for k in before.keys() | after.keys() if before.get(k, "-") != after.get(k, "-"))
    return "; ".join(
        f"{k}: {json.dumps(before.get(k, '-'))} there, {json.dumps(after.get(k, '-'))} now" for k in keys
    )


def _check_resumable(out: Path, record: Mapping[str, Any]) -> None:
    stored, now = _comparable(_stored_config(out)), _comparable(record)
    if stored != now:
        raise OutDirError(
            out,
            "{resume}: {where} was trained with another config or seed ("
            + _literal(_differences(stored, now))
            + "); resume with the same ones or choose another {option}",
        )


@dataclass(frozen=True)
class Session:
    """One :meth:`Experiment.learn` call: where it ended, what it trained, whether it was interrupted.

    Attributes:
        num_timesteps: the model's env steps in total at the end.
        steps: env steps trained in this session.
        wall_time: seconds of the session (callbacks and evaluations included).
        finished: local time of its end, ``YYYY-mm-ddTHH:MM:SS``.
        interrupted: stopped by Ctrl-C or SIGTERM before the budget.
    """

    num_timesteps: int
    steps: int
    wall_time: float
    finished: str
    interrupted: bool

    def state(self, budget: int) -> dict[str, Any]:
        """Its entry in ``train_state.json`` (and its ``sessions`` list)."""
        return {
            "num_timesteps": self.num_timesteps,
            "budget": budget,
            "session_steps": self.steps,
            "session_wall_time_s": round(self.wall_time, 2),
            "session_steps_per_s": round(self.steps / self.wall_time, 1) if self.wall_time > 0 else None,
            "finished": self.finished,
        }


@dataclass(frozen=True)
class Experiment:
    """One training run in ``out_dir``, as rl-baselines3-zoo's ``ExperimentManager``: set up, learn, save.

    :meth:`run` does the three holding the directory's lock (:func:`train` is that call);
    :meth:`setup` builds a new model or resumes the newest complete saved state,
    :meth:`learn` trains to the budget, :meth:`save` publishes the final model and the state.

    Attributes:
        algo: a key of :data:`~baselines.rl.algos.ALGOS`.
        hyperparams: a section from :func:`~baselines.rl.hyperparams.read_hyperparameters`.
        out_dir: the run directory.
        timesteps: total env-step budget (> 0); training stops at the first whole rollout at
            or past it.
        seed: seed of the algorithm and of the training envs (>= 0).
        resume: continue from the newest complete state in ``out_dir``.
        progress: a progress bar on a TTY, else plain periodic lines (through ``log``).
        verbose: SB3 verbosity (0 silent, 1 rollout tables).
        log: where progress lines go (None: stderr).

    Raises:
        HyperparameterError: non-positive ``timesteps`` or a negative ``seed`` (on creation).
    """

    algo: str
    hyperparams: Mapping[str, Any]
    out_dir: Path
    timesteps: int
    seed: int = 0
    resume: bool = False
    progress: bool = False
    verbose: int = 0
    log: Callable[[str], None] | None = None

    def __post_init__(self) -> None:
        check_positive_int("timesteps", self.timesteps)
        check_non_negative_int("seed", self.seed)

    @property
    def record(self) -> dict[str, Any]:
        """What identifies the run in ``config.yaml`` (a resume must match it but for :data:`_FREE_ON_RESUME`)."""
        return {
            "algo": self.algo,
            "env": ENV_ID,
            "seed": self.seed,
            "hyperparams": {**self.hyperparams, "n_timesteps": self.timesteps},
        }

    def run(self) -> TrainResult:
        """Set up (or resume), learn and save in ``out_dir`` (created), holding its lock.

        A directory this call created and left without results is removed again.

        Raises:
            HyperparameterError: ``out_dir`` is not a directory, holds another run (without
                ``resume``) or a different configuration, or SB3 rejected a value;
                nothing is written then.
            OutDirError: another process trains in ``out_dir``.
            TrainingInterrupted: Ctrl-C or SIGTERM; a checkpoint of the current state was saved.
        """
        out = self.out_dir
        if out.exists() and not out.is_dir():
            raise OutDirError(out, "{where} exists and is not a directory")
        created = not out.exists()
        out.mkdir(parents=True, exist_ok=True)
        try:
            with training_lock(out):
                return self._run_locked()
        finally:
            if created and {p.name for p in out.iterdir()} <= {LOCK_FILE}:
                shutil.rmtree(out, ignore_errors=True)  # refused before writing: leave nothing behind

    def _run_locked(self) -> TrainResult:
        start = self.starting_state()
        final = final_model_intact(self.out_dir) if self.resume else None
        if final is not None and final >= self.timesteps:
            return TrainResult(self.out_dir, self.out_dir / MODEL_FILE, final, 0, 0.0, float("nan"))
        if start is not None and start[0] >= self.timesteps:
            return self._already_trained(*start)
        model = self.setup(start)
        try:
            session = self.learn(model)
            self.save(model, session)
        finally:
            model.get_env().close()
        out, wall = self.out_dir, session.wall_time
        rate = session.steps / wall if wall > 0 else float("nan")
        return TrainResult(out, out / MODEL_FILE, session.num_timesteps, session.steps, wall, rate)

    def starting_state(self) -> tuple[int, Path] | None:
        """``(env steps, path)`` of the saved state to continue (None: a new model), once ``out_dir`` passed the checks.

        Without ``resume`` the directory must hold nothing but the lock note; with it, the
        newest complete state of :func:`~baselines.rl.saving.latest_checkpoint`, after the
        stored configuration was compared with :attr:`record` (a run stopped before writing
        its config has nothing to compare with: it starts over). An off-policy run that saves
        its replay buffer continues only from a state whose buffer is saved beside it: the
        newest such state (a line says so if a newer one without its buffer is passed over).

        Raises:
            HyperparameterError: files without ``resume``, or another configuration.
            OutDirError: an off-policy run whose saved states all lack their replay buffer.
        """
        out = self.out_dir
        if not self.resume:
            if any(p.name != LOCK_FILE for p in out.iterdir()):
                raise OutDirError(
                    out,
                    "{where} already holds files (a training run?); pass {resume} to continue it,"
                    " or choose another {option}",
                )
            return None
        checkpoint, skipped = newest_state(out)
        if checkpoint is not None or (out / CONFIG_FILE).is_file():
            _check_resumable(out, self.record)
        if checkpoint is None or not self._keeps_buffer:
            self._say_skipped(skipped, checkpoint)
            return checkpoint
        return self._buffered_state(checkpoint)

    def _buffered_state(self, checkpoint: tuple[int, Path]) -> tuple[int, Path] | None:
        """The newest intact state saved with its replay buffer (``checkpoint``: the newest intact one)."""
        out = self.out_dir
        buffered, skipped = newest_state(out, replay_buffer=True)
        if buffered is None and checkpoint[0] < self.timesteps:
            raise OutDirError(
                out,
                "{resume}: "
                + _literal(
                    f"{self.algo.upper()} continues only with its replay buffer, and no saved state of"
                    f" {out} has one ({checkpoint[1].name} at {checkpoint[0]} env steps is the newest)"
                )
                + "; set save_replay_buffer to false to continue with an empty buffer (refilled for"
                " learning_starts steps), or train a new run into another {option}",
            )
        self._say_skipped(skipped, buffered)
        if buffered is not None and buffered[0] < checkpoint[0]:
            (self.log or _stderr)(
                f"resume: {checkpoint[1].name} at {checkpoint[0]} env steps has no replay buffer;"
                f" continuing from {buffered[1].name} at {buffered[0]}, the newest state saved with it"
            )
        return buffered

    def _say_skipped(self, skipped: list[str], start: tuple[int, Path] | None) -> None:
        """One line per saved file newer than ``start`` that is not an intact state of this run."""
        then = (
            "starting over" if start is None else f"continuing from {start[1].name} at {start[0]} env steps"
        )
        for why in skipped:
            (self.log or _stderr)(f"resume: skipped {why}; {then}")

    @property
    def _keeps_buffer(self) -> bool:
        """The algorithm has a replay buffer and the run saves it with every state."""
        return bool(self.hyperparams["save_replay_buffer"]) and hasattr(self._class, "load_replay_buffer")

    @property
    def _class(self) -> Any:
        """The algorithm's class in the run's implementation (``impl``: stable-baselines3 or sbx)."""
        return algo_class(self.algo, impl_of(self.hyperparams))

    def _already_trained(self, steps: int, path: Path) -> TrainResult:
        """A run at its budget: nothing is trained; a missing or damaged final model is republished from ``path``."""
        out = self.out_dir
        if path != out / MODEL_FILE:
            publish_final(out, path, None, {"num_timesteps": steps, "budget": self.timesteps})
        return TrainResult(out, out / MODEL_FILE, steps, 0, 0.0, float("nan"))

    def setup(self, start: tuple[int, Path] | None) -> Any:
        """The model to train: new, or ``start``'s with its statistics (and replay buffer); the config written.

        ``config.yaml`` is (re)written and ``curve.jsonl`` / ``eval.jsonl`` are cut back to
        ``start``'s step (their later lines are redone). The caller closes the model's env.
        """
        import torch

        torch.set_num_threads(1)
        model = self._new_model() if start is None else self._load(*start)
        try:
            _write_yaml(
                self.out_dir / CONFIG_FILE,
                {**self.record, "system_info": _system_info(), "command": " ".join(sys.argv)},
            )
            for name in (CURVE_FILE, EVAL_FILE):
                _truncate_jsonl(self.out_dir / name, 0 if start is None else start[0])
        except BaseException:
            model.get_env().close()
            raise
        return model

    def _new_model(self) -> Any:
        return build_model(
            self.algo,
            self.hyperparams,
            self.seed,
            verbose=self.verbose,
            tensorboard_log=self._tensorboard_log,
        )

    def _load(self, steps_done: int, path: Path) -> Any:
        """The saved state at ``path`` on a new training env, its statistics still updating.

        Raises:
            OutDirError: ``path`` does not load as this run's algorithm, or its step count is
                not ``steps_done`` (the one its name or ``train_state.json`` gives).
        """
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize.load(str(stats_path(path)), training_vec_env(self.hyperparams))
        venv.training = True
        venv.norm_reward = normalize_kwargs(self.hyperparams).get("norm_reward", True)
        try:
            model = self._class.load(
                path, env=venv, device="cpu", verbose=self.verbose, tensorboard_log=self._tensorboard_log
            )
            self._check_loaded(model, steps_done, path)
        except Exception as exc:
            venv.close()
            if isinstance(exc, OutDirError):
                raise
            raise self._foreign(
                path, f"does not load as a {self.algo.upper()} model ({type(exc).__name__})"
            ) from exc
        _restore_replay_buffer(model, path, self._keeps_buffer)
        model.set_random_seed(self.seed + 7919 * (steps_done // 1000 + 1))  # fresh episodes
        return model

    def _check_loaded(self, model: Any, steps_done: int, path: Path) -> None:
        """Refuse a loaded ``model`` of another algorithm, or whose step count is not ``steps_done``."""
        policies = tuple(self._class.policy_aliases.values())
        if not isinstance(model.policy, policies):
            raise self._foreign(
                path, f"holds a {type(model.policy).__name__}, not a {self.algo.upper()} policy"
            )
        if int(model.num_timesteps) != steps_done:
            raise self._foreign(
                path,
                f"holds a model at {int(model.num_timesteps)} env steps, not the {steps_done} its name gives",
            )

    def _foreign(self, path: Path, why: str) -> OutDirError:
        return OutDirError(
            self.out_dir,
            "{resume}: "
            + _literal(f"{path} {why}: it is not this run's state; move it (and its statistics) out")
            + " and resume again, or train into another {option}",
        )

    @property
    def _tensorboard_log(self) -> str:
        return str(self.out_dir / TB_DIR)

    def learn(self, model: Any) -> Session:
        """Train ``model`` up to the budget with :meth:`callbacks`; Ctrl-C or SIGTERM ends the session early.

        A signal takes effect at the next rollout start (:class:`~baselines.rl.callbacks.StopWhenAsked`:
        the current rollout, its update and an evaluation in progress finish first), so the
        state saved is whole and a resumed run continues it exactly.
        """
        from stable_baselines3.common.callbacks import CallbackList

        from baselines.rl.callbacks import StopRequested, StopWhenAsked

        before = int(model.num_timesteps)
        began = time.perf_counter()
        interrupted = False
        with shield_signals() as caught:
            try:
                if self.timesteps > before:
                    model.learn(
                        total_timesteps=self.timesteps - before,
                        callback=CallbackList([StopWhenAsked(caught), self.callbacks(caught)]),
                        tb_log_name=TB_LOG_NAME,
                        reset_num_timesteps=False,
                        progress_bar=False,
                    )
            except StopRequested:
                interrupted = True
        wall = time.perf_counter() - began
        steps = int(model.num_timesteps)
        return Session(steps, steps - before, wall, time.strftime("%Y-%m-%dT%H:%M:%S"), interrupted)

    def callbacks(self, stop_requests: list[int] | None = None) -> Any:
        """One SB3 ``CallbackList``: learning curve and evaluations at rollout ends, checkpoints at rollout starts, progress.

        ``stop_requests``: where an evaluation stopped by a signal records it (see
        :class:`~baselines.rl.callbacks.ProtocolEvaluation`); None: it raises instead.
        """
        from stable_baselines3.common.callbacks import BaseCallback, CallbackList

        from baselines.rl.callbacks import (
            AtRolloutEnd,
            AtRolloutStart,
            LearningCurve,
            ProgressReport,
            ProtocolEvaluation,
            RotatingCheckpoints,
        )

        hp, out = self.hyperparams, self.out_dir
        callbacks: list[BaseCallback] = [
            AtRolloutEnd(hp.get("curve_freq", 10_000), LearningCurve(out / CURVE_FILE))
        ]
        if hp["eval_freq"]:
            evaluation = ProtocolEvaluation(
                out / EVAL_FILE,
                hp["conditions"],
                hp["env_kwargs"],
                hp["eval_trials"],
                hp["eval_steps"],
                hp["eval_seed"],
                stop_requests,
            )
            callbacks.append(AtRolloutEnd(hp["eval_freq"], evaluation))
        saving = RotatingCheckpoints(
            out / CHECKPOINT_DIR, hp["keep_checkpoints"], self._keeps_buffer, self._record_checkpoint
        )
        callbacks.append(AtRolloutStart(hp["checkpoint_freq"], saving))
        callbacks.append(ProgressReport(self.timesteps, self.progress, self.log))
        return CallbackList(callbacks)

    def _record_checkpoint(self, steps: int) -> None:
        write_state(self.out_dir, {"checkpoint_timesteps": steps, "budget": self.timesteps})

    def save(self, model: Any, session: Session) -> None:
        """Save ``model`` as the checkpoint of its step count, publish it as the final model, then ``train_state.json``.

        ``model.zip`` is always a copy of the newest checkpoint, whose replay buffer (of an
        off-policy run that saves it) is beside it: it evaluates, and the run resumes from
        its checkpoint with the buffer. A second Ctrl-C or SIGTERM waits for the save.

        Raises:
            TrainingInterrupted: ``session`` was interrupted (after its state is saved).
        """
        out, steps = self.out_dir, session.num_timesteps
        state = session.state(self.timesteps)
        sessions = [*read_state(out).get("sessions", []), state]
        with shield_signals():
            path = save_checkpoint(
                model, out / CHECKPOINT_DIR, self.hyperparams["keep_checkpoints"], self._keeps_buffer
            )
            publish_final(out, path, None, {**state, "checkpoint_timesteps": steps, "sessions": sessions})
        if session.interrupted:
            raise TrainingInterrupted(
                f"training interrupted at {steps} of {self.timesteps} env steps; the state is saved"
                f" ({out / MODEL_FILE} and {path.parent}), continue with --resume (same --out {str(out)!r})"
            )


def train(
    algo: str,
    hyperparams: Mapping[str, Any],
    out_dir: str | os.PathLike[str],
    timesteps: int | None = None,
    seed: int = 0,
    *,
    resume: bool = False,
    progress: bool = False,
    verbose: int = 0,
    log: Callable[[str], None] | None = None,
) -> TrainResult:
    """Train ``algo`` into ``out_dir`` up to ``timesteps`` env steps in total: :meth:`Experiment.run`.

    Args:
        algo: a key of :data:`~baselines.rl.algos.ALGOS`.
        hyperparams: a section from :func:`~baselines.rl.hyperparams.read_hyperparameters`.
        out_dir: run directory (created). Without ``resume`` it must not hold a run.
        timesteps: total env-step budget (> 0; default ``hyperparams["n_timesteps"]``);
            training stops at the first whole rollout at or past it.
        seed: seed of the algorithm and of the training envs.
        resume: continue from the newest complete state in ``out_dir`` (same algorithm,
            hyperparameters and seed required; the budget, ``vec_env`` and
            ``save_replay_buffer`` may change); a run stopped before its first checkpoint
            starts over.
        progress: a progress bar on a TTY, else plain periodic lines (through ``log``).
        verbose: SB3 verbosity (0 silent, 1 rollout tables).
        log: where progress lines go (default stderr).

    Raises:
        HyperparameterError: non-positive ``timesteps``, a bad seed or value, a run
            directory that holds another run (without ``resume``) or a different
            configuration; nothing is written then.
        OutDirError: another process trains in ``out_dir``.
        TrainingInterrupted: Ctrl-C or SIGTERM; a checkpoint of the current state was saved.
    """
    budget = hyperparams["n_timesteps"] if timesteps is None else timesteps
    experiment = Experiment(
        algo,
        hyperparams,
        Path(out_dir),
        budget,
        seed,
        resume=resume,
        progress=progress,
        verbose=verbose,
        log=log,
    )
    return experiment.run()
