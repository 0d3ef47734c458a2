"""Headless rendering from fixed cameras: a PNG of a scene, a GIF of an executed plan.

MuJoCo renders offscreen through ``MUJOCO_GL`` (``egl`` by default here, Mesa's llvmpipe on a CPU;
``osmesa`` works too). Cameras: ``front`` looks at the robot and the table from beyond the table's
far edge; ``top`` looks straight down at the table. A wipe's episode draws the target area's dirt
spots, and each spot vanishes as the sponge wipes it (``Simulation``'s ``dirt_area``).

A GIF's frames share one palette of ``GIF_COLORS`` colours, undithered: what stands still keeps its
pixels from frame to frame, so each frame stores only what moved (half the bytes of a dithered palette
per frame).
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from alphaspace.judging.outcome import Outcome
from alphaspace.sim.execute import Simulation, execute
from alphaspace.sim.robot import SimulationError
from alphaspace.tasks import Task
from alphaspace.world import Plan, Scene

CAMERAS = ("front", "top")
GIF_COLORS = 128
PALETTE_SAMPLES = 8  # frames the shared palette is drawn from


def _use_headless_backend() -> None:
    """MuJoCo picks its GL backend when first imported; if that happened before ``alphaspace.sim`` set
    ``MUJOCO_GL`` and there is no display, switch to the headless backend ``MUJOCO_GL`` names."""
    from mujoco import gl_context

    wanted = os.environ.get("MUJOCO_GL", "egl").lower()
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY") and wanted in ("egl", "osmesa"):
        backend = importlib.import_module(f"mujoco.{wanted}")
        gl_context.GLContext = backend.GLContext  # type: ignore[attr-defined]


class Camera:
    """An offscreen renderer for one simulation and one fixed camera."""

    def __init__(self, simulation: Simulation, camera: str = "front", width: int = 640, height: int = 480) -> None:
        if camera not in CAMERAS:
            raise SimulationError(f"unknown camera {camera!r}; allowed: {', '.join(CAMERAS)}")
        model = simulation.model
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        try:
            _use_headless_backend()
            self.renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as error:  # no GL backend: say how to get one
            raise SimulationError(
                f"offscreen rendering failed ({error}); set MUJOCO_GL=egl (Mesa EGL) or MUJOCO_GL=osmesa (libosmesa6)"
            ) from None
        self.simulation = simulation
        self.camera = camera

    def frame(self) -> np.ndarray:
        self.renderer.update_scene(self.simulation.data, camera=self.camera)
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()


def scene_image(scene: Scene, camera: str = "front", width: int = 640, height: int = 480) -> np.ndarray:
    simulation = Simulation(scene, visual=True)
    view = Camera(simulation, camera, width, height)
    try:
        return view.frame()
    finally:
        view.close()


def _save_png(image: np.ndarray, path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)


def render_scene(scene: Scene, path: str | Path, camera: str = "front", width: int = 640, height: int = 480) -> Path:
    """Write a PNG of ``scene`` with the robot at its start pose."""
    path = Path(path)
    _save_png(scene_image(scene, camera, width, height), path)
    return path


def episode_frames(
    scene: Scene,
    task: Task,
    plan: Plan | list[Any],
    camera: str = "front",
    width: int = 480,
    height: int = 360,
    fps: int = 10,
) -> tuple[Outcome, list[np.ndarray]]:
    """Execute ``plan`` in a visual model and collect a frame every 1/``fps`` s of simulated time."""
    frames: list[np.ndarray] = []
    views: list[Camera] = []

    def capture(simulation: Simulation) -> None:
        if not views:
            views.append(Camera(simulation, camera, width, height))
        frames.append(views[0].frame())

    outcome = execute(scene, task, plan, visual=True, on_frame=capture, frame_period=1.0 / fps)
    for view in views:
        view.close()
    return outcome, frames


def render_episode(
    scene: Scene,
    task: Task,
    plan: Plan | list[Any],
    path: str | Path,
    camera: str = "front",
    width: int = 480,
    height: int = 360,
    fps: int = 10,
) -> Outcome:
    """Execute ``plan`` and write it as an animated GIF (``.gif``) or, with ``.png``, its last frame."""
    path = Path(path)
    if path.suffix.lower() not in (".gif", ".png"):
        raise SimulationError(f"an episode is written as .gif (or its last frame as .png), got {path.name!r}")
    outcome, frames = episode_frames(scene, task, plan, camera, width, height, fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".png":
        _save_png(frames[-1], path)
        return outcome
    save_gif(frames, path, fps)
    return outcome


def save_gif(frames: list[np.ndarray], path: str | Path, fps: int) -> Path:
    """Write ``frames`` as an animated GIF at ``fps``, every frame in one shared palette."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sample = np.concatenate(frames[:: max(1, len(frames) // PALETTE_SAMPLES)], axis=0)
    palette = Image.fromarray(sample).quantize(GIF_COLORS, Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    return path
