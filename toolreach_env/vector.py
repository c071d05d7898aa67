"""N ToolReach scenes stepped by one call: a batched, in-process Gymnasium ``VectorEnv``.

All scenes live in one pymunk space (:class:`BatchedScenes`): the tool and the ball collide
only with the walls, and the links have no shapes, so scenes in one space never touch each
other, and one set of walls serves them all. A step is ``frame_skip`` calls of
``space.step`` for the whole batch, one batched read of every body
(``pymunk.batch.get_space_bodies``), and the observations, rewards and infos built for the
batch with NumPy. Each sub-env's episode is the one a single :class:`ToolReachEnv` with the
same seed and options plays: the bodies evolve bit for bit alike (each scene's bodies are
touched only by its own joints and contacts), the start layouts are drawn by the same code
from the same generators (one template ``ToolReachEnv`` per sub-env and condition, never
stepped: its :meth:`~ToolReachEnv.start_state` draws the starts), and observations and
rewards are the same arithmetic on the same numbers (``tests/test_vector_env.py`` checks it).
Everything here uses the public surface of :class:`~toolreach_env.physics.Scene` and
:class:`ToolReachEnv` (``tests/test_vector_env.py`` checks that too).

:class:`ToolReachVectorEnv` is the ``vector_entry_point`` of every registered id, and can
draw each episode's condition from several conditions, in the same way as the RL baselines'
mixed-condition env (a generator per sub-env picks the condition, and seeds each
condition's template once).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NoReturn, SupportsIndex

import gymnasium as gym
import numpy as np
import pymunk
import pymunk.batch
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from toolreach_env.conditions import MAX_EPISODE_STEPS, SUCCESS_DISTANCE, moving
from toolreach_env.config import EnvConfig
from toolreach_env.env import ToolReachEnv, drawing_state, grip_angle, refuse_copy, reward_terms
from toolreach_env.layout import StartState
from toolreach_env.observation import (
    add_sensor_noise,
    flat_observations,
    observation_dict,
    vector_from_flat,
)
from toolreach_env.physics import (
    ANGLES,
    BALL,
    BALL_VELOCITY,
    HAND,
    LINK_ENDS,
    SPINS,
    STATE_SIZE,
    TOOL_ORIGIN,
    TOOL_POINTS,
    TOOL_TIP,
    TOOL_VELOCITY,
    Scene,
    add_walls,
    grasp_check_needed,
    held_tool_scale,
    scene_from_start,
)
from toolreach_env.success import RunningSuccessBatch

__all__ = [
    "BatchedScenes",
    "SingleView",
    "ToolReachVectorEnv",
    "check_zero_fraction",
    "draw_speed_level",
    "scene_from_start",
    "speed_options",
]

_FIELDS = (
    pymunk.batch.BodyFields.BODY_ID
    | pymunk.batch.BodyFields.ANGLE
    | pymunk.batch.BodyFields.POSITION
    | pymunk.batch.BodyFields.VELOCITY
    | pymunk.batch.BodyFields.ANGULAR_VELOCITY
)
# a check for a grasp within a step is never skipped by a rounding difference of the bound
_CHECK_SLACK = 1.0 + 1e-9


def speed_options(condition: str, level: int) -> dict[str, float]:
    """``reset`` options moving ``condition``'s moving objects at ``level`` px/step (a protocol speed level)."""
    tool_moves, ball_moves = moving(condition)
    options = {}
    if tool_moves:
        options["tool_speed"] = float(level)
    if ball_moves:
        options["ball_speed"] = float(level)
    return options


def draw_speed_level(rng: np.random.Generator, levels: int, zero_fraction: float | None = None) -> int:
    """A protocol speed level in ``0 .. levels - 1`` drawn with ``rng``.

    Uniform (one ``rng.integers(levels)``) when ``zero_fraction`` is None; else 0 with
    probability ``zero_fraction`` and uniform in ``1 .. levels - 1`` otherwise (speed 0
    oversampled for training).
    """
    if zero_fraction is None:
        return int(rng.integers(levels))
    if levels == 1 or rng.random() < zero_fraction:
        return 0
    return int(rng.integers(1, levels))


