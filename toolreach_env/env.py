"""ToolReach: pick up a tool with a 4-link arm and reach a moving ball with the tool's tip."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from toolreach_env.conditions import CONDITIONS, DEFAULT_GEOMETRY, MAX_SPEED, SUCCESS_DISTANCE, moving
from toolreach_env.config import EnvConfig
from toolreach_env.layout import MIN_TOOL_START_RADIUS, StartState, sample_start
from toolreach_env.physics import DEFAULT_FRAME_SKIP, STEP_DT, Scene, SceneConfig, scene_from_start
from toolreach_env.wrappers import VECTOR_OBS_SIZE, vector_observation

REWARD_MODES = ("dense", "sparse")
OBS_MODES = ("dict", "vector")
RESET_OPTION_KEYS = (
    "tool_pos",
    "tool_angle",
    "tool_direction",
    "tool_speed",
    "ball_pos",
    "ball_direction",
    "ball_speed",
    "start_angles",
)


def drawing_state(
    state: Sequence[float] | np.ndarray, ball_radius: float, grasped: bool, step: int
) -> dict[str, np.ndarray]:
    """What :meth:`ToolReachEnv.scene_state` returns, from a scene's 26-float ``state``."""
    return {
        "joints": np.vstack([np.zeros((1, 2)), np.array(state[8:16]).reshape(4, 2)]),
        "tool": np.array(state[16:20]).reshape(2, 2),
        "ball": np.array(state[22:24]),
        "ball_radius": np.array(ball_radius),
        "grasped": np.array(grasped),
        "step": np.array(step),
    }


def grip_angle(tool_dx: float, tool_dy: float, last_link_angle: float) -> float:
    """The tool's direction (origin to tip, ``tool_dx``, ``tool_dy`` px) relative to the last link's (rad), degrees in [-180, 180)."""
    pi, two_pi = math.pi, 2.0 * math.pi
    return math.degrees((math.atan2(tool_dy, tool_dx) - last_link_angle + pi) % two_pi - pi)


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool | np.bool_)


def _check_speed(name: str, value: Any, allow_none: bool = True) -> float | None:
    if value is None and allow_none:
        return None
    try:
        v = float("nan") if _is_bool(value) else float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (0.0 <= v <= MAX_SPEED):
        accepted = f"a float in [0, {MAX_SPEED:g}] px/step" + (" or None" if allow_none else "")
        raise ValueError(f"{name}={value!r} is invalid: expected {accepted}")
    return v


def _check_positive(name: str, value: Any) -> float:
    try:
        v = float("nan") if _is_bool(value) else float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (v > 0.0 and math.isfinite(v)):
        raise ValueError(f"{name}={value!r} is invalid: expected a finite float > 0")
    return v


def _check_non_negative(name: str, value: Any) -> float:
    try:
        v = float("nan") if _is_bool(value) else float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name}={value!r} is invalid: expected a finite float >= 0")
    return v


def _check_vector(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "iuf":  # strings, bools, ragged lists
            raise TypeError(raw.dtype)
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} is invalid: expected finite numbers of shape {shape}") from None
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} is invalid: expected finite values of shape {shape}")
    return arr


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name}={value!r} is invalid: expected one of {', '.join(choices)}")
    return value


