"""pygame drawing of ToolReach scenes, reusable for overlays (e.g. an agent's beliefs).

Every drawing function takes plain arrays in world coordinates (px, origin at the arm base,
y up) and a :class:`View` that maps them to the surface, so other code can draw extra arm
configurations in translucent colours on top of a frame::

    renderer = Renderer(1300, 650, "rgb_array")
    surface = renderer.draw(env.unwrapped.scene_state())
    draw_arm(surface, renderer.view, belief_joints, color=(80, 160, 255), alpha=90)
    frame = surface_to_array(surface)
"""

from __future__ import annotations

import os
from collections import deque
from dataclasses import dataclass

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from toolreach_env.conditions import DEFAULT_GEOMETRY  # noqa: E402

Color = tuple[int, int, int]
BACKGROUND: Color = (245, 245, 240)
WALL: Color = (60, 60, 60)
ARM: Color = (40, 70, 140)
JOINT: Color = (20, 20, 20)
TOOL: Color = (150, 100, 40)
TOOL_ORIGIN: Color = (230, 140, 0)
TOOL_TIP: Color = (200, 30, 30)
BALL: Color = (40, 160, 70)
TRAIL_LENGTH = 60


@dataclass(frozen=True)
class View:
    """World (px, y up, origin at the centre) to surface (pixels, y down) mapping."""

    arena_size: float
    size: int

    @property
    def scale(self) -> float:
        return self.size / self.arena_size

    def to_screen(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) world points -> (..., 2) surface coordinates (float)."""
        p = np.asarray(points, dtype=float)
        s = self.scale
        return np.stack(
            [(p[..., 0] + self.arena_size / 2) * s, (self.arena_size / 2 - p[..., 1]) * s], axis=-1
        )

    def length(self, world_length: float) -> int:
        return max(1, round(world_length * self.scale))


def _overlay(surface: pygame.Surface, alpha: int) -> pygame.Surface:
    if alpha >= 255:
        return surface
    return pygame.Surface(surface.get_size(), pygame.SRCALPHA)


def _blit(surface: pygame.Surface, layer: pygame.Surface) -> None:
    if layer is not surface:
        surface.blit(layer, (0, 0))


def draw_arm(
    surface: pygame.Surface,
    view: View,
    joints: np.ndarray,
    color: Color = ARM,
    alpha: int = 255,
    width: float = 12.0,
) -> None:
    """Draw an arm: ``joints`` (n+1, 2) from the base to the hand, world px."""
    layer = _overlay(surface, alpha)
    rgba = (*color, alpha)
    pts = view.to_screen(joints)
    w = view.length(width)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        pygame.draw.line(layer, rgba, a, b, w)
    for p in pts:
        pygame.draw.circle(layer, (*JOINT, alpha), p, max(2, w // 2))
    _blit(surface, layer)


def draw_tool(
    surface: pygame.Surface, view: View, tool: np.ndarray, alpha: int = 255, width: float = 8.0
) -> None:
    """Draw a tool from ``tool`` (2, 2) = [origin, tip], marking both ends."""
    layer = _overlay(surface, alpha)
    pts = view.to_screen(tool)
    pygame.draw.line(layer, (*TOOL, alpha), pts[0], pts[1], view.length(width))
    pygame.draw.circle(layer, (*TOOL_ORIGIN, alpha), pts[0], view.length(10))
    pygame.draw.circle(layer, (*TOOL_TIP, alpha), pts[1], view.length(10))
    _blit(surface, layer)


def draw_ball(
    surface: pygame.Surface,
    view: View,
    ball: np.ndarray,
    radius: float = DEFAULT_GEOMETRY.ball_radius,
    color: Color = BALL,
    alpha: int = 255,
) -> None:
    layer = _overlay(surface, alpha)
    pygame.draw.circle(layer, (*color, alpha), view.to_screen(ball), view.length(radius))
    _blit(surface, layer)


def draw_marker(
    surface: pygame.Surface,
    view: View,
    point: np.ndarray,
    color: Color,
    alpha: int = 255,
    radius: float = 10.0,
) -> None:
    """A ring at a world point (e.g. where a belief puts the hand)."""
    layer = _overlay(surface, alpha)
    pygame.draw.circle(layer, (*color, alpha), view.to_screen(point), view.length(radius), 2)
    _blit(surface, layer)


def draw_trail(surface: pygame.Surface, view: View, points: np.ndarray, color: Color) -> None:
    """A polyline through ``points`` (k, 2), oldest first, fading into the background."""
    k = len(points)
    if k < 2:
        return
    pts = view.to_screen(points)
    c = np.asarray(color, dtype=float)
    bg = np.asarray(BACKGROUND, dtype=float)
    for i in range(1, k):
        f = 0.8 * i / k
        pygame.draw.line(surface, tuple(int(x) for x in bg + f * (c - bg)), pts[i - 1], pts[i], 2)


def draw_scene(
    surface: pygame.Surface,
    view: View,
    state: dict[str, np.ndarray],
    trails: dict[str, list[np.ndarray]] | None = None,
) -> None:
    """Arena, trails, ball, tool and arm from a ``ToolReachEnv.scene_state()`` dict."""
    surface.fill(BACKGROUND)
    pygame.draw.rect(surface, WALL, surface.get_rect(), max(2, view.length(8)))
    if trails:
        for key, color in (("ball", BALL), ("tip", TOOL_TIP), ("hand", ARM)):
            if key in trails:
                draw_trail(surface, view, np.asarray(trails[key]), color)
    draw_ball(surface, view, state["ball"], float(state.get("ball_radius", DEFAULT_GEOMETRY.ball_radius)))
    draw_tool(surface, view, state["tool"])
    draw_arm(surface, view, state["joints"])
    base = view.to_screen(np.zeros(2))
    pygame.draw.rect(surface, JOINT, pygame.Rect(base[0] - 6, base[1] - 6, 12, 12))


def surface_to_array(surface: pygame.Surface) -> np.ndarray:
    """(H, W, 3) uint8 copy of a surface."""
    w, h = surface.get_size()
    frame = np.frombuffer(pygame.image.tobytes(surface, "RGB"), dtype=np.uint8).reshape(h, w, 3)
    return np.array(frame)  # a copy that owns its memory


class Renderer:
    """Off-screen pygame renderer with trails; opens a window only in ``human`` mode."""

    def __init__(self, arena_size: float, size: int = 650, mode: str = "rgb_array", fps: int = 60) -> None:
        self.view = View(arena_size, size)
        self.mode = mode
        self.fps = fps
        self._window: pygame.Surface | None = None
        self._clock: pygame.time.Clock | None = None
        if mode == "human":
            pygame.display.init()
            self._window = pygame.display.set_mode((size, size))
            pygame.display.set_caption("ToolReach")
            self._clock = pygame.time.Clock()
        self.surface = pygame.Surface((size, size))
        self._trails: dict[str, deque[np.ndarray]] = {
            k: deque(maxlen=TRAIL_LENGTH) for k in ("ball", "tip", "hand")
        }

    def reset(self) -> None:
        for trail in self._trails.values():
            trail.clear()

    def draw(self, state: dict[str, np.ndarray]) -> pygame.Surface:
        """Draw ``state`` on the off-screen surface (and record the trails) and return it."""
        self._trails["ball"].append(np.asarray(state["ball"], dtype=float))
        self._trails["tip"].append(np.asarray(state["tool"][1], dtype=float))
        self._trails["hand"].append(np.asarray(state["joints"][-1], dtype=float))
        draw_scene(self.surface, self.view, state, {k: list(v) for k, v in self._trails.items()})
        return self.surface

    def render(self, state: dict[str, np.ndarray]) -> np.ndarray | None:
        surface = self.draw(state)
        if self._window is not None and self._clock is not None:  # human mode
            pygame.event.pump()
            self._window.blit(surface, (0, 0))
            pygame.display.flip()
            self._clock.tick(self.fps)
            return None
        return surface_to_array(surface)

    def close(self) -> None:
        if self._window is not None:
            pygame.display.quit()
            self._window = None
