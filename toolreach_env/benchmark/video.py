"""Videos of single benchmark trials, with whatever a policy wants to show drawn on top.

A policy may provide ``overlay(index) -> dict`` (index = the trial's row in its batch:
:class:`~toolreach_env.benchmark.policy.OverlayPolicy`); the dict may hold

- ``"arms"``: a list of ``(label, joints (k, 2) px, (r, g, b))``: extra arm configurations
  (e.g. an agent's potential bodies for the tool and the ball), drawn translucently;
- ``"markers"``: a list of ``(label, point (2,) px, (r, g, b))``: rings (e.g. belief of the hand);
- ``"text"``: a short status line (e.g. the current discrete state).

Policies without ``overlay`` get the plain scene. Frames come from the
env's own renderer, so the video shows exactly what ``render_mode="rgb_array"`` shows.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toolreach_env.benchmark.agents import AgentLike, load_agent
from toolreach_env.benchmark.episode import TrialRef, TrialStep, play_trial
from toolreach_env.benchmark.files import atomic_path
from toolreach_env.benchmark.policy import OverlayPolicy

__all__ = ["VIDEO_SUFFIXES", "VideoResult", "record_trial_video"]

VIDEO_SUFFIXES = (".mp4", ".gif")
OVERLAY_ALPHA = 90
FRAME_SIZE = 650
"""Side of a frame, px."""


@dataclass(frozen=True)
class VideoResult:
    """What :func:`record_trial_video` wrote."""

    path: Path
    frames: int
    steps: int
    grasp_step: int
    final_tip_to_ball: float


def _draw_overlay(surface: Any, view: Any, overlay: Mapping[str, Any], font: Any) -> None:
    from toolreach_env.rendering import draw_arm, draw_marker

    for _label, joints, color in overlay.get("arms", ()):
        draw_arm(
            surface, view, np.asarray(joints, dtype=float), color=tuple(color), alpha=OVERLAY_ALPHA, width=8.0
        )
    for _label, point, color in overlay.get("markers", ()):
        draw_marker(surface, view, np.asarray(point, dtype=float), tuple(color), radius=14.0)
    for row, (label, _, color) in enumerate(overlay.get("arms", ())):
        surface.blit(font.render(label, True, tuple(color)), (10, 30 + 18 * row))


def record_trial_video(
    agent: AgentLike,
    ref: TrialRef,
    out: str | os.PathLike[str],
    *,
    every: int = 3,
    fps: int = 30,
    agent_options: dict[str, Any] | None = None,
    progress: bool = True,
) -> VideoResult:
    """Run the benchmark trial ``ref`` with ``agent`` and film it (the file appears only when complete).

    Args:
        agent: registered agent name, ``"module:factory"``, a factory or an Agent.
        ref: the trial (condition, index, protocol size, steps, seed, env arguments).
        out: ``.mp4`` or ``.gif`` path.
        every: keep one frame every ``every`` steps.
        fps: frames per second of the file.
        agent_options: as for ``toolreach evaluate``.
    """
    out = Path(out)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(
            f"out={str(out)!r} is invalid: expected a file ending in {' or '.join(VIDEO_SUFFIXES)}"
        )
    for name, value in (("every", every), ("fps", fps)):
        if value <= 0:
            raise ValueError(f"{name}={value} is invalid: expected a positive integer")
    resolved = load_agent(agent)
    playback = play_trial(resolved, ref, agent_options=agent_options, progress=progress)
    first = next(playback)  # validates the arguments before any file is opened

    import imageio.v2 as imageio

    frame = _Framer(resolved.label, ref)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames = 0
    writer: Any
    with atomic_path(out) as tmp, imageio.get_writer(tmp, **_writer_options(out, fps)) as writer:
        for step in itertools.chain([first], playback):
            if step.t % every and step.t != ref.steps - 1:
                continue
            writer.append_data(frame(step))
            frames += 1
    info = step.info
    return VideoResult(out, frames, ref.steps, int(info["grasp_step"]), float(info["tip_to_ball"]))


def _writer_options(out: Path, fps: int) -> dict[str, Any]:
    """imageio's writer options for the file type of ``out``."""
    if out.suffix.lower() == ".mp4":
        return {"fps": fps, "codec": "libx264", "quality": 7, "macro_block_size": 1}
    return {"duration": 1000.0 / fps, "loop": 0}


class _Framer:
    """Draws the frames of one trial: the scene, the policy's overlay, a status line."""

    def __init__(self, label: str, ref: TrialRef) -> None:
        import pygame

        from toolreach_env.rendering import Renderer

        self.label, self.condition = label, ref.condition
        self.renderer = Renderer(float(ref.protocol().geometry()["arena_size"]), FRAME_SIZE, "rgb_array")
        pygame.font.init()
        self.font = pygame.font.Font(None, 22)

    def __call__(self, step: TrialStep) -> np.ndarray:
        """The ``(FRAME_SIZE, FRAME_SIZE, 3)`` image after ``step``."""
        from toolreach_env.rendering import surface_to_array

        info = step.info
        surface = self.renderer.draw(step.scene_state())
        status = (
            f"step {step.t + 1}  {self.label}  {self.condition}  speed {step.spec.speed:g}"
            f"  {'grasped' if info['grasped'] else 'free'}  tip-ball {info['tip_to_ball']:.0f} px"
        )
        if isinstance(step.policy, OverlayPolicy):
            overlay = step.policy.overlay(0)
            _draw_overlay(surface, self.renderer.view, overlay, self.font)
            if overlay.get("text"):
                status += "  " + str(overlay["text"])
        surface.blit(self.font.render(status, True, (20, 20, 20)), (10, 8))
        image: np.ndarray = surface_to_array(surface)
        return image
