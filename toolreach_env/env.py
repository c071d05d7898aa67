"""ToolReach: pick up a tool with a 4-link arm and reach a moving ball with the tool's tip."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NoReturn, SupportsIndex

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from toolreach_env.conditions import DEFAULT_GEOMETRY, SUCCESS_DISTANCE
from toolreach_env.config import DEFAULT_FRAME_SKIP, STEP_DT, EnvConfig, check_speed, check_vector
from toolreach_env.layout import StartState, sample_start
from toolreach_env.observation import (
    add_sensor_noise,
    dict_observation,
    flat_observation,
    observation_space,
    vector_of_values,
)
from toolreach_env.physics import (
    ANGLES,
    BALL,
    HAND,
    LINK_ENDS,
    TOOL_POINTS,
    Scene,
    scene_from_start,
)
from toolreach_env.planar import wrap_angle
from toolreach_env.success import RunningSuccess

__all__ = ["RESET_OPTION_KEYS", "ToolReachEnv", "drawing_state", "grip_angle", "refuse_copy", "reward_terms"]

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
        "joints": np.vstack([np.zeros((1, 2)), np.array(state[LINK_ENDS]).reshape(4, 2)]),
        "tool": np.array(state[TOOL_POINTS]).reshape(2, 2),
        "ball": np.array(state[BALL]),
        "ball_radius": np.array(ball_radius),
        "grasped": np.array(grasped),
        "step": np.array(step),
    }


_HAND_TO_BALL = slice(HAND.start, BALL.stop)
"""Hand, tool origin, tool tip, tool velocity, ball: adjacent in the state's layout, read in one slice."""
_LAST_LINK_ANGLE = ANGLES.stop - 1
_DEGREES_PER_RADIAN = math.degrees(1.0)  # x * this is math.degrees(x), bit for bit, on floats and arrays


def grip_angle(tool_direction: Any, last_link_angle: Any) -> Any:
    """The tool's direction relative to the last link's, degrees in [-180, 180) (floats or arrays).

    ``tool_direction`` is ``math.atan2`` of the tool (origin to tip), ``last_link_angle`` the
    last link's absolute angle, both rad.
    """
    return wrap_angle(tool_direction - last_link_angle) * _DEGREES_PER_RADIAN


def reward_terms(hand_to_origin: Any, tip_to_ball: Any, half_width: float) -> tuple[Any, Any]:
    """The dense reward's terms (floats or arrays): ``reward_reach`` before the grasp, ``reward_track`` after it."""
    return -hand_to_origin / half_width, 1.0 - tip_to_ball / half_width


