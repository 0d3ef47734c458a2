"""Scene lines: an object, and a point of the table, as the compact prompt lists them and the
reasoning quotes them (``<|shape|><|color|><|r-c|><|local-i-j|> height``, a turned object's
``<|yaw-k|>`` after its colour; ``[x, y] <|r-c|><|local-i-j|> 0``), the lines of a shape sorter's
holes after its own (``<|star hole|><|color|><|yaw-k|><|r-c|><|local-i-j|> height``: the sorter's
colour and height, the hole's yaw and the cell the gripper goes to), the lines of an area's two ends
after its own (``<|area end|><|color|><|yaw-k|><|r-c|><|local-i-j|> height``: the area's colour,
yaw and height, the end's cell; ``world.area_ends``), and the order the prompt lists
objects in. Below both the prompts (``tokens``) and the task kinds' reasoning (``tasks``): it knows
only ``world``.
"""

from __future__ import annotations

from alphaspace.world import (
    AREA_END,
    AREAS,
    COARSE_SIZE,
    GRID_SIZE,
    LOCAL_SIZE,
    SORTER,
    Hole,
    Scene,
    SceneObject,
    area_ends,
    sorter_holes,
)

CELL_PREFIX = [[f"<|{r}-{c}|>" for c in range(COARSE_SIZE)] for r in range(COARSE_SIZE)]
COARSE_OF = [[CELL_PREFIX[x // LOCAL_SIZE][y // LOCAL_SIZE] for y in range(GRID_SIZE)] for x in range(GRID_SIZE)]
LOCAL_OF = [[f"<|local-{x % LOCAL_SIZE}-{y % LOCAL_SIZE}|>" for y in range(GRID_SIZE)] for x in range(GRID_SIZE)]


def yaw_token(yaw: int) -> str:
    """An object's yaw as the prompts write it: ``<|yaw-k|>``, or nothing at yaw 0."""
    return f"<|yaw-{yaw}|>" if yaw else ""


def cell_tokens(x: int, y: int) -> str:
    """A point's cell as semantic tokens: ``<|r-c|><|local-i-j|>``."""
    return f"{COARSE_OF[x][y]}{LOCAL_OF[x][y]}"


def compact_line(obj: SceneObject) -> str:
    """An object as the compact encoding writes it: ``<|shape|><|color|><|r-c|><|local-i-j|> height``
    (``<|yaw-k|>`` after the colour where it is turned)."""
    return f"<|{obj.shape}|><|{obj.color}|>{yaw_token(obj.yaw)}{cell_tokens(obj.x, obj.y)} {obj.height}"


HOLE = " hole"  # a hole's line names its shape so: ``<|star hole|>``


def hole_line(sorter: SceneObject, hole: Hole) -> str:
    """A hole of ``sorter`` as the compact prompt lists it after the sorter's own line."""
    return f"<|{hole.shape}{HOLE}|><|{sorter.color}|>{yaw_token(hole.yaw)}{cell_tokens(hole.x, hole.y)} {sorter.height}"


def end_line(area: SceneObject, end: tuple[int, int]) -> str:
    """An end of ``area`` as the compact prompt lists it after the area's own line."""
    return f"<|{AREA_END}|><|{area.color}|>{yaw_token(area.yaw)}{cell_tokens(*end)} {area.height}"


def feature_lines(obj: SceneObject) -> list[str]:
    """The lines the compact prompt writes after ``obj``'s own: a shape sorter's holes, an area's
    two ends (none for any other object)."""
    if obj.shape == SORTER:
        return [hole_line(obj, hole) for hole in sorter_holes(obj)]
    if obj.shape in AREAS:
        return [end_line(obj, end) for end in area_ends(obj)]
    return []


def scene_lines(scene: Scene) -> list[str]:
    """Every line a grounded reasoning may quote, the objects' in scene order (line k is object k's)
    and then the features' (``feature_lines``) of the objects in that order."""
    lines = [compact_line(obj) for obj in scene.objects]
    return lines + [line for obj in scene.objects for line in feature_lines(obj)]


def compact_order(scene: Scene) -> list[int]:
    """Indices of ``scene.objects`` in the compact encoding's order: tallest first, ties in scene order."""
    return sorted(range(len(scene.objects)), key=lambda i: -scene.objects[i].height)


def point_line(x: int, y: int) -> str:
    """A point of the table as the compact encoding writes it: ``[x, y] <|r-c|><|local-i-j|> 0``, its
    cells then its height (the table's, 0), so that it reads like an object's line."""
    return f"[{x}, {y}] {cell_tokens(x, y)} 0"
