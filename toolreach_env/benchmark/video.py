"""Videos of single benchmark trials, with whatever a policy wants to show drawn on top.

A policy may provide ``overlay(index) -> dict`` (index = the trial's row in its batch); the
dict may hold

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toolreach_env.benchmark.episode import TrialRef, play_trial

__all__ = ["VIDEO_SUFFIXES", "VideoResult", "record_trial_video"]

VIDEO_SUFFIXES = (".mp4", ".gif")
OVERLAY_ALPHA = 90


@dataclass(frozen=True)
class VideoResult:
    """What :func:`record_trial_video` wrote."""

    path: Path
    frames: int
    steps: int
    grasp_step: int
    final_tip_to_ball: float


def _draw_overlay(surface: Any, view: Any, overlay: dict[str, Any], font: Any) -> None:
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
    agent: str,
    ref: TrialRef,
    out: str | os.PathLike[str],
    *,
    every: int = 3,
    fps: int = 30,
    agent_options: dict[str, Any] | None = None,
    progress: bool = True,
) -> VideoResult:
    """Run the benchmark trial ``ref`` with ``agent`` and film it.

    Args:
        agent: registered agent name or ``"module:factory"``.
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
    steps, condition = ref.steps, ref.condition
    playback = play_trial(agent, ref, agent_options=agent_options, progress=progress)
    first = next(playback)  # validates the arguments before any file is opened

    import imageio.v2 as imageio
    import pygame

    from toolreach_env.rendering import Renderer, surface_to_array

    renderer = Renderer(first.env.unwrapped.config.arena_size, 650, "rgb_array")
    pygame.font.init()
    font = pygame.font.Font(None, 22)
    overlay_fn = getattr(first.policy, "overlay", None)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".part" + out.suffix)
    writer_kwargs: dict[str, Any] = {"fps": fps}
    if out.suffix.lower() == ".mp4":
        writer_kwargs.update(codec="libx264", quality=7, macro_block_size=1)
    else:
        writer_kwargs = {"duration": 1000.0 / fps, "loop": 0}
    frames = 0
    with imageio.get_writer(tmp, **writer_kwargs) as writer:
        for step in itertools.chain([first], playback):
            t, info = step.t, step.info
            if t % every and t != steps - 1:
                continue
            surface = renderer.draw(step.env.unwrapped.scene_state())
            status = (
                f"step {t + 1}  {agent}  {condition}  speed {step.spec.speed:g}"
                f"  {'grasped' if info['grasped'] else 'free'}  tip-ball {info['tip_to_ball']:.0f} px"
            )
            if callable(overlay_fn):
                overlay = overlay_fn(0)
                _draw_overlay(surface, renderer.view, overlay, font)
                if overlay.get("text"):
                    status += "  " + str(overlay["text"])
            surface.blit(font.render(status, True, (20, 20, 20)), (10, 8))
            writer.append_data(surface_to_array(surface))
            frames += 1
    tmp.replace(out)  # the file appears only when complete
    return VideoResult(out, frames, steps, int(info["grasp_step"]), float(info["tip_to_ball"]))