def check_zero_fraction(value: Any, speed_levels: int | None) -> float | None:
    """``value`` as a fraction in [0, 1] (or None); it needs ``speed_levels``: ValueError naming it otherwise."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
        raise ValueError(f"speed_zero_fraction={value!r} is invalid: expected a number in [0, 1] or None")
    if speed_levels is None:
        raise ValueError("speed_zero_fraction needs speed_levels (the protocol's speed levels to draw from)")
    return float(value)


class BatchedScenes:
    """``n`` scenes of one :class:`EnvConfig` in one pymunk space, stepped and read together.

    ``state`` is the ``(n, 26)`` array of every scene's state in the layout of
    :mod:`toolreach_env.physics` (:data:`~toolreach_env.physics.ANGLES` ...), refreshed by
    :meth:`step` and :meth:`refresh`.
    """

    def __init__(self, config: EnvConfig, n: int) -> None:
        if n <= 0:
            raise ValueError(f"num_envs={n!r} is invalid: expected an int > 0")
        self.config = config
        self.n = n
        self.space = pymunk.Space()
        self.space.iterations = config.solver_iterations
        add_walls(self.space, config)
        self.scenes: list[Scene] = []
        self._buffer = pymunk.batch.Buffer()
        self._stride = pymunk.batch.get_body_layout(_FIELDS).float_stride
        self._lengths = np.asarray(config.link_lengths, dtype=float)
        self._rows_stale = True
        self.state = np.zeros((n, STATE_SIZE))
        self.grasped = np.zeros(n, dtype=bool)
        self._set_rates: list[Callable[[float], None]] = []  # 4 per scene
        self._cmd_spin = np.zeros(n)
        self._reach = np.zeros(n)
        self._tool_speed = np.zeros(n)  # px/s
        self._ball_speed = np.zeros(n)  # px/s
        self._clear = np.zeros(n)  # px from the centre: no wall within reach during a step

    # ------------------------------------------------------------------ scenes
    def replace(self, index: int, start: StartState) -> None:
        """Put a fresh scene of ``start`` in slot ``index`` (the old one is removed; slots fill in order)."""
        scene = scene_from_start(self.config, start, self.space)
        if index < len(self.scenes):
            self.scenes[index].detach()
            self.scenes[index] = scene
            self._set_rates[4 * index : 4 * index + 4] = scene.rate_setters
        else:
            assert index == len(self.scenes), "the first scenes fill the slots in order"
            self.scenes.append(scene)
            self._set_rates += scene.rate_setters
        self.grasped[index] = False
        self._cmd_spin[index] = 0.0
        self._reach[index] = scene.reach
        self._tool_speed[index] = scene.tool_nominal_speed
        self._ball_speed[index] = scene.ball_nominal_speed
        self._clear[index] = self.config.arena_size / 2.0 - scene.wall_margin
        self._rows_stale = True

    def refresh(self) -> None:
        """Restore the solver's constraint order and read every body (after :meth:`replace`).

        pymunk's solver visits constraints in the space's order, and a scene's result depends
        on the order of its own joints (they share bodies); removing a scene moves others'
        joints around (chipmunk deletes by swapping in the last one). Re-adding every joint
        scene by scene, each in the order its scene added them, gives every scene the order
        it has alone in a space. (Accumulated impulses stay with the joints.)
        """
        joints = [obj for scene in self.scenes for obj in scene.objects if isinstance(obj, pymunk.Constraint)]
        self.space.remove(*joints)
        self.space.add(*joints)
        self._read()

    def _index_rows(self, ids: np.ndarray) -> None:
        row_of = {int(body_id): row for row, body_id in enumerate(ids)}
        self._rows = np.zeros((self.n, 6), dtype=np.intp)  # per scene: 4 links, tool, ball
        self._tool_in_hand = np.zeros((self.n, 2, 2))
        for i, scene in enumerate(self.scenes):
            ball = row_of[scene.ball_body.id]
            # a grasped tool has left the space: its row is unused (any valid row will do)
            tool = ball if scene.grasped else row_of[scene.tool_body.id]
            self._rows[i] = [*(row_of[b.id] for b in scene.links), tool, ball]
            self._tool_in_hand[i] = scene.tool_in_hand
        self._any_grasped = bool(self.grasped.any())
        self._rows_stale = False

    def _read(self) -> None:
        buf = self._buffer
        buf.clear()
        pymunk.batch.get_space_bodies(self.space, _FIELDS, buf)
        v = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, self._stride)
        if self._rows_stale:
            self._index_rows(np.frombuffer(buf.int_buf(), dtype=np.uintp))
        # The arithmetic of Scene._read, in the same order, on arrays.
        k = self.config.step_dt
        bodies = v[self._rows]  # (n, 6, 6): per body angle, x, y, vx, vy, w
        ang = bodies[:, :5, 0]  # links and (free) tool
        cos, sin = np.cos(ang), np.sin(ang)
        st = self.state
        st[:, ANGLES] = ang[:, :4]
        st[:, SPINS] = bodies[:, :4, 5] * k
        ends = st[:, LINK_ENDS]
        ends[:, 0::2] = bodies[:, :4, 1] + self._lengths * cos[:, :4]
        ends[:, 1::2] = bodies[:, :4, 2] + self._lengths * sin[:, :4]
        # free tool: its body is the origin, its angle points to the tip
        tl = self.config.tool_length
        st[:, TOOL_ORIGIN] = bodies[:, 4, 1:3]
        tip = st[:, TOOL_TIP]
        tip[:, 0] = bodies[:, 4, 1] + tl * cos[:, 4]
        tip[:, 1] = bodies[:, 4, 2] + tl * sin[:, 4]
        st[:, TOOL_VELOCITY] = bodies[:, 4, 3:5] * k
        if self._any_grasped:
            self._read_held_tools(bodies, cos[:, 3], sin[:, 3])
        st[:, BALL] = bodies[:, 5, 1:3]
        st[:, BALL_VELOCITY] = bodies[:, 5, 3:5] * k

    def _read_held_tools(self, bodies: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> None:
        """A held tool rides on the last link: its points and velocity from the link's (Scene._read's arithmetic)."""
        g, k = self.grasped, self.config.step_dt
        x, y, vx, vy, w = (bodies[g, 3, j] for j in range(1, 6))
        c, s = cos[g], sin[g]
        local = self._tool_in_hand[g]
        ox, oy, tx, ty = local[:, 0, 0], local[:, 0, 1], local[:, 1, 0], local[:, 1, 1]
        held = np.stack(
            [x + c * ox - s * oy, y + s * ox + c * oy, x + c * tx - s * ty, y + s * tx + c * ty], 1
        )
        half = 0.5 * self._lengths[-1]
        rx, ry = held[:, 0] - (x + half * c), held[:, 1] - (y + half * s)
        self.state[g, TOOL_POINTS] = held
        self.state[g, TOOL_VELOCITY] = np.stack([(vx - w * ry) * k, (vy + w * rx) * k], 1)

    # ------------------------------------------------------------------ time
    def set_joint_velocities(self, rel_velocity: np.ndarray) -> None:
        """``(n, 4)`` relative joint velocities, rad/step: Scene.set_joint_velocities for the batch."""
        if self.config.joint_limit_radians is not None:  # clamped per scene against its joint angles
            for i, (scene, row, w) in enumerate(
                zip(self.scenes, self.state, rel_velocity.tolist(), strict=True)
            ):
                scene.state = row.tolist()
                scene.set_joint_velocities(w)
                self._cmd_spin[i] = scene.commanded_spin
            return
        absolute = np.cumsum(rel_velocity, axis=1)  # left to right, as the scene's running sum
        if self.config.held_tool_walls and self.grasped.any():
            self._stop_held_tools(absolute)
        self._cmd_spin = np.abs(absolute).sum(axis=1)
        # pymunk's SimpleMotor drives w_b - w_a towards -rate
        rates = (-absolute * (1.0 / self.config.step_dt)).ravel().tolist()
        for set_rate, rate in zip(self._set_rates, rates, strict=True):
            set_rate(rate)

    def _stop_held_tools(self, absolute: np.ndarray) -> None:
        """Scene.set_joint_velocities's wall stop of a held tool (:func:`held_tool_scale`), in place on ``absolute``.

        Only the scenes whose held tool may reach a wall within the step are asked (a test
        1 px looser than the function's own, so it skips none the function would stop).
        """
        st = self.state
        extent = np.hypot(self._tool_in_hand[:, :, 0], self._tool_in_hand[:, :, 1]).max(axis=1)
        travel = np.abs(absolute).sum(axis=1) * (self._lengths.sum() + extent)
        half = self.config.arena_size / 2.0
        near = self.grasped & (_largest(np.abs(st[:, TOOL_POINTS])) + travel >= half - 1.0)
        lengths = self._lengths.tolist()
        for i in np.flatnonzero(near).tolist():
            scene = self.scenes[i]
            scale = held_tool_scale(st[i].tolist(), scene.tool_in_hand, absolute[i].tolist(), lengths, half)
            if scale < 1.0:
                absolute[i] = [w * scale for w in absolute[i].tolist()]

    def step(self) -> None:
        """Advance every scene one env step (``frame_skip`` substeps), grasping on contact."""
        cfg = self.config
        st = self.state
        fs, dt = cfg.frame_skip, cfg.step_dt / cfg.frame_skip
        # Scene.step's test whether a grasp is possible within this step, for the batch
        gap = st[:, HAND] - st[:, TOOL_ORIGIN]
        spin = np.maximum(self._cmd_spin, np.abs(st[:, SPINS]).sum(axis=1))
        possible = ~self.grasped & grasp_check_needed(
            np.hypot(gap[:, 0], gap[:, 1]), spin, self._reach, self._tool_speed, cfg, _CHECK_SLACK
        )
        step = self.space.step
        if possible.any():
            check = [self.scenes[i] for i in np.flatnonzero(possible).tolist()]
            for _ in range(fs):
                step(dt)
                for scene in check:
                    if not scene.grasped and scene.try_grasp():
                        self._rows_stale = True
            self.grasped[:] = [scene.grasped for scene in self.scenes]
        else:
            for _ in range(fs):
                step(dt)
        self._read()
        self._keep_nominal()

    def _keep_nominal(self) -> None:
        """Scene.keep_objects_nominal for the scenes near a wall; read again if one changed."""
        st = self.state
        ball_extent = _largest(np.abs(st[:, BALL]))  # the farthest coordinate from the centre
        tool_extent = _largest(np.abs(st[:, TOOL_POINTS]))
        clear = self._clear
        walls = self.config.held_tool_walls  # False (-v0): a held tool passes through the walls
        held_out = self.grasped & (tool_extent >= self.config.arena_size / 2.0 - 1e-6) & walls
        near = (ball_extent >= clear) | (~self.grasped & (tool_extent >= clear)) | held_out
        if near.any():
            # Of those, only the ones the scene's method would change: a speed off its nominal
            # value (an impact) or a body outside the arena. The test is looser than the
            # method's own (half its tolerance, a margin on the walls), so it skips no change.
            h, k, r = self.config.arena_size / 2.0, self.config.step_dt, self.config.ball_radius
            ball_off = _off_nominal(st[:, BALL_VELOCITY], self._ball_speed, k)
            tool_off = _off_nominal(st[:, TOOL_VELOCITY], self._tool_speed, k)
            ball_out = ball_extent + r >= h - 1e-6
            tool_out = tool_extent >= h - 1e-6
            near &= ball_off | ball_out | (~self.grasped & (tool_off | tool_out)) | held_out
        changed = False
        for i in np.flatnonzero(near).tolist():
            scene = self.scenes[i]
            scene.state = st[i].tolist()
            changed |= scene.keep_objects_nominal()
            if walls and scene.grasped:  # its grip may have slid: the held tool's points are read from it
                self._tool_in_hand[i] = scene.tool_in_hand
        if changed:
            self._read()


def _largest(values: np.ndarray) -> np.ndarray:
    """``(n, m)`` -> ``(n,)`` the largest of each row."""
    largest: np.ndarray = np.maximum.reduce(values, axis=1)
    return largest


def _off_nominal(velocity: np.ndarray, speed: np.ndarray, k: float) -> np.ndarray:
    """Whether a moving body's speed (``velocity`` px/step, nominal ``speed`` px/s) left its value."""
    n = np.hypot(velocity[:, 0], velocity[:, 1]) / k
    off: np.ndarray = (speed > 0.0) & (n > 0.0) & (np.abs(n - speed) > 0.5e-9 * speed)
    return off


def _conditions(conditions: str | Sequence[str] | None, condition: str | None) -> tuple[str, ...]:
    """The batch's conditions from ``conditions`` or (as ``gym.make_vec`` passes it) ``condition``."""
    if conditions is not None and condition is not None:
        raise ValueError(
            f"condition={condition!r} and conditions={conditions!r} are both given: expected one of them"
        )
    chosen = condition if conditions is None else conditions
    if chosen is None:
        return ("moving_both",)
    names = (chosen,) if isinstance(chosen, str) else tuple(chosen)
    if not names:
        raise ValueError("conditions=() is invalid: expected at least one condition")
    return names


def _autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    """``SAME_STEP`` or ``DISABLED``, given as the enum, its value (``"SameStep"``) or its name."""
    for mode in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
        if value is mode or value in (mode.value, mode.name, mode.name.lower()):
            return mode
    raise ValueError(
        f"autoreset_mode={value!r} is invalid: expected AutoresetMode.SAME_STEP or DISABLED"
        " (or 'SameStep', 'SAME_STEP', 'same_step', 'Disabled', 'DISABLED', 'disabled')"
    )


def _positive_int(name: str, value: Any, allow_none: bool = True) -> int | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
        raise ValueError(
            f"{name}={value!r} is invalid: expected an int > 0" + (" or None" if allow_none else "")
        )
    return int(value)


def _hypot(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """math.hypot per element, as the single env computes it (NumPy's hypot can differ in the last bit)."""
    return np.array(list(map(math.hypot, dx.tolist(), dy.tolist())))


class ToolReachVectorEnv(VectorEnv):
    """``num_envs`` ToolReach envs stepped as one batch (vector or dict observations).

    Args:
        num_envs: sub-envs.
        conditions: one condition (every episode of every sub-env), or several: each
            episode then draws its condition uniformly, with a generator of its sub-env.
            Default ``"moving_both"``; ``condition=`` (what ``gym.make_vec`` passes from a
            registered id) is accepted in its place.
        max_episode_steps: truncation after this many steps (default
            :data:`~toolreach_env.conditions.MAX_EPISODE_STEPS`, the registered ids'),
            None for never.
        autoreset_mode: ``SAME_STEP`` (default: a finished sub-env is reset within the step,
            its last observation in ``info["final_obs"]``) or ``DISABLED``, as the
            ``AutoresetMode`` or its value or name (``"SameStep"``, ``"same_step"``).
        speed_levels: if set, an episode reset without options moves its moving objects at
            an integer speed uniform in ``0 .. speed_levels - 1`` px/step (the benchmark
            protocol's levels; 0 starts them within reach), drawn by the condition's
            generator; None (default) leaves the env's own speed draw.
        speed_zero_fraction: with ``speed_levels``, the fraction of episodes at speed 0,
            the others uniform over the other levels (:func:`draw_speed_level`); None
            (default): every level equally likely.
        mix_single: draw the condition through the mixing generator even for one condition
            (as the RL baselines' mixed-condition env always does); default False: a single
            condition's sub-env is seeded directly, as a lone ``ToolReachEnv``.
        **env_kwargs: :class:`ToolReachEnv` arguments (``render_mode`` None at most), the
            same for every sub-env.

    ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list seeds each one);
    ``options`` is one dict for every sub-env or a sequence of one dict per sub-env. The
    ``info`` of ``reset`` and ``step`` holds every key of ``ToolReachEnv``'s info as an array
    (with Gymnasium's ``_key`` masks), plus ``condition``.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __reduce_ex__(self, protocol: SupportsIndex) -> NoReturn:
        """Pickling and copying are refused in one clear error (:func:`~toolreach_env.env.refuse_copy`)."""
        refuse_copy(self)

    def __deepcopy__(self, memo: dict[int, Any]) -> NoReturn:
        refuse_copy(self)

    def __init__(
        self,
        num_envs: int,
        conditions: str | Sequence[str] | None = None,
        *,
        max_episode_steps: int | None = MAX_EPISODE_STEPS,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        speed_levels: int | None = None,
        speed_zero_fraction: float | None = None,
        mix_single: bool = False,
        **env_kwargs: Any,
    ) -> None:
        n = _positive_int("num_envs", num_envs, allow_none=False)
        assert n is not None
        if env_kwargs.pop("render_mode", None) is not None:
            raise ValueError("render_mode is invalid here: the batched env does not render")
        self.conditions = _conditions(conditions, env_kwargs.pop("condition", None))
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.max_episode_steps = _positive_int("max_episode_steps", max_episode_steps)
        self._speed_levels = _positive_int("speed_levels", speed_levels)
        self._zero_fraction = check_zero_fraction(speed_zero_fraction, self._speed_levels)
        self._mix_single = bool(mix_single)
        self.num_envs = n
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        # templates: argument checks, spaces, start layouts and noise generators, never stepped
        self._templates = [
            [ToolReachEnv(condition=c, **env_kwargs) for c in self.conditions] for _ in range(n)
        ]
        first = self._templates[0][0]
        self._config = first.config
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._scenes = BatchedScenes(self._config, n)
        self._active = np.zeros(n, dtype=np.intp)
        self._mix_rng: list[np.random.Generator | None] = [None] * n
        self._seeded = [[False] * len(self.conditions) for _ in range(n)]
        self._starts: list[StartState | None] = [None] * n
        self._steps = np.zeros(n, dtype=np.int64)
        self._grasp_step = np.full(n, -1, dtype=np.int64)
        self._success = RunningSuccessBatch(n)
        self._tool_speed = np.zeros(n)  # px/step, of each episode's start
        self._ball_speed = np.zeros(n)
        self._needs_reset = np.ones(n, dtype=bool)
        self._condition_names = np.array(self.conditions)
        self._started = False

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: Any = None
    ) -> tuple[Any, dict[str, Any]]:
        n = self.num_envs
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed has {len(seeds)} entries: expected one per sub-env ({n})")
        if options is None or isinstance(options, Mapping):
            per_env = [options] * n
        else:
            per_env = list(options)
            if len(per_env) != n:
                raise ValueError(
                    f"options has {len(per_env)} entries: expected a dict or one per sub-env ({n})"
                )
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        for i in range(n):
            self._reset_one(i, seeds[i], per_env[i])
        self._scenes.refresh()
        self._needs_reset[:] = False
        self._started = True
        return self._observe()

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self.autoreset_mode == AutoresetMode.DISABLED and self._needs_reset.any():
            raise RuntimeError(
                f"sub-envs {np.flatnonzero(self._needs_reset).tolist()} ended: reset() before step() (autoreset is disabled)"
            )
        self._scenes.set_joint_velocities(self._check_actions(actions) * self._config.max_joint_speed)
        self._scenes.step()
        self._steps += 1
        newly = self._scenes.grasped & (self._grasp_step < 0)
        self._grasp_step[newly] = self._steps[newly]
        obs, info = self._observe()
        info["is_success"] = self._success.update(info["tip_to_ball"], info["grasped"])
        reward = self._reward(info)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = (
            self._steps >= self.max_episode_steps
            if self.max_episode_steps is not None
            else np.zeros(self.num_envs, dtype=bool)
        )
        done = np.flatnonzero(terminated | truncated)
        if done.size and self.autoreset_mode == AutoresetMode.SAME_STEP:
            obs, info = self._autoreset(done, obs, info)
        elif done.size:
            self._needs_reset[done] = True
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        for templates in self._templates:
            for env in templates:
                env.close()

    @property
    def config(self) -> EnvConfig:
        """The sub-envs' settings: those of the first condition (the others differ only in ``condition``)."""
        return self._config

    def scene(self, index: int) -> Scene:
        """The live scene of sub-env ``index`` (read-only use: its bodies and ``grasped``)."""
        return self._scenes.scenes[index]

    def scene_state(self, index: int) -> dict[str, np.ndarray]:
        """Sub-env ``index``'s :meth:`ToolReachEnv.scene_state`: true positions for drawing."""
        return drawing_state(
            self._scenes.state[index],
            self._config.ball_radius,
            bool(self._scenes.grasped[index]),
            int(self._steps[index]),
        )

    def episode_start(self, index: int) -> StartState:
        """The start state of sub-env ``index``'s current episode."""
        start = self._starts[index]
        if start is None:
            raise RuntimeError("call reset() before episode_start()")
        return start

    @property
    def active_conditions(self) -> list[str]:
        """The condition of each sub-env's current episode."""
        return [self.conditions[j] for j in self._active.tolist()]

    # ------------------------------------------------------------------ helpers
    def _reset_one(self, i: int, seed: int | None, options: Mapping[str, Any] | None) -> None:
        active, sub_seed = self._draw_condition(i, seed)
        env = self._templates[i][active]
        gym.Env.reset(env, seed=sub_seed)  # seeds the template's np_random as ToolReachEnv.reset does
        if self._speed_levels is not None and not options:
            level = draw_speed_level(env.np_random, self._speed_levels, self._zero_fraction)
            options = speed_options(self.conditions[active], level)
        start = env.start_state(options or {})
        self._starts[i] = start
        self._active[i] = active
        self._scenes.replace(i, start)
        self._steps[i] = 0
        self._grasp_step[i] = -1
        self._success.reset(i)
        self._tool_speed[i] = start.tool_speed
        self._ball_speed[i] = start.ball_speed

    def _draw_condition(self, i: int, seed: int | None) -> tuple[int, int | None]:
        """Sub-env ``i``'s condition for its next episode (an index) and the seed of its template."""
        if len(self.conditions) == 1 and not self._mix_single:
            return 0, seed
        # the mixed-condition draw: condition first, then that condition's seed once
        rng = self._mix_rng[i]
        if seed is not None or rng is None:
            rng, _ = seeding.np_random(seed)
            self._mix_rng[i] = rng
            self._seeded[i] = [False] * len(self.conditions)
        active = int(rng.integers(len(self.conditions)))
        sub_seed = None
        if not self._seeded[i][active]:
            sub_seed = int(rng.integers(2**31))
            self._seeded[i][active] = True
        return active, sub_seed

    def _autoreset(self, done: np.ndarray, obs: Any, info: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        """Reset the sub-envs ``done`` within the step; their last observation and info go to ``final_*``."""
        final_obs = np.empty(self.num_envs, dtype=object)
        final_info = np.empty(self.num_envs, dtype=object)
        for i in done.tolist():
            final_obs[i] = _row(obs, i)
            final_info[i] = {key: value[i] for key, value in info.items() if not key.startswith("_")}
        for i in done.tolist():
            self._reset_one(i, None, None)
        self._scenes.refresh()
        obs, info = self._observe()
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[done] = True
        info.update(final_obs=final_obs, _final_obs=mask, final_info=final_info, _final_info=mask.copy())
        return obs, info

    def _check_actions(self, actions: Any) -> np.ndarray:
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"actions={actions!r} is invalid: expected ({self.num_envs}, 4) finite floats"
            ) from err
        if a.shape != (self.num_envs, 4):
            raise ValueError(
                f"actions have shape {a.shape}: expected ({self.num_envs}, 4) finite floats in [-1, 1]"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError("actions are invalid: expected finite floats in [-1, 1] (got NaN or inf)")
        return np.clip(a, -1.0, 1.0)  # out-of-range values are clipped, as in ToolReachEnv

    def _observe(self) -> tuple[Any, dict[str, Any]]:
        """ToolReachEnv's observation and info for the batch (the same values)."""
        flat = flat_observations(self._scenes.state, self._scenes.grasped)
        cfg = self._config
        if cfg.noisy:
            noisy_velocities = cfg.velocity_noise == "finite_difference"
            for i in range(self.num_envs):
                rng = self._templates[i][self._active[i]].np_random
                add_sensor_noise(flat[i], rng, cfg.vision_noise_std, cfg.proprio_noise_std, noisy_velocities)
        buf = flat.astype(np.float32)
        if cfg.obs_mode == "vector":
            obs: Any = vector_from_flat(buf, cfg.half_width, cfg.max_joint_speed)
        else:
            obs = observation_dict(buf)
        info: dict[str, Any] = {}
        every = np.ones(self.num_envs, dtype=bool)
        for key, value in self._info_values().items():
            info[key] = value
            info[f"_{key}"] = every
        return obs, info

    def _info_values(self) -> dict[str, np.ndarray]:
        """ToolReachEnv's info keys (reward terms included) as arrays, plus ``condition``."""
        st, grasped = self._scenes.state, self._scenes.grasped
        hand_gap = st[:, HAND] - st[:, TOOL_ORIGIN]
        tip_gap = st[:, TOOL_TIP] - st[:, BALL]
        tool = st[:, TOOL_TIP] - st[:, TOOL_ORIGIN]
        hand_to_origin = _hypot(hand_gap[:, 0], hand_gap[:, 1])
        tip_to_ball = _hypot(tip_gap[:, 0], tip_gap[:, 1])
        success = grasped & (tip_to_ball < SUCCESS_DISTANCE)
        # math.atan2, as the single env (NumPy's arctan2 can differ in the last bit)
        tool_direction = np.array(list(map(math.atan2, tool[:, 1].tolist(), tool[:, 0].tolist())))
        reach, track = reward_terms(hand_to_origin, tip_to_ball, self._config.half_width)
        return {
            "grasped": grasped.copy(),
            "grasp_step": self._grasp_step.copy(),
            "hand_to_origin": hand_to_origin,
            "tip_to_ball": tip_to_ball,
            "success_now": success,
            "is_success": self._success.value.copy(),  # updated by step()
            "tool_speed": self._tool_speed.copy(),
            "ball_speed": self._ball_speed.copy(),
            "grip_angle": grip_angle(tool_direction, st[:, ANGLES][:, -1]),
            "reward_reach": reach,
            "reward_track": track,
            "reward_success": success.astype(np.float64),
            "condition": self._condition_names[self._active],
        }

    def _reward(self, info: Mapping[str, np.ndarray]) -> np.ndarray:
        if self._config.reward_mode == "sparse":
            success: np.ndarray = info["reward_success"].copy()
            return success
        reward: np.ndarray = np.where(info["grasped"], info["reward_track"], info["reward_reach"])
        np.maximum(reward, -2.0, out=reward)  # np.clip(reward, -2.0, 2.0), cheaper
        np.minimum(reward, 2.0, out=reward)
        return reward


def _row(obs: Any, i: int) -> Any:
    if isinstance(obs, dict):
        return {key: value[i].copy() for key, value in obs.items()}
    return obs[i].copy()


class SingleView(gym.Env):
    """One sub-env of a one-scene :class:`ToolReachVectorEnv` as a ``gym.Env``.

    The env checkers of Gymnasium and stable-baselines3 take a single env; this view runs
    the batched code path (no autoreset: the episode ends like a ``TimeLimit``'s).
    """

    def __init__(self, condition: str = "moving_both", **kwargs: Any) -> None:
        self._vec = ToolReachVectorEnv(1, condition, autoreset_mode=AutoresetMode.DISABLED, **kwargs)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self._vec.reset(seed=seed, options=options)
        return _row(obs, 0), _info_row(info, 0)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self._vec.step(np.asarray(action)[None])
        return _row(obs, 0), float(reward[0]), bool(terminated[0]), bool(truncated[0]), _info_row(info, 0)

    def close(self) -> None:
        self._vec.close()


def _info_row(info: Mapping[str, Any], i: int) -> dict[str, Any]:
    return {key: value[i].item() for key, value in info.items() if not key.startswith(("_", "final_"))}
