"""The tabletop world: grid geometry, colours and shapes, scenes, actions and scene sampling profiles.

Table frame (seen from the robot, which stands at the ``x = 0`` edge facing the table):

* ``x`` (0-99) runs away from the robot: small ``x`` is the *front* of the table, large ``x`` the *rear*.
* ``y`` (0-99) runs from the robot's *right* (small ``y``) to its *left* (large ``y``), so that
  (x, y, z-up) is right-handed.
* The fine grid is 100 x 100 units of ``UNIT_METRES`` (5 mm), i.e. a 0.5 m x 0.5 m table.
  The coarse grid splits it into 25 x 25 cells of 4 x 4 fine units:
  ``coarse_row = x // 4``, ``coarse_col = y // 4``, ``local_row = x % 4``, ``local_col = y % 4``.
* Heights and ``Z`` are in the same units, measured up from the table top.

This module knows nothing of text or physics.
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import dataclass, field, replace
from typing import Any

from alphaspace.errors import ActionError, ConstraintError, SceneError

GRID_SIZE = 100
COARSE_SIZE = 25
LOCAL_SIZE = 4
UNIT_METRES = 0.005
MIN_HEIGHT, MAX_HEIGHT = 1, 30
MAX_Z = 100
MAX_ROTATION = 120  # rotation bins, 3 degrees each: degrees = bin * 3 - 180
# An object's yaw: its turn about the vertical from its shape's reference pose (a cube's faces along
# the table's axes, a prism's face toward the fingers at the default grasp), counter-clockwise seen
# from above, in bins of YAW_DEGREES (0 to YAW_BINS - 1). One bin turns a point 2 cm from the centre
# (a prism's or a cube's corner) by 1 mm.
YAW_BINS, YAW_DEGREES = 120, 3
DEFAULT_ORIENTATION = (0, 60, 90)  # roll, pitch, yaw bins: a top-down grasp in EB-Manipulation's convention
START_POSE = (10, 50, 60)  # x, y, Z: the tool starts above the table's near edge, pointing down
OPEN, CLOSED = 1, 0

# The paper's 19 colours, with the RGB the renderers use.
COLORS: dict[str, tuple[int, int, int]] = {
    "red": (230, 25, 25),
    "maroon": (128, 0, 0),
    "lime": (0, 255, 0),
    "green": (0, 128, 0),
    "blue": (0, 0, 255),
    "navy": (0, 0, 128),
    "yellow": (255, 225, 25),
    "cyan": (0, 255, 255),
    "magenta": (255, 0, 255),
    "silver": (192, 192, 192),
    "gray": (128, 128, 128),
    "olive": (128, 128, 0),
    "purple": (128, 0, 128),
    "teal": (0, 128, 128),
    "azure": (0, 127, 255),
    "violet": (143, 0, 255),
    "rose": (255, 0, 127),
    "black": (20, 20, 20),
    "white": (245, 245, 245),
}
CONTAINER = "container"
GRASPABLE_SHAPES = ("cube", "cylinder", "triangular prism", "star", "moon")
SHAPES = (*GRASPABLE_SHAPES, CONTAINER)  # the paper's shapes: what ordinary scenes are made of
# EB-Manipulation's shape sorter: a box with one hole per shape of ``SORTABLE_SHAPES`` in its lid
# (``sorter_holes``). A fixture of the sort kind's scenes, never drawn as a distractor.
SORTER = "shape sorter"
SORTABLE_SHAPES = ("cube", "cylinder", "triangular prism", "star")
FIXTURES = (SORTER,)
# EB-Manipulation's wipe: a sponge and flat areas of one outline (``AREA_OUTLINES``), the wipe kind's
# scenes only. An area is a patch on the table, nothing stands on it and nothing collides with it;
# the compact prompt writes its two ends after its own line (``area_ends``).
SPONGE = "sponge"
AREA_OUTLINES = ("rectangle", "round", "star", "triangle")
AREAS = tuple(f"{outline} area" for outline in AREA_OUTLINES)
AREA_END = "area end"  # the shape an area's end lines name: ``<|area end|>``
WIPE_SHAPES = (SPONGE, *AREAS)
KNOWN_SHAPES = (*SHAPES, *FIXTURES, *WIPE_SHAPES)
# What no kind grasps: containers, sorters, areas, and the feature lines' shapes (a sorter's holes,
# an area's ends).
UNGRASPABLE = frozenset({CONTAINER, SORTER, *AREAS, AREA_END, *(f"{shape} hole" for shape in SORTABLE_SHAPES)})
# How many yaw bins turn a shape's outline onto itself (a cube repeats every 90 degrees, a prism
# every 120, a star every 72, about their centroids; a cylinder at any turn): an object's yaw is kept
# within half of it either side of 0 (``canonical_yaw``: bins 0-14 or 105-119 for a cube), so that
# each pose on the table has one yaw and one line, and turning to it is never more than half a period.
YAW_PERIODS = {
    "cube": 30,
    "cylinder": 1,
    "triangular prism": 40,
    "star": 24,
    "moon": 120,
    CONTAINER: 30,
    SORTER: 120,
    SPONGE: 60,
    "rectangle area": 60,
    "round area": 1,
    "star area": 24,
    "triangle area": 40,
}


@dataclass(frozen=True)
class ShapeGeometry:
    """Physical size of a shape in fine units. ``width`` is the widest extent across the gripper's
    closing axis; ``radius`` bounds the footprint (the circle used for spacing rules)."""

    width: float
    radius: float


# Footprints shared with the simulator (1 unit = 5 mm). Every graspable object is at most 4 cm wide,
# half the Panda's 8 cm opening; a container is a 12 cm open box with 5 mm walls and floor (wide enough
# for the closed fingers, 1.6-2.6 cm thick, to reach its floor around any object and open again).
SHAPE_GEOMETRY: dict[str, ShapeGeometry] = {
    "cube": ShapeGeometry(width=6.0, radius=4.25),  # 3 cm side
    "cylinder": ShapeGeometry(width=6.0, radius=3.0),  # 3 cm diameter
    "triangular prism": ShapeGeometry(width=6.1, radius=4.65),  # 3.05 cm (6.1-unit) sides, a face toward the fingers
    "star": ShapeGeometry(width=4.7, radius=2.85),  # 5-point star, 1.3 cm outer radius (fits one pad)
    "moon": ShapeGeometry(width=7.7, radius=5.1),  # crescent, 2 cm outer radius, centred on its centroid
    CONTAINER: ShapeGeometry(width=24.0, radius=16.97),  # 12 cm square box
    SORTER: ShapeGeometry(width=28.0, radius=19.8),  # 14 cm square box, its lid holed (``SORTER_LAYOUT``)
    SPONGE: ShapeGeometry(width=8.0, radius=7.22),  # 4 x 6 x 2 cm block, its long side across the fingers
    # flat areas (``AREA_SIZES``): the radius bounds the outline
    "rectangle area": ShapeGeometry(width=30.0, radius=16.16),
    "round area": ShapeGeometry(width=18.0, radius=9.0),
    "star area": ShapeGeometry(width=16.0, radius=8.0),
    "triangle area": ShapeGeometry(width=20.0, radius=11.55),
}
# The sponge, in units: ``SPONGE_SIZE[0]`` along the fingers' closing axis (table x at yaw 0),
# ``[1]`` across it, ``[2]`` tall. Its underside is its wiping patch.
SPONGE_SIZE = (8.0, 12.0, 4)
# The areas' outlines at yaw 0, in units: a 30 x 12 rectangle (its long side along x), a disc 18
# across, a five-pointed star of outer radius 8 (a point toward +x), an equilateral triangle of side
# 20 (a corner toward +x). Each is centred on its object's cell (the star and the triangle on their
# circumcentre) and 1 unit tall in the prompt; physically a patch flush with the table.
AREA_SIZES = {"rectangle area": (30.0, 12.0), "round area": (9.0,), "star area": (8.0,), "triangle area": (20.0,)}
AREA_HEIGHT = 1
DIRT_SPOTS = 50  # EB-Manipulation's: the target area's spots; a wipe succeeds with at most half left
DIRT_LEFT = 25
# A spot is wiped when the sponge's underside is at most this far above the table over it (units).
CONTACT_TOLERANCE = 1.0
CONTAINER_WALL = 1.0  # 5 mm walls
CONTAINER_FLOOR = 1  # the floor's top, in units above the table
GRIPPER_OPENING = 16.0  # open Panda fingers: 8 cm between the pads
FINGER_REACH = 13.5  # open fingers' outer faces reach 6.63 cm either side of the grasp centre (+1 mm)
# The Panda hand above the fingers: its underside 4.6 cm above the fingertips, 21 cm long along the
# closing axis (table x, at the default yaw) and 6.3 cm wide across it. A neighbour taller than the
# hand's underside must stay outside that rectangle.
HAND_LIFT = 9.2
HAND_HALF_LENGTH, HAND_HALF_WIDTH = 20.8, 6.3
GRASP_DEPTH = 5  # the fingers close around the top 2.5 cm of an object

# The shape sorter: a 14 cm box 6 cm tall under a 5 mm lid, its walls 5 mm thick. Each hole sits in
# its own quarter of the lid, at (x, y) units from the centre and turned by a yaw (bins) of its
# own, both in the sorter's frame (at sorter yaw 0). A hole is its shape's outline widened by
# ``HOLE_CLEARANCE`` on every side: an object turned to the hole's yaw drops through with room for
# the hand's few millimetres of error, one turned far from it rests on the lid (the yaw each shape
# tolerates is pinned by the tests). Objects to sort are at most ``SORT_OBJECT_HEIGHTS[1]`` tall, so
# that they fit under the lid.
SORTER_HEIGHT, SORTER_LID, SORTER_WALL = 12, 1, 1
SORTER_LAYOUT: dict[str, tuple[int, int, int]] = {
    "cube": (7, 7, 5),
    "cylinder": (7, -7, 0),
    "triangular prism": (-7, 7, 13),
    "star": (-7, -7, 7),
}
HOLE_CLEARANCE = 0.6  # 3 mm
SORT_OBJECT_HEIGHTS = (4, 8)
# Where a prism's and a star's outline is centred (their centroid) from the point the fingers close
# on, along the shape's reference x (``alphaspace.shapes``: a flat face and the opposite corner or
# points toward the fingers, the extent centred between them), in units.
# (The prism is a triangle of SHAPE_GEOMETRY's 6.1-unit side: circumradius 6.1 / sqrt(3), its centroid
# a quarter of that behind; the star's points reach 2.6 units.)
CENTROID_OFFSETS = {"triangular prism": -6.1 / math.sqrt(3) / 4, "star": -2.6 * (1 - math.cos(math.radians(36))) / 2}


@dataclass(frozen=True)
class Hole:
    """A hole of a shape sorter's lid: the shape it takes, the fine cell the gripper's axis goes to
    for an object of that shape grasped at its reference pose to drop through, and the yaw (bins,
    below the shape's ``YAW_PERIODS``) the object must have there."""

    shape: str
    x: int
    y: int
    yaw: int


def sorter_holes(sorter: SceneObject) -> tuple[Hole, ...]:
    """The holes of ``sorter``'s lid, in ``SORTABLE_SHAPES`` order: ``SORTER_LAYOUT`` turned by the
    sorter's yaw about its centre, each hole's centre rounded to the fine cell it lies in (the
    simulator cuts the hole there)."""
    if sorter.shape != SORTER:
        raise SceneError(f"the {sorter.name} is no shape sorter: it has no holes")
    angle = math.radians(sorter.degrees)
    cos, sin = math.cos(angle), math.sin(angle)
    holes = []
    for shape in SORTABLE_SHAPES:
        dx, dy, yaw = SORTER_LAYOUT[shape]
        x = min(GRID_SIZE - 1, max(0, round(sorter.x + cos * dx - sin * dy)))
        y = min(GRID_SIZE - 1, max(0, round(sorter.y + sin * dx + cos * dy)))
        holes.append(Hole(shape, x, y, canonical_yaw(shape, sorter.yaw + yaw)))
    return tuple(holes)


def hole_for(sorter: SceneObject, shape: str) -> Hole:
    """The hole of ``sorter`` that takes ``shape``; ``SceneError`` naming the holes it has."""
    for hole in sorter_holes(sorter):
        if hole.shape == shape:
            return hole
    raise SceneError(f"the {sorter.name} has no hole for a {shape}; its holes take {', '.join(SORTABLE_SHAPES)}")


def area_ends(area: SceneObject) -> tuple[tuple[int, int], tuple[int, int]]:
    """The two ends of ``area`` along its axis (its yaw's direction): the fine cells of the outline's
    farthest points ahead and behind its centre (a rectangle's short sides, a disc's rim, a star's
    point and the notch opposite, a triangle's corner and the side opposite), each rounded to the
    cell it lies in. A sweep from one to the other passes through the centre."""
    if area.shape not in AREAS:
        raise SceneError(f"the {area.name} is no area: it has no ends")
    ahead, behind = area_reach(area.shape)
    angle = math.radians(area.degrees)
    ends = []
    for along in (ahead, -behind):
        x = min(GRID_SIZE - 1, max(0, round(area.x + math.cos(angle) * along)))
        y = min(GRID_SIZE - 1, max(0, round(area.y + math.sin(angle) * along)))
        ends.append((x, y))
    return ends[0], ends[1]


def area_reach(shape: str) -> tuple[float, float]:
    """How far an area's outline reaches ahead of its centre along its axis and behind it (units)."""
    size = AREA_SIZES[shape]
    if shape == "rectangle area":
        return size[0] / 2, size[0] / 2
    if shape == "round area":
        return size[0], size[0]
    if shape == "star area":
        return size[0], size[0] * math.cos(math.radians(36))
    side = size[0]
    return side / math.sqrt(3), side / (2 * math.sqrt(3))


def canonical_yaw(shape: str, yaw: int) -> int:
    """The yaw bin a scene writes for an object of ``shape`` turned by ``yaw`` bins: within half its
    period either side of 0 (``YAW_PERIODS``), as a bin of 0-119 (-5 is 115)."""
    period = YAW_PERIODS.get(shape, YAW_BINS)
    return ((yaw + period // 2) % period - period // 2) % YAW_BINS


def canonical_pose(shape: str, x: float, y: float, degrees: float) -> tuple[float, float, int]:
    """The pose (x, y, yaw bin) a scene writes for an object of ``shape`` whose grasp point stands at
    (x, y) turned by ``degrees``: the yaw brought within half the shape's period of 0
    (``canonical_yaw``), and for a prism or a star, whose grasp point is off its centroid
    (``CENTROID_OFFSETS``), the grasp point of the pose so turned."""
    turns = round(degrees / YAW_DEGREES)
    yaw = canonical_yaw(shape, turns)
    offset = CENTROID_OFFSETS.get(shape, 0.0)
    if offset and (turns - yaw) % YAW_BINS:
        old, new = math.radians(turns * YAW_DEGREES), math.radians(yaw * YAW_DEGREES)
        # the centroid stays; the grasp point moves with the shorter turn
        cx, cy = x + offset * math.cos(old), y + offset * math.sin(old)
        x, y = cx - offset * math.cos(new), cy - offset * math.sin(new)
    return x, y, yaw


def grasp_height(height: int) -> int:
    """Fingertip Z that grasps an object of ``height``: around its top ``GRASP_DEPTH`` units, the tips at
    least 1 unit above the table (at the table for an object 1 unit tall)."""
    return max(height - GRASP_DEPTH, min(1, height - 1))


# ---------------------------------------------------------------------------------------------
# Grid geometry


@dataclass(frozen=True)
class Cell:
    """A fine cell in (coarse, local) form."""

    coarse_row: int
    coarse_col: int
    local_row: int
    local_col: int

    def __post_init__(self) -> None:
        for name, value, size in (
            ("coarse_row", self.coarse_row, COARSE_SIZE),
            ("coarse_col", self.coarse_col, COARSE_SIZE),
            ("local_row", self.local_row, LOCAL_SIZE),
            ("local_col", self.local_col, LOCAL_SIZE),
        ):
            _check_int(name, value, 0, size - 1, SceneError)

    @property
    def fine(self) -> tuple[int, int]:
        return (
            self.coarse_row * LOCAL_SIZE + self.local_row,
            self.coarse_col * LOCAL_SIZE + self.local_col,
        )


def fine_to_cell(x: int, y: int) -> Cell:
    """Fine (x, y) -> (coarse, local) cell; lossless, inverse of ``Cell.fine``."""
    _check_int("x", x, 0, GRID_SIZE - 1, SceneError)
    _check_int("y", y, 0, GRID_SIZE - 1, SceneError)
    return Cell(x // LOCAL_SIZE, y // LOCAL_SIZE, x % LOCAL_SIZE, y % LOCAL_SIZE)


def _check_int(name: str, value: object, low: int, high: int, error: type[Exception]) -> None:
    if type(value) is int and low <= value <= high:
        return
    if isinstance(value, bool) or not isinstance(value, int):
        raise error(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    if not low <= value <= high:
        raise error(f"{name} must be in [{low}, {high}], got {value}")


# ---------------------------------------------------------------------------------------------
# Scenes


@dataclass(frozen=True)
class SceneObject:
    """An object on the table: its colour and shape, the fine cell of its centre, its height and its
    yaw (``YAW_BINS`` bins of ``YAW_DEGREES``; 0, the shape's reference pose, by default)."""

    color: str
    shape: str
    x: int
    y: int
    height: int
    yaw: int = 0

    def __post_init__(self) -> None:
        if self.color not in COLORS:
            raise SceneError(f"unknown colour {self.color!r}; allowed: {', '.join(COLORS)}")
        if self.shape not in KNOWN_SHAPES:
            raise SceneError(f"unknown shape {self.shape!r}; allowed: {', '.join(KNOWN_SHAPES)}")
        _check_int("x", self.x, 0, GRID_SIZE - 1, SceneError)
        _check_int("y", self.y, 0, GRID_SIZE - 1, SceneError)
        _check_int(f"height of the {self.name}", self.height, MIN_HEIGHT, MAX_HEIGHT, SceneError)
        if type(self.yaw) is not int or not 0 <= self.yaw < YAW_BINS:
            _check_int(f"yaw of the {self.name} (bins of {YAW_DEGREES} degrees)", self.yaw, 0, YAW_BINS - 1, SceneError)
        period = YAW_PERIODS[self.shape]
        if canonical_yaw(self.shape, self.yaw) != self.yaw:
            if period == 1:
                raise SceneError(f"yaw of the {self.name} must be 0 (it looks the same at any turn), got {self.yaw}")
            half = period // 2
            raise SceneError(
                f"yaw of the {self.name} must be within half its {period * YAW_DEGREES}-degree period of 0 "
                f"(bins 0-{half - 1} or {YAW_BINS - half}-{YAW_BINS - 1}), got {self.yaw}; "
                f"it is the same pose as {canonical_yaw(self.shape, self.yaw)}"
            )

    @property
    def degrees(self) -> int:
        """The yaw in degrees, counter-clockwise seen from above."""
        return self.yaw * YAW_DEGREES

    @property
    def name(self) -> str:
        return f"{self.color} {self.shape}"

    @property
    def key(self) -> str:
        """The published dataset's object key, e.g. ``red-cube``."""
        return f"{self.color}-{self.shape}"

    @property
    def cell(self) -> Cell:
        return fine_to_cell(self.x, self.y)

    @property
    def is_container(self) -> bool:
        return self.shape == CONTAINER

    @property
    def is_graspable(self) -> bool:
        return self.shape not in UNGRASPABLE

    def to_dict(self) -> dict[str, Any]:
        """The object as a scene's JSON writes it; ``yaw`` only where it is turned (not 0)."""
        data = {"color": self.color, "shape": self.shape, "x": self.x, "y": self.y, "height": self.height}
        return data | {"yaw": self.yaw} if self.yaw else data


@dataclass(frozen=True)
class Scene:
    """The objects on the table and the name of the profile that sampled them; ``held``, the index of
    the object between the closed fingers (a scene observed mid-episode; None: the gripper holds
    nothing), where the object's position is the grasp point under the hand. Any object may be held
    (a physics grasp can close on a container's wall)."""

    objects: tuple[SceneObject, ...]
    profile: str = "default"
    held: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        if not self.objects:
            raise SceneError("a scene needs at least one object")
        seen: set[tuple[str, str]] = set()
        for obj in self.objects:
            if not isinstance(obj, SceneObject):
                raise SceneError(f"scene objects must be SceneObject, got {type(obj).__name__}")
            if (obj.color, obj.shape) in seen:
                raise SceneError(f"two objects are both the {obj.name}; colour + shape must be unique")
            seen.add((obj.color, obj.shape))
        held = self.held
        index = isinstance(held, int) and not isinstance(held, bool)
        if held is not None and not (index and 0 <= held < len(self.objects)):
            raise SceneError(f"held must be an object's index in [0, {len(self.objects) - 1}], got {self.held!r}")

    def find(self, color: str, shape: str) -> int:
        for index, obj in enumerate(self.objects):
            if obj.color == color and obj.shape == shape:
                return index
        raise SceneError(f"the scene has no {color} {shape}")

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {"profile": self.profile, "objects": [obj.to_dict() for obj in self.objects]}
        return data if self.held is None else data | {"held": self.held}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(",", ":"))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scene:
        if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
            raise SceneError("a scene must be a mapping with an 'objects' list")
        objects = []
        for index, item in enumerate(data["objects"]):
            if not isinstance(item, dict):
                raise SceneError(f"object {index} must be a mapping, got {item!r}")
            missing = {"color", "shape", "x", "y", "height"} - item.keys()
            if missing:
                raise SceneError(f"object {index} lacks {', '.join(sorted(missing))}")
            values = (item["color"], item["shape"], item["x"], item["y"], item["height"], item.get("yaw", 0))
            objects.append(SceneObject(*values))
        return cls(tuple(objects), str(data.get("profile", "default")), data.get("held"))

    @classmethod
    def from_json(cls, text: str) -> Scene:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise SceneError(f"scene JSON does not parse: {error}") from None
        return cls.from_dict(data)


# ---------------------------------------------------------------------------------------------
# Actions and plans


_ACTION_RANGES = (
    ("x", GRID_SIZE - 1),
    ("y", GRID_SIZE - 1),
    ("z", MAX_Z),
    ("roll", MAX_ROTATION),
    ("pitch", MAX_ROTATION),
    ("yaw", MAX_ROTATION),
    ("gripper", 1),
)


@dataclass(frozen=True)
class Action:
    """One 7-D discrete action in fine-grid form.

    ``z`` is the gripper-tip height above the table (0-100 units); ``roll``, ``pitch``, ``yaw`` are
    bins of 3 degrees (0-120, degrees = bin * 3 - 180); ``gripper`` is 0 (closed) or 1 (open).
    """

    x: int
    y: int
    z: int
    roll: int
    pitch: int
    yaw: int
    gripper: int

    def __post_init__(self) -> None:
        values = (self.x, self.y, self.z, self.roll, self.pitch, self.yaw, self.gripper)
        # Fast path first: actions are built in the generator's hot loop.
        in_range = 0 <= self.x < GRID_SIZE and 0 <= self.y < GRID_SIZE and 0 <= self.z <= MAX_Z
        rotations = 0 <= self.roll <= MAX_ROTATION and 0 <= self.pitch <= MAX_ROTATION and 0 <= self.yaw <= MAX_ROTATION
        if all(type(v) is int for v in values) and in_range and rotations and 0 <= self.gripper <= 1:
            return
        for (name, high), value in zip(_ACTION_RANGES, values, strict=True):
            _check_int(name, value, 0, high, ActionError)

    @property
    def cell(self) -> Cell:
        return fine_to_cell(self.x, self.y)

    @classmethod
    def from_cell(cls, cell: Cell, z: int, roll: int, pitch: int, yaw: int, gripper: int) -> Action:
        x, y = cell.fine
        return cls(x, y, z, roll, pitch, yaw, gripper)

    def to_list(self) -> list[int]:
        return [self.x, self.y, self.z, self.roll, self.pitch, self.yaw, self.gripper]

    @classmethod
    def from_list(cls, values: list[int] | tuple[int, ...]) -> Action:
        if len(values) != 7:
            raise ActionError(f"an action has 7 values (x, y, z, roll, pitch, yaw, gripper), got {len(values)}")
        return cls(*values)


@dataclass(frozen=True)
class Plan:
    """A sequence of actions, with the reasoning that produced it (empty when there is none)."""

    actions: tuple[Action, ...]
    reasoning: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "actions", tuple(self.actions))

    def to_lists(self) -> list[list[int]]:
        return [action.to_list() for action in self.actions]


# Why a request cannot be done, in the order a reader checks them: no object fits a phrase, several
# fit and nothing tells them apart, the thing to move cannot be grasped, no task kind does this, a
# point off the table, a plan that would break a physical rule of its kind.
REFUSAL_REASONS = ("absent", "ambiguous", "not-graspable", "unsupported", "off-table", "unreachable")


@dataclass(frozen=True)
class Refusal:
    """The answer to a request that cannot be done: one of ``REFUSAL_REASONS``, the reasoning that
    led to it, and for ``ambiguous`` the objects that fit (so that a person can ask again)."""

    reason: str
    reasoning: str = ""
    candidates: tuple[SceneObject, ...] = ()

    def __post_init__(self) -> None:
        if self.reason not in REFUSAL_REASONS:
            raise ActionError(f"unknown refusal reason {self.reason!r}; allowed: {', '.join(REFUSAL_REASONS)}")
        object.__setattr__(self, "candidates", tuple(self.candidates))

    def to_dict(self) -> dict[str, Any]:
        return {
            "reason": self.reason,
            "candidates": [{"name": o.name, "x": o.x, "y": o.y, "height": o.height} for o in self.candidates],
        }


# ---------------------------------------------------------------------------------------------
# Sampling profiles


@dataclass(frozen=True)
class SceneProfile:
    """The constraints a scene is sampled under.

    ``paper`` is the paper's: centres at least 4 units apart, heights uniform in 1-30.
    ``default`` adds what a real parallel gripper needs: the open fingers fit between neighbours,
    footprints stay on the table, and heights suit a Panda's 5 cm fingers (see ``README``).
    """

    name: str
    min_objects: int = 4
    max_objects: int = 7
    object_heights: tuple[int, int] = (MIN_HEIGHT, MAX_HEIGHT)
    container_heights: tuple[int, int] = (MIN_HEIGHT, MAX_HEIGHT)
    min_center_distance: float = 4.0
    gripper_clearance: bool = False
    hand_clearance: bool = False
    margin: float = 1.0
    _distances: dict[tuple[str, str], float] = field(default_factory=dict, init=False, compare=False, repr=False)
    _tables: dict[str, Any] = field(default_factory=dict, init=False, compare=False, repr=False)

    def height_range(self, shape: str) -> tuple[int, int]:
        if shape == SORTER:
            return SORTER_HEIGHT, SORTER_HEIGHT
        if shape == SPONGE:
            return SPONGE_SIZE[2], SPONGE_SIZE[2]
        if shape in AREAS:
            return AREA_HEIGHT, AREA_HEIGHT
        return self.container_heights if shape == CONTAINER else self.object_heights

    def required_distance(self, shape_a: str, shape_b: str) -> float:
        """Least centre-to-centre distance between two objects of these shapes."""
        key = (shape_a, shape_b)
        cached = self._distances.get(key)
        if cached is not None:
            return cached
        distance = self.min_center_distance
        if self.gripper_clearance:
            # Either object may be grasped: its open fingers need room clear of the other footprint.
            a, b = SHAPE_GEOMETRY[shape_a], SHAPE_GEOMETRY[shape_b]
            reach_a = a.radius if shape_a in UNGRASPABLE else FINGER_REACH
            reach_b = b.radius if shape_b in UNGRASPABLE else FINGER_REACH
            distance = max(distance, max(reach_a + b.radius, reach_b + a.radius) + self.margin)
        self._distances[key] = distance
        return distance

    def position_range(self, shape: str) -> tuple[int, int]:
        """Allowed fine x (and y) for an object's centre: the whole grid, or the footprint on the table."""
        if not self.gripper_clearance:
            return 0, GRID_SIZE - 1
        edge = math.ceil(SHAPE_GEOMETRY[shape].radius)
        return edge, GRID_SIZE - 1 - edge

    def placement_tables(self) -> tuple[dict[tuple[str, str], float], dict[str, tuple[int, int]]]:
        """(squared least distance per shape pair, centre range per shape), computed once per profile."""
        if not self._tables:
            pairs = {(a, b): self.required_distance(a, b) ** 2 for a in KNOWN_SHAPES for b in KNOWN_SHAPES}
            self._tables["squared"] = pairs
            self._tables["ranges"] = {shape: self.position_range(shape) for shape in KNOWN_SHAPES}
        return self._tables["squared"], self._tables["ranges"]

    def hand_level(self, shape: str, height: int) -> float:
        """Height of the hand's underside when it works at an object: grasping it, or (a container)
        releasing the shortest object into it."""
        if shape == CONTAINER:
            return CONTAINER_FLOOR + 1 + grasp_height(self.object_heights[0]) + HAND_LIFT
        if shape == SORTER:
            return SORTER_HEIGHT + 1 + grasp_height(SORT_OBJECT_HEIGHTS[0]) + HAND_LIFT
        return grasp_height(height) + HAND_LIFT

    def hand_blocked(self, host: tuple[str, int, int, int], other: tuple[str, int, int, int]) -> bool:
        """Whether ``other`` (shape, height, x, y) stands in the way of the hand working at ``host``."""
        if not self.hand_clearance:
            return False
        host_shape, host_height, hx, hy = host
        shape, height, x, y = other
        if height <= self.hand_level(host_shape, host_height):
            return False
        reach = SHAPE_GEOMETRY[shape].radius + self.margin
        return abs(x - hx) < HAND_HALF_LENGTH + reach and abs(y - hy) < HAND_HALF_WIDTH + reach

    def conflict(self, a: tuple[str, int, int, int], b: tuple[str, int, int, int]) -> str:
        """Why two objects given as (shape, height, x, y) may not stand where they are ('' if they may)."""
        need = self.required_distance(a[0], b[0])
        if (a[2] - b[2]) ** 2 + (a[3] - b[3]) ** 2 < need * need:
            return f"{math.hypot(a[2] - b[2], a[3] - b[3]):.1f} apart, need {need:.1f}"
        if self.hand_blocked(a, b) or self.hand_blocked(b, a):
            return "too close for the hand above the fingers"
        return ""

    def violations(self, scene: Scene) -> list[str]:
        """Every way ``scene`` breaks this profile, as short messages (empty when it complies)."""
        problems = []
        count = len(scene.objects)
        if not self.min_objects <= count <= self.max_objects:
            problems.append(f"object-count: {count} objects, allowed [{self.min_objects}, {self.max_objects}]")
        for obj in scene.objects:
            low, high = self.height_range(obj.shape)
            if not low <= obj.height <= high:
                problems.append(f"height: the {obj.name} is {obj.height} tall, allowed [{low}, {high}]")
            low, high = self.position_range(obj.shape)
            if not (low <= obj.x <= high and low <= obj.y <= high):
                problems.append(f"edge: the {obj.name} at [{obj.x}, {obj.y}] must lie in [{low}, {high}]")
        for i, a in enumerate(scene.objects):
            for b in scene.objects[i + 1 :]:
                why = self.conflict((a.shape, a.height, a.x, a.y), (b.shape, b.height, b.x, b.y))
                if why:
                    problems.append(f"spacing: the {a.name} and the {b.name} are {why}")
        return problems

    def is_free(
        self, scene: Scene, x: int, y: int, shape: str, ignore: int | None = None, height: int | None = None
    ) -> bool:
        """Whether an object of ``shape`` (and ``height``; the ignored object's by default) could stand
        at (x, y) beside every object but ``ignore``."""
        low, high = self.position_range(shape)
        if not (low <= x <= high and low <= y <= high):
            return False
        if height is None:
            height = scene.objects[ignore].height if ignore is not None else self.object_heights[0]
        here = (shape, height, x, y)
        return not any(
            self.conflict(here, (o.shape, o.height, o.x, o.y)) for i, o in enumerate(scene.objects) if i != ignore
        )


PROFILES: dict[str, SceneProfile] = {
    "paper": SceneProfile("paper"),
    "default": SceneProfile(
        "default",
        object_heights=(3, MAX_HEIGHT),  # the fingers need 1 cm of object to hold
        container_heights=(4, 10),  # 2-5 cm deep: the hand must reach the floor
        gripper_clearance=True,
        hand_clearance=True,
    ),
}
# Crowded scenes for evaluation: the default profile's physical rules with 8-10 objects.
PROFILES["hard"] = replace(PROFILES["default"], name="hard", min_objects=8, max_objects=10)


def get_profile(name: str) -> SceneProfile:
    try:
        return PROFILES[name]
    except KeyError:
        raise SceneError(f"unknown profile {name!r}; allowed: {', '.join(PROFILES)}") from None


def draw_identities(rng: random.Random, shapes: list[str], profile: SceneProfile) -> list[tuple[str, str, int]]:
    """(colour, shape, height) for each of ``shapes`` in turn: a colour no earlier object of that
    shape has, a height in ``profile``'s range for the shape."""
    identities: list[tuple[str, str, int]] = []
    for shape in shapes:
        taken = {(color, other) for color, other, _ in identities}
        color = rng.choice([c for c in COLORS if (c, shape) not in taken])
        low, high = profile.height_range(shape)
        identities.append((color, shape, rng.randint(low, high)))
    return identities


def place_objects(
    rng: random.Random,
    identities: list[tuple[str, str, int]],
    profile: SceneProfile,
    attempts: int = 60,
    tries_per_object: int = 300,
) -> Scene:
    """Scatter objects given as (colour, shape, height) uniformly over the table under ``profile``.

    The objects keep their order in the returned scene. Raises ``ConstraintError`` when they do not fit.
    """
    # Discs of diameter ``required_distance`` around the centres cannot cover more than the densest
    # packing (0.907) of the square the centres may use, widened by one diameter.
    widest_shape = max((s for _, s, _ in identities), key=lambda s: SHAPE_GEOMETRY[s].radius)
    low, high = profile.position_range(widest_shape if widest_shape in UNGRASPABLE else "cube")
    widest = max(profile.required_distance(s, s) for _, s, _ in identities)
    area = round(0.907 * (high - low + widest) ** 2)
    needed = sum(math.pi * (profile.required_distance(s, s) / 2) ** 2 for _, s, _ in identities)
    if needed > area:
        raise ConstraintError(
            f"{len(identities)} objects need about {needed:.0f} square units at profile {profile.name!r}'s "
            f"spacing; the table has about {area}"
        )
    # Big footprints first: they are the hardest to fit.
    order = sorted(range(len(identities)), key=lambda i: -profile.required_distance(identities[i][1], CONTAINER))
    squared, ranges = profile.placement_tables()
    # The hand rule inlined (see ``SceneProfile.hand_blocked``): this loop is the generator's hottest.
    levels = [profile.hand_level(s, h) if profile.hand_clearance else math.inf for _, s, h in identities]
    reaches = [SHAPE_GEOMETRY[s].radius + profile.margin for _, s, _ in identities]
    draw = rng.random
    for _ in range(attempts):
        placed: list[tuple[int, int, str, int, float, float]] = []
        positions: dict[int, tuple[int, int]] = {}
        for index in order:
            _, shape, height = identities[index]
            level, reach = levels[index], reaches[index]
            low, high = ranges[shape]
            span = high - low + 1
            for _ in range(tries_per_object):
                # uniform integers from random() directly: several times faster than randint
                x, y = low + int(draw() * span), low + int(draw() * span)
                if all(
                    (x - px) ** 2 + (y - py) ** 2 >= squared[shape, ps]
                    and not (
                        height > p_level
                        and abs(x - px) < HAND_HALF_LENGTH + reach
                        and abs(y - py) < HAND_HALF_WIDTH + reach
                    )
                    and not (
                        p_height > level
                        and abs(x - px) < HAND_HALF_LENGTH + p_reach
                        and abs(y - py) < HAND_HALF_WIDTH + p_reach
                    )
                    for px, py, ps, p_height, p_level, p_reach in placed
                ):
                    placed.append((x, y, shape, height, level, reach))
                    positions[index] = (x, y)
                    break
            else:
                break
        if len(positions) == len(identities):
            objects = tuple(
                SceneObject(color, shape, positions[i][0], positions[i][1], height)
                for i, (color, shape, height) in enumerate(identities)
            )
            return Scene(objects, profile.name)
    raise ConstraintError(
        f"could not place {len(identities)} objects under profile {profile.name!r} after {attempts} attempts"
    )