class ToolReachEnv(gym.Env):
    """
    ## Description
    A planar 4-link arm, velocity-controlled at every joint, must first touch the *origin* of
    a tool (a 150 px stick) with its hand; the tool then sticks to the hand and the arm must
    bring the tool's far *tip* onto a ball and keep it there. Tool and ball may move at
    constant speed and bounce off the walls of a 1300 x 1300 px arena whose centre is the arm's
    base; the arm (500 px) plus the tool (150 px) reaches exactly the half-width, so moving
    objects spend part of each episode out of reach. This is the task of Priorelli & Stoianov,
    "Deep hybrid models: infer and plan in a dynamic world", simulated with pymunk.

    ## Action Space
    `Box(-1, 1, (4,), float32)`: the relative angular velocity of each joint as a fraction of
    `max_joint_speed` (default 0.05 rad per step). Values outside [-1, 1] are clipped; NaN, inf
    or a wrong shape raise `ValueError`.

    | Num | Action                                   | Min | Max | Unit                      |
    |-----|------------------------------------------|-----|-----|---------------------------|
    | 0   | angular velocity of joint 1 (shoulder)   | -1  | 1   | x max_joint_speed rad/step |
    | 1   | angular velocity of joint 2 (elbow)      | -1  | 1   | x max_joint_speed rad/step |
    | 2   | angular velocity of joint 3 (wrist)      | -1  | 1   | x max_joint_speed rad/step |
    | 3   | angular velocity of joint 4 (hand)       | -1  | 1   | x max_joint_speed rad/step |

    ## Observation Space
    `obs_mode="dict"` (default): a `Dict` of float32 `Box`es. Positions in px with the origin at
    the arm base, x right, y up; velocities per env step.

    | Key              | Shape  | Meaning                                                     | Bounds         |
    |------------------|--------|-------------------------------------------------------------|----------------|
    | joint_angles     | (4,)   | relative joint angles (joint 1 vs the x axis), rad, wrapped | [-pi, pi]      |
    | joint_velocities | (4,)   | relative joint angular velocities, rad/step                 | [-1, 1]        |
    | link_positions   | (4, 2) | end of each link; row 3 is the hand, px                     | +-arena        |
    | tool             | (2, 2) | tool origin (row 0) and tip (row 1), px                     | +-arena        |
    | tool_velocity    | (2,)   | velocity of the tool origin, px/step                        | +-2 x 20 + 100 |
    | ball             | (2,)   | ball centre, px                                             | +-arena        |
    | ball_velocity    | (2,)   | px/step                                                     | +-2 x 20       |
    | touch            | (1,)   | 1 once the tool is grasped, else 0                          | [0, 1]         |

    Gaussian sensor noise is optional: `vision_noise_std` (px) on link positions, tool and ball,
    `proprio_noise_std` (rad) on joint angles, drawn from `self.np_random`; `info` always holds
    the true values. `obs_mode="vector"`: one float32 vector of 35 values in [-1, 1] for RL
    (see `toolreach_env.wrappers.vector_observation`).

    ## Rewards
    `reward_mode="dense"` (default): before the grasp `-d(hand, origin) / D`, after it
    `1 - d(tip, ball) / D`, with D the arena half-width (650 px), clipped to [-2, 2].
    `reward_mode="sparse"`: 1 on steps where the task is done (grasped and
    d(tip, ball) < 100 px), else 0. `info` holds `hand_to_origin` and `tip_to_ball`.

    ## Starting State
    Joint angles `start_angles` (default -40, 0, 0, 0 degrees; `"random"`: uniform in
    [-180, 180) degrees each). A moving object starts uniformly in the arena (its whole extent
    inside); a static one (speed 0) where the task is possible: a tool's origin uniformly in the annulus 100 px to 0.9 x arm length around
    the base, a static ball uniformly in the disc of radius 0.9 x (arm + tool). Neither starts
    within 60 px of the hand. Tool angle and directions of motion are uniform. A moving
    object's speed is `tool_speed` / `ball_speed`, or uniform in [0, 8] px/step at each reset
    when that is None. `reset(options=...)` fixes any of `tool_pos`, `tool_angle`,
    `tool_direction`, `tool_speed`, `ball_pos`, `ball_direction`, `ball_speed`, `start_angles`
    (degrees) for one episode.

    ## Episode End
    Termination: never (a tracking task). Truncation: after 3000 steps through the
    `TimeLimit` of the registered ids.

    ## Info
    `grasped` (bool), `grasp_step` (env step of the grasp, -1 before), `hand_to_origin`,
    `tip_to_ball` (px), `success_now` (bool: grasped and `tip_to_ball` < 100 px),
    `is_success` (the same value under the name stable-baselines3, rl-zoo and HER read),
    `tool_speed`, `ball_speed` (px/step),
    `grip_angle` (degrees in [-180, 180): the tool's direction, origin to tip, relative to the
    last link's; fixed from the grasp on, so its value once `grasped` is the grip; |angle| >
    90 is a reversed grip, the tool pointing back past the hand).

    ## Arguments
    ```python
    import gymnasium as gym
    import toolreach_env
    env = gym.make("toolreach/ToolReachMovingBall-v0", ball_speed=4.0, render_mode="rgb_array")
    ```

    | Parameter          | Type                  | Default            | Description                                          |
    |--------------------|-----------------------|--------------------|------------------------------------------------------|
    | `condition`        | str                   | `"moving_both"`    | `static`, `moving_tool`, `moving_ball`, `moving_both` |
    | `tool_speed`       | float or None         | None               | px/step in [0, 20]; None: uniform in [0, 8] per reset |
    | `ball_speed`       | float or None         | None               | as `tool_speed`                                      |
    | `tool_length`      | float                 | 150                | px                                                   |
    | `link_lengths`     | 4 floats              | (100,140,180,80)   | px; their sum over 111.1 (see Starting State)        |
    | `start_angles`     | 4 floats or "random"  | (-40, 0, 0, 0)     | relative joint angles at reset, degrees              |
    | `grasp_radius`     | float                 | 15                 | px: hand-origin distance that grasps the tool        |
    | `max_joint_speed`  | float                 | 0.05               | rad/step at action 1                                 |
    | `arena_size`       | float                 | 1300               | px, side of the square arena, >= 2 x (arm + tool)    |
    | `frame_skip`       | int                   | 5                  | pymunk substeps per env step (see `physics`)          |
    | `vision_noise_std` | float                 | 0                  | px                                                   |
    | `proprio_noise_std`| float                 | 0                  | rad                                                  |
    | `reward_mode`      | str                   | `"dense"`          | `dense` or `sparse`                                  |
    | `obs_mode`         | str                   | `"dict"`           | `dict` or `vector`                                   |
    | `render_mode`      | str or None           | None               | `rgb_array` or `human`                               |
    | `joint_limits`     | 4 (lo, hi) or None    | None               | relative joint limits, degrees                       |
    | `render_size`      | int                   | 650                | side of the rendered image, px                       |

    ## Version History
    * v0: initial version (pymunk 7, Gymnasium 1.x). Package 0.2.0 adds `info["is_success"]`
      (episodes unchanged). Any change that alters episodes bumps the version (CHANGELOG.md).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": round(1.0 / STEP_DT)}

    def __init__(
        self,
        condition: str = "moving_both",
        *,
        tool_speed: float | None = None,
        ball_speed: float | None = None,
        tool_length: float = DEFAULT_GEOMETRY.tool_length,
        link_lengths: tuple[float, ...] = DEFAULT_GEOMETRY.link_lengths,
        start_angles: tuple[float, ...] | str = DEFAULT_GEOMETRY.start_angles,
        grasp_radius: float = DEFAULT_GEOMETRY.grasp_radius,
        max_joint_speed: float = DEFAULT_GEOMETRY.max_joint_speed,
        arena_size: float = DEFAULT_GEOMETRY.arena_size,
        frame_skip: int = DEFAULT_FRAME_SKIP,
        vision_noise_std: float = 0.0,
        proprio_noise_std: float = 0.0,
        reward_mode: str = "dense",
        obs_mode: str = "dict",
        render_mode: str | None = None,
        joint_limits: tuple[tuple[float, float], ...] | None = None,
        render_size: int = 650,
    ) -> None:
        self._condition = _check_choice("condition", condition, CONDITIONS)
        self._tool_moving, self._ball_moving = moving(condition)
        self._tool_speed = _check_speed("tool_speed", tool_speed)
        self._ball_speed = _check_speed("ball_speed", ball_speed)
        if not self._tool_moving and self._tool_speed not in (None, 0.0):
            raise ValueError(
                f"tool_speed={tool_speed!r} is invalid: condition={condition!r} keeps the tool static (expected None or 0)"
            )
        if not self._ball_moving and self._ball_speed not in (None, 0.0):
            raise ValueError(
                f"ball_speed={ball_speed!r} is invalid: condition={condition!r} keeps the ball static (expected None or 0)"
            )
        self._tool_length = _check_positive("tool_length", tool_length)
        try:
            links = _check_vector("link_lengths", link_lengths, (4,))
        except ValueError:
            links = np.full(4, np.nan)
        if not np.all(links > 0):
            raise ValueError(f"link_lengths={link_lengths!r} is invalid: expected 4 finite floats > 0 (px)")
        if 0.9 * links.sum() <= MIN_TOOL_START_RADIUS:
            raise ValueError(
                f"link_lengths={link_lengths!r} is invalid: the arm ({links.sum():g} px) must be longer than"
                f" {MIN_TOOL_START_RADIUS / 0.9:.1f} px: a static tool starts {MIN_TOOL_START_RADIUS:g} px to"
                " 0.9 x arm length from the base"
            )
        self._link_lengths = links
        if isinstance(start_angles, str):
            if start_angles != "random":
                raise ValueError(
                    f"start_angles={start_angles!r} is invalid: expected 4 floats (degrees) or 'random'"
                )
            self._start_angles: np.ndarray | None = None
        else:
            self._start_angles = np.deg2rad(_check_vector("start_angles", start_angles, (4,)))
        self._grasp_radius = _check_positive("grasp_radius", grasp_radius)
        self._max_joint_speed = _check_positive("max_joint_speed", max_joint_speed)
        if self._max_joint_speed > 0.5:
            raise ValueError(
                f"max_joint_speed={max_joint_speed!r} is invalid: expected a float in (0, 0.5] rad/step"
            )
        self._arena_size = _check_positive("arena_size", arena_size)
        reach = links.sum() + self._tool_length
        # The base is the arena's centre: the walls are half the side away, so the stretched
        # arm with the tool stays inside only if the half-width is at least the reach.
        if self._arena_size < 2.0 * reach or self._arena_size > 100_000:
            raise ValueError(
                f"arena_size={arena_size!r} is invalid: expected a float in [{2.0 * reach:g}, 100000] px"
                f" (at least twice the reach of arm and tool, {reach:g} px, as the arm's base is the arena's centre)"
            )
        if (
            _is_bool(frame_skip)
            or not isinstance(frame_skip, (int, np.integer))
            or not 1 <= frame_skip <= 100
        ):
            raise ValueError(f"frame_skip={frame_skip!r} is invalid: expected an int in [1, 100]")
        self._frame_skip = int(frame_skip)
        self._vision_noise = _check_non_negative("vision_noise_std", vision_noise_std)
        self._proprio_noise = _check_non_negative("proprio_noise_std", proprio_noise_std)
        self._reward_mode = _check_choice("reward_mode", reward_mode, REWARD_MODES)
        self._obs_mode = _check_choice("obs_mode", obs_mode, OBS_MODES)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is invalid: expected None, 'rgb_array' or 'human'")
        self.render_mode = render_mode
        limits = None
        if joint_limits is not None:
            lim = np.deg2rad(_check_vector("joint_limits", joint_limits, (4, 2)))
            if np.any(lim[:, 0] >= lim[:, 1]):
                raise ValueError(
                    f"joint_limits={joint_limits!r} is invalid: expected (lo, hi) pairs with lo < hi"
                )
            limits = tuple((float(lo), float(hi)) for lo, hi in lim)
        if (
            _is_bool(render_size)
            or not isinstance(render_size, (int, np.integer))
            or not 64 <= render_size <= 4096
        ):
            raise ValueError(f"render_size={render_size!r} is invalid: expected an int in [64, 4096]")
        self._render_size = int(render_size)

        self._scene_config = SceneConfig(
            link_lengths=tuple(float(x) for x in links),
            tool_length=self._tool_length,
            arena_size=self._arena_size,
            grasp_radius=self._grasp_radius,
            frame_skip=self._frame_skip,
            joint_limits=limits,
        )
        self._half = self._arena_size / 2.0
        self._config = EnvConfig(
            condition=self._condition,
            tool_speed=self._tool_speed,
            ball_speed=self._ball_speed,
            link_lengths=self._scene_config.link_lengths,
            tool_length=self._tool_length,
            arena_size=self._arena_size,
            start_angles=start_angles
            if isinstance(start_angles, str)
            else tuple(float(a) for a in np.asarray(start_angles, dtype=float)),
            grasp_radius=self._grasp_radius,
            max_joint_speed=self._max_joint_speed,
            frame_skip=self._frame_skip,
            vision_noise_std=self._vision_noise,
            proprio_noise_std=self._proprio_noise,
            reward_mode=self._reward_mode,
            obs_mode=self._obs_mode,
            joint_limits=None
            if joint_limits is None
            else tuple((float(lo), float(hi)) for lo, hi in np.asarray(joint_limits, dtype=float)),
            render_size=self._render_size,
        )

        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        if self._obs_mode == "dict":
            self.observation_space = self._dict_space()
        else:
            self.observation_space = spaces.Box(-1.0, 1.0, (VECTOR_OBS_SIZE,), np.float32)

        self._scene: Scene | None = None
        self._step_count = 0
        self._grasp_step = -1
        self._renderer = None

    # ------------------------------------------------------------------ spaces
    def _dict_space(self) -> spaces.Dict:
        lim = self._half + 10.0 * max(self._vision_noise, 1.0) + self._tool_length
        vmax = 2.0 * MAX_SPEED + 8.0 * self._max_joint_speed * (self._link_lengths.sum() + self._tool_length)
        wmax = max(1.0, 10.0 * self._max_joint_speed)
        f = np.float32

        def box(low: float, high: float, shape: tuple[int, ...]) -> spaces.Box:
            return spaces.Box(low, high, shape, f)

        return spaces.Dict(
            {
                "joint_angles": box(
                    -math.pi - 10 * max(self._proprio_noise, 0.1),
                    math.pi + 10 * max(self._proprio_noise, 0.1),
                    (4,),
                ),
                "joint_velocities": box(-wmax, wmax, (4,)),
                "link_positions": box(-lim, lim, (4, 2)),
                "tool": box(-lim, lim, (2, 2)),
                "tool_velocity": box(-vmax, vmax, (2,)),
                "ball": box(-lim, lim, (2,)),
                "ball_velocity": box(-2 * MAX_SPEED, 2 * MAX_SPEED, (2,)),
                "touch": box(0.0, 1.0, (1,)),
            }
        )

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        start = self.start_state(options or {})
        self._scene = scene_from_start(self._scene_config, start)
        self._start = start
        self._step_count = 0
        self._grasp_step = -1
        obs, info = self._observe()
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        if self._scene is None:
            raise RuntimeError("call reset() before step()")
        a = self._check_action(action)
        speed = self._max_joint_speed
        self._scene.set_joint_velocities([v * speed for v in a])
        self._scene.step()
        self._step_count += 1
        if self._scene.grasped and self._grasp_step < 0:
            self._grasp_step = self._step_count
        obs, info = self._observe()
        reward = self._get_rew(info)
        if self.render_mode == "human":
            self.render()
        # truncation is the TimeLimit wrapper's job
        return obs, reward, False, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._scene is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            from toolreach_env.rendering import Renderer

            self._renderer = Renderer(
                self._arena_size, self._render_size, self.render_mode, self.metadata["render_fps"]
            )
        return self._renderer.render(self.scene_state())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ helpers
    @property
    def config(self) -> EnvConfig:
        """The env's validated settings (read-only)."""
        return self._config

    @property
    def condition(self) -> str:
        return self._condition

    @property
    def max_joint_speed(self) -> float:
        return self._max_joint_speed

    @property
    def step_count(self) -> int:
        return self._step_count

    def scene_state(self) -> dict[str, np.ndarray]:
        """True (noise-free) positions for drawing: joints (5, 2) from the base, tool, ball."""
        s = self._scene
        assert s is not None
        return drawing_state(s.state, self._scene_config.ball_radius, s.grasped, self._step_count)

    def _check_action(self, action: Any) -> list[float]:
        try:
            a = action if type(action) is np.ndarray else np.asarray(action, dtype=np.float64)
            if a.dtype.kind not in "fiu":
                raise TypeError(a.dtype)
        except (TypeError, ValueError) as err:
            raise ValueError(f"action={action!r} is invalid: expected 4 finite floats in [-1, 1]") from err
        if a.shape != (4,):
            raise ValueError(f"action has shape {a.shape}: expected shape (4,) of finite floats in [-1, 1]")
        values = a.tolist()
        if not all(map(math.isfinite, values)):
            raise ValueError(
                f"action={values} is invalid: expected finite floats in [-1, 1] (got NaN or inf)"
            )
        return [min(1.0, max(-1.0, v)) for v in values]  # out-of-range values are clipped

    def start_state(self, options: Mapping[str, Any]) -> StartState:
        """The start of the next episode: drawn from ``np_random`` by the placement rules, ``options`` fixing any part.

        What ``reset(options=options)`` plays (the batched env draws its sub-envs' starts with
        it); ``options`` as ``reset``'s (see Starting State). Raises ``ValueError`` on an
        unknown key or a value outside the arena or the condition.
        """
        unknown = set(options) - set(RESET_OPTION_KEYS)
        if unknown:
            raise ValueError(
                f"options has unknown keys {sorted(unknown)}: accepted keys are {', '.join(RESET_OPTION_KEYS)}"
            )
        for obj, obj_moves in (("tool", self._tool_moving), ("ball", self._ball_moving)):
            key = f"{obj}_speed"
            if key in options:
                v = _check_speed(f"options[{key!r}]", options[key], allow_none=False)
                if not obj_moves and v != 0.0:
                    raise ValueError(
                        f"options[{key!r}]={options[key]!r} is invalid: condition={self._condition!r} keeps the {obj} static (expected 0)"
                    )
        if "start_angles" in options:
            angles = np.deg2rad(_check_vector("options['start_angles']", options["start_angles"], (4,)))
        elif self._start_angles is None:
            angles = self.np_random.uniform(-math.pi, math.pi, size=4)
        else:
            angles = self._start_angles
        start = sample_start(
            self.np_random,
            condition=self._condition,
            start_angles=angles,
            link_lengths=self._link_lengths,
            tool_length=self._tool_length,
            ball_radius=self._scene_config.ball_radius,
            arena_size=self._arena_size,
            tool_speed=options.get("tool_speed", self._tool_speed),
            ball_speed=options.get("ball_speed", self._ball_speed),
        )
        fields = {}
        half = self._half
        if "tool_pos" in options:
            pos = _check_vector("options['tool_pos']", options["tool_pos"], (2,))
            if np.any(np.abs(pos) > half):
                raise ValueError(
                    f"options['tool_pos']={options['tool_pos']!r} is invalid: expected a point inside the arena, |x|, |y| <= {half:g} px"
                )
            fields["tool_pos"] = pos
        for key in ("tool_angle", "tool_direction", "ball_direction"):
            if key in options:
                fields[key] = float(_check_vector(f"options[{key!r}]", options[key], ()))
        if "ball_pos" in options:
            pos = _check_vector("options['ball_pos']", options["ball_pos"], (2,))
            r = self._scene_config.ball_radius
            if np.any(np.abs(pos) > half - r):
                raise ValueError(
                    f"options['ball_pos']={options['ball_pos']!r} is invalid: expected a point with |x|, |y| <= {half - r:g} px"
                )
            fields["ball_pos"] = pos
        if "tool_pos" in fields or "tool_angle" in fields:
            pos = fields.get("tool_pos", start.tool_pos)
            ang = fields.get("tool_angle", start.tool_angle)
            tip = pos + self._tool_length * np.array([math.cos(ang), math.sin(ang)])
            if np.any(np.abs(tip) > half):
                raise ValueError(
                    f"options tool_pos/tool_angle put the tool tip at {tip.round(1).tolist()}, outside the arena (|x|, |y| <= {half:g} px)"
                )
        return StartState(**{**start.__dict__, **fields})

    def _observe(self) -> tuple[Any, dict[str, Any]]:
        s = self._scene
        assert s is not None
        st = s.state  # layout: see Scene._read
        pi, two_pi = math.pi, 2.0 * math.pi
        a0, a1, a2, a3 = st[0:4]
        w0, w1, w2, w3 = st[4:8]
        grasped = s.grasped
        flat = [
            (a0 + pi) % two_pi - pi,
            (a1 - a0 + pi) % two_pi - pi,
            (a2 - a1 + pi) % two_pi - pi,
            (a3 - a2 + pi) % two_pi - pi,
            w0,
            w1 - w0,
            w2 - w1,
            w3 - w2,
            *st[8:26],
            1.0 if grasped else 0.0,
        ]  # joint angles, joint velocities, links, tool, tool vel, ball, ball vel, touch
        hand_to_origin = math.hypot(st[14] - st[16], st[15] - st[17])
        tip_to_ball = math.hypot(st[18] - st[22], st[19] - st[23])
        success = bool(grasped and tip_to_ball < SUCCESS_DISTANCE)
        info = {
            "grasped": grasped,
            "grasp_step": self._grasp_step,
            "hand_to_origin": hand_to_origin,
            "tip_to_ball": tip_to_ball,
            "success_now": success,
            # the key SB3's Monitor/EvalCallback, rl-zoo and HER read
            "is_success": success,
            "tool_speed": self._start.tool_speed,
            "ball_speed": self._start.ball_speed,
            "grip_angle": grip_angle(st[18] - st[16], st[19] - st[17], a3),
        }
        if self._vision_noise > 0.0 or self._proprio_noise > 0.0:
            arr = np.array(flat)
            rng = self.np_random
            if self._proprio_noise > 0.0:
                arr[0:4] += rng.normal(0.0, self._proprio_noise, size=4)
            if self._vision_noise > 0.0:
                arr[8:20] += rng.normal(0.0, self._vision_noise, size=12)  # links and tool
                arr[22:24] += rng.normal(0.0, self._vision_noise, size=2)  # ball
            buf = arr.astype(np.float32)
        else:
            buf = np.array(flat, dtype=np.float32)
        obs = {
            "joint_angles": buf[0:4],
            "joint_velocities": buf[4:8],
            "link_positions": buf[8:16].reshape(4, 2),
            "tool": buf[16:20].reshape(2, 2),
            "tool_velocity": buf[20:22],
            "ball": buf[22:24],
            "ball_velocity": buf[24:26],
            "touch": buf[26:27],
        }
        if self._obs_mode == "vector":
            return vector_observation(obs, self._half, self._max_joint_speed), info
        return obs, info

    def _get_rew(self, info: dict[str, Any]) -> float:
        if self._reward_mode == "sparse":
            return 1.0 if info["success_now"] else 0.0
        if info["grasped"]:
            r = 1.0 - info["tip_to_ball"] / self._half
        else:
            r = -info["hand_to_origin"] / self._half
        return float(min(2.0, max(-2.0, r)))