def refuse_copy(env: object) -> NoReturn:
    """Raise the TypeError of a pickle or copy of ``env``: its pymunk space is C state.

    A copy would share that space or lose the solver's cached impulses, so it would not go on
    as the original does; a new env of the same arguments reset with the same seed and
    options replays an episode exactly.
    """
    name = type(env).__name__
    raise TypeError(
        f"a {name} cannot be pickled or copied (its pymunk space is C state): make a new {name} with"
        " the same arguments (gym.make(env.spec) for an env of gym.make) and reset it with the same seed and options"
    )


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
    the true values. The velocities stay exact unless `velocity_noise="finite_difference"`:
    then each gets independent noise of sqrt(2) x its reading's std (tool and ball
    `vision_noise_std`, joints `proprio_noise_std`), the error of a one-step difference of two
    noised readings, drawn after each observation's position noise. `obs_mode="vector"`: one
    float32 vector of 35 values in [-1, 1] for RL (see
    `toolreach_env.observation.vector_observation`).

    ## Rewards
    The reward has three terms, each in `info` every step (as Reacher's `reward_dist` and
    `reward_ctrl`), whichever the reward mode:
    - `reward_reach` = `-d(hand, origin) / D`, the approach to the tool;
    - `reward_track` = `1 - d(tip, ball) / D`, the tracking of the ball with the tool's tip;
    - `reward_success` = 1 on steps where the task is done (grasped and d(tip, ball) < 100 px),
      else 0;

    with D the arena half-width (650 px). `reward_mode="dense"` (default): `reward_reach`
    before the grasp, `reward_track` after it, clipped to [-2, 2]. `reward_mode="sparse"`:
    `reward_success`.

    ## Starting State
    Joint angles `start_angles` (default -40, 0, 0, 0 degrees; `"random"`: uniform in
    [-180, 180) degrees each). A moving object starts uniformly in the arena (its whole extent
    inside); a static one (speed 0) where the task is possible: a tool's origin uniformly in the annulus 100 px to 0.9 x arm length around
    the base, a static ball uniformly in the disc of radius 0.9 x (arm + tool). Neither starts
    within 60 px of the hand. `start_layout="arena"` starts every object, static or moving,
    uniformly in the arena (the paper's trials): a static object may then be out of reach.
    Tool angle and directions of motion are uniform. A moving object's speed is `tool_speed` / `ball_speed`, or uniform in [0, 8] px/step at each reset
    when that is None; every speed (given, drawn or in `reset` options) is multiplied by
    `speed_scale` (default 1). `reset(options=...)` fixes any of `tool_pos`, `tool_angle`,
    `tool_direction`, `tool_speed`, `ball_pos`, `ball_direction`, `ball_speed`, `start_angles`
    (degrees) for one episode.

    ## Episode End
    Termination: never (a tracking task). Truncation: after 3000 steps
    (`toolreach_env.MAX_EPISODE_STEPS`) through the `TimeLimit` of the registered ids.

    ## Info
    `grasped` (bool), `grasp_step` (env step of the grasp, -1 before), `hand_to_origin`,
    `tip_to_ball` (px), `success_now` (bool, this step: grasped and `tip_to_ball` < 100 px),
    `is_success` (bool, the episode so far, by the benchmark's rule: grasped, and `tip_to_ball`
    averaged over the last 300 steps, or all steps if fewer, < 100 px; False at reset; so its
    value at the last step, where stable-baselines3's `Monitor` and `EvalCallback` and rl-zoo3
    read it, is the benchmark's success of the episode; `toolreach_env.success`),
    `tool_speed`, `ball_speed` (px/step),
    `grip_angle` (degrees in [-180, 180): the tool's direction, origin to tip, relative to the
    last link's; fixed from the grasp on, so its value once `grasped` is the grip; |angle| >
    90 is a reversed grip, the tool pointing back past the hand), and the reward's terms
    `reward_reach`, `reward_track`, `reward_success` (see Rewards).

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
    | `grasp_radius`     | float                 | 15                 | px in (0, 60]: hand-origin distance that grasps the tool |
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
    | `velocity_noise`   | str                   | `"exact"`          | `exact` or `finite_difference` (see Observation Space) |
    | `start_layout`     | str                   | `"reachable"`      | `reachable` or `arena` (see Starting State)          |
    | `speed_scale`      | float                 | 1                  | in (0, 1]: px/step per unit of speed; 1/6: px/s of the authors' code |
    | `held_tool_walls`  | bool                  | False              | the walls stop a held tool (True in the -v1 ids)     |

    The settings, validated, are `env.config` (a frozen `toolreach_env.config.EnvConfig`).
    The batched form of every id is `gym.make_vec(id, num_envs=n,
    vectorization_mode="vector_entry_point")` (`toolreach_env.vector.ToolReachVectorEnv`).

    ## Version History
    * v0: initial version (pymunk 7, Gymnasium 1.x). Package 0.2.0 adds `info["is_success"]`
      (episodes unchanged). Package 0.3.0: `info` gains the reward's terms `reward_reach`,
      `reward_track` and `reward_success`, and `info["is_success"]` becomes the episode's
      success by the benchmark's rule (the per-step value stays `success_now`; episodes
      unchanged). Any change that alters episodes bumps the version (CHANGELOG.md). A held
      tool passes through the walls, as the arm does (`held_tool_walls=False`, the default).
    * v1: the walls stop a held tool (`held_tool_walls=True`); otherwise as v0, which stays
      registered and reproducible.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": round(1.0 / STEP_DT)}

    def __reduce_ex__(self, protocol: SupportsIndex) -> NoReturn:
        """Pickling and copying are refused in one clear error (see :func:`refuse_copy`)."""
        refuse_copy(self)

    def __deepcopy__(self, memo: dict[int, Any]) -> NoReturn:
        refuse_copy(self)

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
        velocity_noise: str = "exact",
        start_layout: str = "reachable",
        speed_scale: float = 1.0,
        held_tool_walls: bool = False,
    ) -> None:
        self._config = EnvConfig(
            condition=condition,
            tool_speed=tool_speed,
            ball_speed=ball_speed,
            tool_length=tool_length,
            link_lengths=link_lengths,
            start_angles=start_angles,
            grasp_radius=grasp_radius,
            max_joint_speed=max_joint_speed,
            arena_size=arena_size,
            frame_skip=frame_skip,
            vision_noise_std=vision_noise_std,
            proprio_noise_std=proprio_noise_std,
            reward_mode=reward_mode,
            obs_mode=obs_mode,
            joint_limits=joint_limits,
            render_size=render_size,
            velocity_noise=velocity_noise,
            start_layout=start_layout,
            speed_scale=speed_scale,
            held_tool_walls=held_tool_walls,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is invalid: expected None, 'rgb_array' or 'human'")
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = observation_space(self._config)
        self._bind_settings()
        self._scene: Scene | None = None
        self._start: StartState | None = None
        self._step_count = 0
        self._grasp_step = -1
        self._success = RunningSuccess()
        self._renderer: Any = None

    def _bind_settings(self) -> None:
        """The settings read every step, kept as plain attributes."""
        cfg = self._config
        self._half = cfg.half_width
        self._max_joint_speed = cfg.max_joint_speed
        self._dense = cfg.reward_mode == "dense"
        self._vector = cfg.obs_mode == "vector"
        self._noisy = cfg.noisy
        self._noisy_velocities = cfg.velocity_noise == "finite_difference"

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        start = self.start_state(options or {})
        self._scene = scene_from_start(self._config, start)
        self._start = start
        self._step_count = 0
        self._grasp_step = -1
        self._success.reset()
        obs, _, info = self._outcome()
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        scene = self._scene
        if scene is None:
            raise RuntimeError("call reset() before step()")
        scene.set_joint_velocities(self._joint_velocities(action))
        scene.step()
        self._step_count += 1
        if scene.grasped and self._grasp_step < 0:
            self._grasp_step = self._step_count
        obs, reward, info = self._outcome()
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
                self._config.arena_size,
                self._config.render_size,
                self.render_mode,
                self.metadata["render_fps"],
            )
        frame: np.ndarray | None = self._renderer.render(self.scene_state())
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ properties
    @property
    def config(self) -> EnvConfig:
        """The env's validated settings (read-only)."""
        return self._config

    @property
    def scene(self) -> Scene | None:
        """The current episode's physics scene (None before the first ``reset``)."""
        return self._scene

    @property
    def condition(self) -> str:
        return self._config.condition

    @property
    def max_joint_speed(self) -> float:
        return self._config.max_joint_speed

    @property
    def step_count(self) -> int:
        return self._step_count

    def scene_state(self) -> dict[str, np.ndarray]:
        """True (noise-free) positions for drawing: joints (5, 2) from the base, tool, ball."""
        s = self._scene
        assert s is not None
        return drawing_state(s.state, self._config.ball_radius, s.grasped, self._step_count)

    # ------------------------------------------------------------------ start
    def start_state(self, options: Mapping[str, Any]) -> StartState:
        """The start of the next episode: drawn from ``np_random`` by the placement rules, ``options`` fixing any part.

        What ``reset(options=options)`` plays (the batched env draws its sub-envs' starts with
        it); ``options`` as ``reset``'s (see Starting State). Raises ``ValueError`` on an
        unknown key or a value outside the arena or the condition.
        """
        self._check_option_keys_and_speeds(options)
        cfg = self._config
        if "start_angles" in options:
            angles: Any = np.deg2rad(check_vector("options['start_angles']", options["start_angles"], (4,)))
        elif cfg.start_radians is None:
            angles = self.np_random.uniform(-math.pi, math.pi, size=4)
        else:
            angles = np.asarray(cfg.start_radians)
        start = sample_start(
            self.np_random,
            condition=cfg.condition,
            start_angles=angles,
            link_lengths=np.asarray(cfg.link_lengths),
            tool_length=cfg.tool_length,
            ball_radius=cfg.ball_radius,
            arena_size=cfg.arena_size,
            tool_speed=options.get("tool_speed", cfg.tool_speed),
            ball_speed=options.get("ball_speed", cfg.ball_speed),
            layout=cfg.start_layout,
            speed_scale=cfg.speed_scale,
        )
        fields = self._fixed_placement(options)
        if "tool_pos" in fields or "tool_angle" in fields:
            self._check_tool_inside(
                fields.get("tool_pos", start.tool_pos), fields.get("tool_angle", start.tool_angle)
            )
        return StartState(**{**start.__dict__, **fields})

    def _check_option_keys_and_speeds(self, options: Mapping[str, Any]) -> None:
        unknown = set(options) - set(RESET_OPTION_KEYS)
        if unknown:
            raise ValueError(
                f"options has unknown keys {sorted(unknown)}: accepted keys are {', '.join(RESET_OPTION_KEYS)}"
            )
        tool_moves, ball_moves = self._config.moving
        for obj, obj_moves in (("tool", tool_moves), ("ball", ball_moves)):
            key = f"{obj}_speed"
            if key in options:
                v = check_speed(f"options[{key!r}]", options[key], allow_none=False)
                if not obj_moves and v != 0.0:
                    raise ValueError(
                        f"options[{key!r}]={options[key]!r} is invalid: condition={self.condition!r} keeps the {obj} static (expected 0)"
                    )

    def _fixed_placement(self, options: Mapping[str, Any]) -> dict[str, Any]:
        """The placement ``options`` fix (positions inside the arena), as ``StartState`` fields."""
        fields: dict[str, Any] = {}
        half = self._half
        if "tool_pos" in options:
            pos = check_vector("options['tool_pos']", options["tool_pos"], (2,))
            if np.any(np.abs(pos) > half):
                raise ValueError(
                    f"options['tool_pos']={options['tool_pos']!r} is invalid: expected a point inside the arena, |x|, |y| <= {half:g} px"
                )
            fields["tool_pos"] = pos
        for key in ("tool_angle", "tool_direction", "ball_direction"):
            if key in options:
                fields[key] = float(check_vector(f"options[{key!r}]", options[key], ()))
        if "ball_pos" in options:
            pos = check_vector("options['ball_pos']", options["ball_pos"], (2,))
            r = self._config.ball_radius
            if np.any(np.abs(pos) > half - r):
                raise ValueError(
                    f"options['ball_pos']={options['ball_pos']!r} is invalid: expected a point with |x|, |y| <= {half - r:g} px"
                )
            fields["ball_pos"] = pos
        return fields

    def _check_tool_inside(self, pos: np.ndarray, angle: float) -> None:
        half = self._half
        tip = pos + self._config.tool_length * np.array([math.cos(angle), math.sin(angle)])
        if np.any(np.abs(tip) > half):
            raise ValueError(
                f"options tool_pos/tool_angle put the tool tip at {tip.round(1).tolist()}, outside the arena (|x|, |y| <= {half:g} px)"
            )

    # ------------------------------------------------------------------ step parts
    # These run every step: they bind what they read to locals and write the short loops out.
    def _joint_velocities(self, action: Any) -> list[float]:
        """The commanded joint velocities (rad/step) of ``action``, clipped to [-1, 1] first."""
        try:
            a = action if type(action) is np.ndarray else np.asarray(action, dtype=np.float64)
            if a.dtype.kind not in "fiu":
                raise TypeError(a.dtype)
        except (TypeError, ValueError) as err:
            raise ValueError(f"action={action!r} is invalid: expected 4 finite floats in [-1, 1]") from err
        if a.shape != (4,):
            raise ValueError(f"action has shape {a.shape}: expected shape (4,) of finite floats in [-1, 1]")
        values = a.tolist()
        w0, w1, w2, w3 = values
        speed = self._max_joint_speed
        if -1.0 <= w0 <= 1.0 and -1.0 <= w1 <= 1.0 and -1.0 <= w2 <= 1.0 and -1.0 <= w3 <= 1.0:
            return [w0 * speed, w1 * speed, w2 * speed, w3 * speed]  # the usual case, finite and in range
        if not w0 - w0 == w1 - w1 == w2 - w2 == w3 - w3 == 0.0:  # inf - inf and NaN - NaN are NaN
            raise ValueError(
                f"action={values} is invalid: expected finite floats in [-1, 1] (got NaN or inf)"
            )
        # out-of-range values are clipped (a comparison is cheaper than min(1.0, max(-1.0, v)))
        return [(v if -1.0 <= v <= 1.0 else 1.0 if v > 1.0 else -1.0) * speed for v in values]

    def _outcome(self) -> tuple[Any, float, dict[str, Any]]:
        """The observation, the reward and the info (the reward's terms merged in, as Reacher's) of now."""
        s = self._scene
        assert s is not None
        state, grasped = s.state, s.grasped
        obs = self._get_obs(state, grasped)
        info = self._get_info(state, grasped)
        reward, reward_info = self._get_rew(info["hand_to_origin"], info["tip_to_ball"], grasped)
        info.update(reward_info)
        return obs, reward, info

    def _get_obs(self, state: list[float], grasped: bool) -> Any:
        """The observation (dict of float32 arrays, or the 35-value vector) of a scene state, noise added."""
        flat = flat_observation(state, grasped)
        if self._noisy:
            cfg = self._config
            values = np.array(flat)
            add_sensor_noise(
                values, self.np_random, cfg.vision_noise_std, cfg.proprio_noise_std, self._noisy_velocities
            )
            flat = values.tolist()
        if self._vector:
            return vector_of_values(flat, self._half, self._max_joint_speed)
        return dict_observation(flat)

    def _get_info(self, state: list[float], grasped: bool) -> dict[str, Any]:
        """The true (noise-free) distances, grasp and speeds of a scene state (the reward's terms are added by the caller)."""
        start = self._start
        assert start is not None
        hx, hy, ox, oy, tx, ty, _, _, bx, by = state[_HAND_TO_BALL]
        tip_to_ball = math.hypot(tx - bx, ty - by)
        success = grasped and tip_to_ball < SUCCESS_DISTANCE
        return {
            "grasped": grasped,
            "grasp_step": self._grasp_step,
            "hand_to_origin": math.hypot(hx - ox, hy - oy),
            "tip_to_ball": tip_to_ball,
            "success_now": success,
            # the episode's success so far by the benchmark's rule: at the last step, what SB3's
            # Monitor/EvalCallback and rl-zoo3 read is the benchmark's success (no step yet at reset)
            "is_success": self._step_count > 0 and self._success.update(tip_to_ball, grasped),
            "tool_speed": start.tool_speed,
            "ball_speed": start.ball_speed,
            "grip_angle": grip_angle(math.atan2(ty - oy, tx - ox), state[_LAST_LINK_ANGLE]),
        }

    def _get_rew(
        self, hand_to_origin: float, tip_to_ball: float, grasped: bool
    ) -> tuple[float, dict[str, float]]:
        """The reward and its terms (``reward_reach``, ``reward_track``, ``reward_success``; see Rewards)."""
        reach, track = reward_terms(hand_to_origin, tip_to_ball, self._half)
        success = 1.0 if grasped and tip_to_ball < SUCCESS_DISTANCE else 0.0
        if self._dense:
            # min(2.0, max(-2.0, r)), NaN included, in comparisons
            r = track if grasped else reach
            reward = r if -2.0 <= r <= 2.0 else 2.0 if r > 2.0 else -2.0
        else:
            reward = success
        return reward, {"reward_reach": reach, "reward_track": track, "reward_success": success}
