"""Top-down pictures of scenes (matplotlib, no physics): footprints to scale, labelled with colour,
shape and height, the robot at the front edge, and the task's source and target marked. A wipe's
areas lie under everything, the target's dirt spots on it and an arrow along its sweep."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib import patches

from alphaspace.shapes import (
    MOON_OUTER_RADIUS,
    STAR_OUTER_RADIUS,
    area_polygon,
    dirt_spots,
    hole_outline,
    moon_boundary,
    star_boundary,
    triangle_outline,
    turned,
)
from alphaspace.tasks import Task
from alphaspace.world import (
    AREAS,
    COLORS,
    CONTAINER_WALL,
    GRID_SIZE,
    LOCAL_SIZE,
    SHAPE_GEOMETRY,
    SORTER,
    SPONGE,
    SPONGE_SIZE,
    UNIT_METRES,
    Scene,
    SceneObject,
    area_ends,
    sorter_holes,
)


def _units(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    return [(x / UNIT_METRES, y / UNIT_METRES) for x, y in points]


def _outline(points: list[tuple[float, float]], u: float, v: float) -> list[tuple[float, float]]:
    """Table-frame points (x, y) in grid units around plot coordinates (u, v) = (y, x)."""
    return [(u + y, v + x) for x, y in points]


def _patches(obj: SceneObject, u: float, v: float) -> list[patches.Patch]:
    """Patches for ``obj`` centred at plot coordinates (u, v) = (y, x)."""
    rgb = tuple(c / 255 for c in COLORS[obj.color])
    edge = "black" if obj.color != "black" else "gray"
    geometry = SHAPE_GEOMETRY[obj.shape]
    half = geometry.width / 2
    style: dict[str, Any] = {"facecolor": rgb, "edgecolor": edge, "linewidth": 1.0}
    if obj.shape == "cube":
        return [patches.Rectangle((u - half, v - half), 2 * half, 2 * half, **style)]
    if obj.shape == "cylinder":
        return [patches.Circle((u, v), half, **style)]
    # The simulator's own outlines (alphaspace.shapes), from metres to grid units.
    if obj.shape == "triangular prism":
        corners = triangle_outline(geometry.width * UNIT_METRES)
        return [patches.Polygon(_outline(_units(corners), u, v), closed=True, **style)]
    if obj.shape == "star":
        return [patches.Polygon(_outline(_units(star_boundary(STAR_OUTER_RADIUS)), u, v), closed=True, **style)]
    if obj.shape == "moon":
        return [patches.Polygon(_outline(_units(moon_boundary(MOON_OUTER_RADIUS)), u, v), closed=True, **style)]
    if obj.shape in AREAS:  # the patch as both judges have it (``shapes.area_polygon``), flat
        outline = [(x - obj.x, y - obj.y) for x, y in area_polygon(obj)]
        return [patches.Polygon(_outline(outline, u, v), closed=True, **style)]
    if obj.shape == SPONGE:
        hx, hy = SPONGE_SIZE[0] / 2, SPONGE_SIZE[1] / 2
        block = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        return [patches.Polygon(_outline(turned(block, obj.degrees), u, v), closed=True, **style)]
    if obj.shape == SORTER:
        # The box turned by its yaw, its lid's holes cut where the simulator cuts them.
        square = [(-half, -half), (half, -half), (half, half), (-half, half)]
        box = patches.Polygon(_outline(turned(square, obj.degrees), u, v), closed=True, **style)
        holes = [
            patches.Polygon(
                [(y, x) for x, y in hole_outline(hole)], closed=True, facecolor="white", edgecolor=edge, linewidth=0.5
            )
            for hole in sorter_holes(obj)
        ]
        return [box, *holes]
    outer = patches.Rectangle((u - half, v - half), 2 * half, 2 * half, **style)
    inner_half = half - CONTAINER_WALL
    inner = patches.Rectangle(
        (u - inner_half, v - inner_half),
        2 * inner_half,
        2 * inner_half,
        facecolor="white",
        edgecolor=edge,
        linewidth=0.5,
    )
    return [outer, inner]


def draw_scene(ax: plt.Axes, scene: Scene, task: Task | None = None, title: str = "") -> None:
    """Draw ``scene`` from above with the robot at the bottom: up is +x (rear), left is +y (robot's left)."""
    ax.set_xlim(GRID_SIZE, -1)  # y grows to the robot's left, i.e. leftwards in the picture
    ax.set_ylim(-8, GRID_SIZE)
    ax.set_aspect("equal")
    ax.add_patch(patches.Rectangle((-0.5, -0.5), GRID_SIZE, GRID_SIZE, facecolor="#f3ead9", edgecolor="#8a7356"))
    for k in range(0, GRID_SIZE + 1, LOCAL_SIZE * 5):
        ax.axhline(k - 0.5, color="#d8ccb5", linewidth=0.4, zorder=0.5)
        ax.axvline(k - 0.5, color="#d8ccb5", linewidth=0.4, zorder=0.5)
    ax.add_patch(patches.Rectangle((GRID_SIZE / 2 - 6, -8), 12, 5, facecolor="#555555"))
    ax.text(GRID_SIZE / 2, -9.5, "robot", ha="center", va="top", fontsize=7)
    wipe = task is not None and task.kind == "wipe" and task.target is not None
    flat = [k for k, obj in enumerate(scene.objects) if obj.shape in AREAS]
    for index in flat:  # drawn first, under everything
        for patch in _patches(scene.objects[index], scene.objects[index].y, scene.objects[index].x):
            ax.add_patch(patch)
    if wipe:
        assert task is not None and task.target is not None
        spots = dirt_spots(scene.objects[task.target])
        ax.scatter([y for _, y in spots], [x for x, _ in spots], s=2, color="#3b2a12")
    for index, obj in enumerate(scene.objects):
        for patch in _patches(obj, obj.y, obj.x) if index not in flat else []:
            ax.add_patch(patch)
        role = ""
        if task is not None and index == task.source:
            role = " (source)"
        elif task is not None and index == task.target:
            role = " (target)"
        geometry = SHAPE_GEOMETRY[obj.shape]
        turns = obj.shape == SORTER or obj.shape in AREAS  # their corners turn with them
        below = (geometry.radius if turns else geometry.width / 2) + 1
        ax.text(
            obj.y,
            obj.x - below,
            f"{obj.name}{role}\nh={obj.height} [{obj.x},{obj.y}]",
            ha="center",
            va="top",
            fontsize=5.5,
        )
    if wipe:
        assert task is not None and task.target is not None
        (x0, y0), (x1, y1) = area_ends(scene.objects[task.target])  # the sweep, first end to last
        ax.annotate("", xy=(y1, x1), xytext=(y0, x0), arrowprops={"arrowstyle": "-|>", "color": "red", "lw": 1.2})
    if task is not None and task.target_cell is not None:
        tx, ty = task.target_cell
        ax.plot([ty], [tx], marker="x", color="red", markersize=9, markeredgewidth=2)
        ax.text(ty, tx + 3, f"target [{tx},{ty}]", ha="center", fontsize=6, color="red")
    ax.set_xticks(range(0, GRID_SIZE + 1, 20))
    ax.set_yticks(range(0, GRID_SIZE + 1, 20))
    ax.set_xlabel("y (robot's right → left)", fontsize=7)
    ax.set_ylabel("x (front → rear)", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_title(title, fontsize=7, wrap=True)


def save_figure(figure: plt.Figure, path: Path | str) -> Path:
    """Write ``figure`` as a PNG at ``path`` atomically (a partial file is never left under that name)."""
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.partial.png")
    figure.savefig(temporary, dpi=130)
    plt.close(figure)
    os.replace(temporary, path)
    return path


def save_scenes(episodes: Sequence[tuple[Scene, Task | None]], path: Path, columns: int = 3) -> Path:
    """Write a PNG grid of top-down scene pictures, titled with each task's instruction (atomically)."""
    rows = math.ceil(len(episodes) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 4.4 * rows), squeeze=False)
    for ax in axes.flat[len(episodes) :]:
        ax.axis("off")
    for ax, (scene, task) in zip(axes.flat, episodes, strict=False):
        draw_scene(ax, scene, task, task.instruction if task else "")
    return save_figure(figure, path)


def save_directions(path: Path | str) -> Path:
    """The direction words of EB-Manipulation's spatial tasks on our table (the README's picture):
    front = smaller x (toward the robot), rear = larger x, left = smaller y, right = larger y, left and
    right as seen by a person facing the robot across the table (where EB's front camera stands)."""
    scene = Scene(
        (
            SceneObject("red", "star", 30, 78, 12),
            SceneObject("blue", "star", 30, 22, 12),
            SceneObject("green", "container", 78, 50, 6),
            SceneObject("yellow", "container", 14, 50, 6),
        )
    )
    figure, ax = plt.subplots(figsize=(6.2, 6.6))
    draw_scene(ax, scene, None, "EB-Manipulation's direction words on our table (seen from above)")
    ax.set_ylim(-14, GRID_SIZE + 14)
    ax.set_xlim(GRID_SIZE + 14, -14)
    style = {"arrowstyle": "-|>", "color": "#b03030", "linewidth": 1.6}
    for (start, end), label, where in (
        (((50, 60), (50, 92)), "rear: larger x", (50, 95)),
        (((50, 40), (50, 30)), "front: smaller x (toward the robot)", (80, -11)),
        (((40, 50), (4, 50)), "left:\nsmaller y", (2, 50)),
        (((60, 50), (96, 50)), "right:\nlarger y", (98, 50)),
    ):
        ax.annotate("", xy=end, xytext=start, arrowprops=style)
        ha = "left" if where[0] <= 5 else "right" if where[0] >= 95 else "center"
        ax.text(*where, label, color="#b03030", fontsize=8, ha=ha, va="center", fontweight="bold")
    ax.text(
        GRID_SIZE / 2,
        GRID_SIZE + 10,
        "viewer / EB's front camera, facing the robot: its left is the robot's right",
        ha="center",
        fontsize=7,
        color="#444444",
    )
    ax.text(
        GRID_SIZE / 2,
        GRID_SIZE + 4,
        '"the left star" = the blue star (y 22); "the rear container" = the green one (x 78)',
        ha="center",
        fontsize=7,
    )
    return save_figure(figure, path)
