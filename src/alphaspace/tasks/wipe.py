"""wipe: wipe an area of the table with a sponge (EB-Manipulation's ``wipe_table``: "Wipe the left
area.").

The scene holds a sponge (``world.SPONGE``, at a yaw of its own below its half-turn period) and one
or two flat areas (``world.AREAS``: a rectangle,
a disc, a star or a triangle); EB's own scenes hold the sponge and two areas of one outline, told
apart only by where they are. The instruction names the area alone: the sponge is the kind's tool
(``TaskKind.tool``), the source the instruction never names. The target area holds
``world.DIRT_SPOTS`` dirt spots (``shapes.dirt_spots``); the wipe succeeds when at most
``world.DIRT_LEFT`` of them remain, as EB counts it. Both judges remove a spot when the sponge's
underside passes over it in contact with the table (``shapes.wiped``), and each step's feedback
lists the spots it removed.

The compact prompt writes an area's two ends after its line (``lines.end_line``: the farthest
points of its outline ahead of its centre along its axis and behind it, ``world.area_ends``). The
plan has seven steps (``WIPE_SCHEMA``): over the sponge at the safe height, turned to the grasp
yaw, down, close, lift; over one end of the area at the sweep yaw, down to contact (the grasp
height: the sponge's underside is on the table there, as it was when grasped), and drag to the
other end at that height; the gripper never opens again. The grasp yaw closes the fingers across
the sponge's short side: ``90 + the sponge's yaw``; the sweep yaw turns its long side across the
area's axis: ``90 + the area's yaw`` (each less a full turn past 119, as a sort's yaws). The
sponge turns with the hand, so the sweep yaw does not depend on how the sponge lay. One pass
through the centre covers the whole rectangle (30 x 12, as wide as the sponge is long), and 78% of
the disc, 84% of the triangle and all but the two side points of the star (the least, the disc,
leaves about 11 of the 50 spots, 20 at worst on ``wipe-300``), so every outline takes one pass and
seven steps; EB's own plans also take one drag.

The reasoning quotes the tallest object, the sponge (``Source:``), the area (resolved from the
instruction's phrase like any target), the two ends (``Start:``, ``End:``: the grounded grammar
lets them quote only the ends of the area it named, one each), then the grasp and safe heights and
the grasp and sweep yaws.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any, ClassVar

from alphaspace.errors import ConstraintError, TaskError
from alphaspace.lines import compact_line, compact_order, end_line
from alphaspace.shapes import area_polygon
from alphaspace.tasks.kinds import TaskKind, register
from alphaspace.tasks.pick_place import height_lines, role_lines
from alphaspace.tasks.schema import Facts, PlanSchema, StepSpec
from alphaspace.tasks.sort import turn
from alphaspace.world import (
    AREA_END,
    AREAS,
    CLOSED,
    DEFAULT_ORIENTATION,
    DIRT_LEFT,
    DIRT_SPOTS,
    GRASPABLE_SHAPES,
    GRID_SIZE,
    HAND_HALF_LENGTH,
    HAND_HALF_WIDTH,
    HAND_LIFT,
    OPEN,
    SHAPE_GEOMETRY,
    SPONGE,
    SPONGE_SIZE,
    YAW_PERIODS,
    Action,
    Plan,
    Scene,
    SceneObject,
    area_ends,
    canonical_yaw,
    draw_identities,
    grasp_height,
    place_objects,
)

if TYPE_CHECKING:
    from alphaspace.tasks import Task

GRASP, SWEEP = "grasp yaw", "sweep yaw"
FINGER_THICKNESS = 5.3  # a closed finger's outer face beyond the object it holds (the kinematic judge's)
END_REACH = 24  # the farthest (|dx| + |dy|) an area's end lies from its centre: 15 units turned, rounded up


def yaw_line(label: str, yaw: int) -> tuple[str, int]:
    """A reasoning's yaw line (``Sweep yaw = 90 + 5 = 95``) and its value, from the yaw of the
    object it turns to as its line writes it (``sort.turn``)."""
    total, value = turn(yaw)
    return f"{label} yaw = {total} = {value}", value


def sweep_line(area_yaw: int) -> tuple[str, int]:
    """The sweep-yaw line and its value, from the area's yaw."""
    return yaw_line("Sweep", area_yaw)


def grasp_line(sponge_yaw: int) -> tuple[str, int]:
    """The grasp-yaw line and its value, from the sponge's yaw."""
    return yaw_line("Grasp", sponge_yaw)


def wipe_values(chosen: Mapping[str, Facts | None], tallest: Facts) -> tuple[list[str], tuple[int, ...]]:
    """The wipe's value lines from the quoted lines' facts: the grasp and safe heights of the pick
    and place (from the sponge's height and the tallest's), then the grasp yaw from the sponge's
    and the sweep yaw from the area's."""
    sponge, area = chosen["source"], chosen["target"]
    assert sponge is not None and area is not None
    lines, (grasp_z, safe_z, _) = height_lines(sponge.height, tallest.height, "table", 0)
    (grasp, grasp_yaw), (sweep, sweep_yaw) = grasp_line(sponge.yaw), sweep_line(area.yaw)
    return [*lines[:2], grasp, sweep], (grasp_z, safe_z, grasp_yaw, sweep_yaw)


def end_picks(role: str, chosen: Mapping[str, Facts | None], line: Facts) -> bool:
    """The ``Start`` and ``End`` lines quote an end of the area the target quoted: an end line of
    its colour and yaw, within ``END_REACH`` of its centre."""
    area = chosen.get("target")
    if area is None or line.shape != AREA_END or line.color != area.color or line.yaw != area.yaw:
        return False
    return abs(line.x - area.x) + abs(line.y - area.y) <= END_REACH


WIPE_SCHEMA = PlanSchema(
    "wipe",
    (
        StepSpec("source", "safe", OPEN, yaw=GRASP),
        StepSpec("source", "grasp", OPEN, yaw=GRASP),
        StepSpec("source", "grasp", CLOSED, yaw=GRASP),
        StepSpec("source", "safe", CLOSED, yaw=GRASP),
        StepSpec("start", "safe", CLOSED, yaw=SWEEP),
        StepSpec("start", "grasp", CLOSED, yaw=SWEEP),
        StepSpec("end", "grasp", CLOSED, yaw=SWEEP),
    ),
    ("grasp", "safe", GRASP, SWEEP),
    roles=("source", "target", "start", "end"),
    values=wipe_values,
    features=("start", "end"),
    picks=end_picks,
    tool=SPONGE,
)


class Wipe(TaskKind):
    name = "wipe"
    order = 4
    target = "area"
    tool = SPONGE
    own_scenes = True  # the sponge, the tool, is no graspable shape the generic samplers draw
    fewest_objects = 3  # EB's scene: the sponge and two areas
    check_name = "area_wiped"
    schema = WIPE_SCHEMA
    summary = "wipe an area of the table with the sponge"
    frames: ClassVar[dict[str, str]] = {
        # EB-Manipulation's wording
        "wipe": "wipe {target}",
        "wipe-clean": "wipe {target} clean",
        "clean": "clean {target}",
        "scrub": "scrub {target}",
        "wipe-down": "wipe down {target}",
        "give-wipe": "give {target} a wipe",
        # held out
        "mop": "mop {target}",
        "swab": "swab {target}",
        "clean-up": "clean up {target}",
        # natural: a goal stated, or the area named first and then called "it"
        "goal-needs": "{target} needs wiping",
        "dirty-it": "{target} is dirty. Wipe it",
        # natural, held out
        "goal-should-clean": "{target} should be clean",
        "see-it-clean": "see {target}? Clean it",
    }
    held_out_frames = frozenset({"mop", "swab", "clean-up", "goal-should-clean", "see-it-clean"})
    natural_frames = frozenset({"goal-needs", "dirty-it", "goal-should-clean", "see-it-clean"})
    eb_frame = "wipe"
    eb_source_group = "area"  # what EB's scenes name the target among: "Wipe the left area."

    def spatial_source_group(self, rng: random.Random, shape: str) -> str:
        """An EB-like scene names its area among the areas ("the left area") or its outline's."""
        return rng.choice(("area", shape))

    def takes(self, obj: SceneObject) -> bool:
        return obj.shape in AREAS

    def check_target(self, scene: Scene, task: Task) -> None:
        count = len(scene.objects)
        if task.target is None or not 0 <= task.target < count or task.target == task.source:
            raise TaskError(f"target index {task.target!r} must be another object in [0, {count - 1}]")
        area, sponge = scene.objects[task.target], scene.objects[task.source]
        if area.shape not in AREAS:
            raise TaskError(f"a {self.name} target must be an area ({', '.join(AREAS)}), got the {area.name}")
        if sponge.shape != SPONGE:
            raise TaskError(f"a {self.name} wipes with the {SPONGE}, not the {sponge.name}")
        xs, ys = zip(*area_polygon(area), strict=True)
        if min(xs) < -0.5 or min(ys) < -0.5 or max(xs) > GRID_SIZE - 0.5 or max(ys) > GRID_SIZE - 0.5:
            raise TaskError(
                f"the {area.name} reaches off the table: its outline spans x {min(xs):.0f} to {max(xs):.0f} and "
                f"y {min(ys):.0f} to {max(ys):.0f}, the table 0 to {GRID_SIZE - 1}"
            )

    def target_shape(self, rng: random.Random, graspable: list[str]) -> str | None:
        return rng.choice(AREAS)

    def destination(self, scene: Scene, task: Task) -> tuple[int, int]:
        assert task.target is not None
        return area_ends(scene.objects[task.target])[1]

    def plan(self, scene: Scene, task: Task) -> Plan:
        """Grasp the sponge, lower it at the area's first end at the sweep yaw, drag it to the other."""
        assert task.target is not None
        sponge, area = scene.objects[task.source], scene.objects[task.target]
        start, end = area_ends(area)
        tallest = scene.objects[compact_order(scene)[0]]
        heights, (grasp_z, safe_z, _) = height_lines(sponge.height, tallest.height, "table", 0)
        (grasp, grasp_yaw), (sweep, sweep_yaw) = grasp_line(sponge.yaw), sweep_line(area.yaw)
        lines = [f"Tallest: {compact_line(tallest)}"]
        lines += role_lines(scene, task, "Source", task.source, task.source_ref)
        lines += role_lines(scene, task, "Target", task.target, task.target_ref, exclude=task.source)
        lines += [f"Start: {end_line(area, start)}", f"End: {end_line(area, end)}", *heights[:2], grasp, sweep]
        roll, pitch, _ = DEFAULT_ORIENTATION
        at = {"source": (sponge.x, sponge.y), "start": start, "end": end}
        z = {"grasp": grasp_z, "safe": safe_z}
        yaw = {GRASP: grasp_yaw, SWEEP: sweep_yaw}
        actions = tuple(
            Action(*at[step.at], z[step.z], roll, pitch, yaw[step.yaw or GRASP], step.gripper)
            for step in self.schema.steps
        )
        return Plan(actions, "\n".join(lines))

    def violations(self, scene: Scene, task: Task, plan: Any) -> list[tuple[str, str]]:
        """The wipe's physical rules, as ``validate`` reports them: the step count and gripper
        values (``TaskKind.violations``); steps 1-4 at the sponge (``wrong-object``), grasped
        where the fingers hold it (``grasp-height``) and carried clear of every object but the
        areas (``transport-height``) at the grasp yaw (``grasp-yaw``); steps 5-7 from one end of the
        area to the other
        (``wrong-sweep``), lowered there to the grasp height and dragged at it (``sweep-height``:
        held above it, the sponge wipes nothing), turned to the sweep yaw (``sweep-yaw``)."""
        problems = super().violations(scene, task, plan)
        if problems and problems[0][0] == "steps":
            return problems
        assert task.target is not None
        actions = plan.actions
        sponge, area = scene.objects[task.source], scene.objects[task.target]
        if any((a.x, a.y) != (sponge.x, sponge.y) for a in actions[:4]):
            problems.append(("wrong-object", f"steps 1-4 must be at the {sponge.name} [{sponge.x}, {sponge.y}]"))
        grasp_z = actions[2].z
        if not min(1, sponge.height - 1) <= grasp_z <= sponge.height - 1 or actions[1].z != grasp_z:
            problems.append(("grasp-height", f"grasp Z {grasp_z} must be in [1, {sponge.height - 1}]"))
        tallest = max(
            (o.height for i, o in enumerate(scene.objects) if i != task.source and o.shape not in AREAS), default=0
        )
        if min(actions[3].z, actions[4].z) - grasp_z <= tallest:
            problems.append(("transport-height", f"the sponge's carry does not clear the tallest object {tallest}"))
        ends = area_ends(area)
        sweep = ((actions[5].x, actions[5].y), (actions[6].x, actions[6].y))
        if sweep not in (ends, ends[::-1]) or (actions[4].x, actions[4].y) != sweep[0]:
            problems.append(
                ("wrong-sweep", f"steps 5-7 must go from one end of the {area.name} {list(ends)} to the other")
            )
        if actions[5].z != grasp_z or actions[6].z != grasp_z:
            problems.append(("sweep-height", f"the sweep must be at the grasp Z {grasp_z}, where the sponge touches"))
        _, grasp_yaw = grasp_line(sponge.yaw)
        if any(a.yaw != grasp_yaw for a in actions[:4]):
            problems.append(("grasp-yaw", f"steps 1-4 must close across the {sponge.name}: yaw {grasp_yaw}"))
        _, yaw = sweep_line(area.yaw)
        if any(a.yaw != yaw for a in actions[4:]):
            problems.append(("sweep-yaw", f"steps 5-7 must turn the sponge across the {area.name}: yaw {yaw}"))
        return problems

    def success(self, scene: Scene, task: Task, poses: Sequence[Any], trajectory: Sequence[Any] = ()) -> Any:
        """At most ``DIRT_LEFT`` of the area's ``DIRT_SPOTS`` remain: the spots the steps' feedback
        says the sponge wiped (``StepFeedback.wiped``) are gone."""
        assert task.target is not None
        area = scene.objects[task.target]
        gone = len(set().union(*(getattr(step, "wiped", ()) for step in trajectory)))
        left = DIRT_SPOTS - gone
        if left > DIRT_LEFT:
            return False, f"{left} of the {DIRT_SPOTS} spots remain on the {area.name} (at most {DIRT_LEFT} may)"
        return True, f"the {SPONGE} wiped {gone} of the {DIRT_SPOTS} spots off the {area.name}"

    def achieved(self, scene: Scene, task: Task) -> str:
        assert task.target is not None
        return f"the {SPONGE} wiped the {scene.objects[task.target].name}"

    def sample(
        self,
        rng: random.Random,
        profile: Any,
        spatial: bool = False,
        attempts: int = 200,
    ) -> tuple[Scene, int, int] | None:
        """A wipe scene and its (sponge, area) indices: the sponge and two areas of one outline
        (``spatial``: EB's scene, nothing else), or the sponge, one or two areas of any outlines and
        graspable distractors up to the profile's count. The sponge and the areas turned by random
        yaws below their periods; drawn again until the hand, turned to grasp the sponge, strikes
        nothing (``grasp_blocked``) and the sweep of the target area is clear of every object
        (``sweep_blocked``). None where no scene fits."""
        for _ in range(attempts):
            if spatial:
                outline = rng.choice(AREAS)
                shapes = [SPONGE, outline, outline]
            else:
                areas = [rng.choice(AREAS) for _ in range(rng.choice((1, 2)))]
                count = rng.randint(max(profile.min_objects, 3) - 1, profile.max_objects - 2)
                others = [rng.choice(GRASPABLE_SHAPES) for _ in range(max(0, count - len(areas)))]
                shapes = [SPONGE, *areas, *others[:3]]
            identities = draw_identities(rng, shapes, profile)
            order = list(range(len(shapes)))
            rng.shuffle(order)
            try:
                placed = place_objects(rng, [identities[i] for i in order], profile)
            except ConstraintError:
                continue
            objects = [
                replace(obj, yaw=canonical_yaw(obj.shape, rng.randrange(YAW_PERIODS[obj.shape])))
                if obj.shape in (SPONGE, *AREAS)
                else obj
                for obj in placed.objects
            ]
            scene = Scene(tuple(objects), placed.profile)
            sponge = order.index(0)
            area = order.index(rng.choice([k for k, shape in enumerate(shapes) if shape in AREAS]))
            if grasp_blocked(scene, sponge) is None and sweep_blocked(scene, sponge, area) is None:
                return scene, sponge, area
        return None


def sweep_blocked(scene: Scene, sponge: int, area: int) -> SceneObject | None:
    """The first object the wipe's sweep of ``area`` would strike, or None: sampled every unit from
    one end to the other, the closed fingers and the sponge (``SPONGE_SIZE`` and the fingers'
    thickness along the sweep, the sponge's length across it) meet every object but the areas, and
    the hand above them (``HAND_HALF_LENGTH`` by ``HAND_HALF_WIDTH``, ``HAND_LIFT`` over the
    fingertips) every object taller than its underside; each object a disc of its radius and a
    unit of margin."""
    held, target = scene.objects[sponge], scene.objects[area]
    (x0, y0), (x1, y1) = area_ends(target)
    angle = math.radians(target.degrees)
    u, v = (math.cos(angle), math.sin(angle)), (-math.sin(angle), math.cos(angle))
    hand_level = grasp_height(held.height) + HAND_LIFT
    fingers = (SPONGE_SIZE[0] / 2 + FINGER_THICKNESS, SPONGE_SIZE[1] / 2)
    hand = (HAND_HALF_LENGTH, HAND_HALF_WIDTH)
    samples = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0)))
    for k, obj in enumerate(scene.objects):
        if k in (sponge, area) or obj.shape in AREAS:
            continue
        reach = SHAPE_GEOMETRY[obj.shape].radius + 1.0
        boxes = [fingers] + ([hand] if obj.height > hand_level else [])
        for j in range(samples + 1):
            t = j / samples
            cx, cy = x0 + (x1 - x0) * t, y0 + (y1 - y0) * t
            dx, dy = obj.x - cx, obj.y - cy
            along, across = abs(dx * u[0] + dy * u[1]), abs(dx * v[0] + dy * v[1])
            if any(_box_meets_disc(half_u, half_v, along, across, reach) for half_u, half_v in boxes):
                return obj
    return None


def grasp_blocked(scene: Scene, sponge: int) -> SceneObject | None:
    """The first object taller than the hand's underside that the hand, turned to the grasp yaw
    over the sponge, would meet (``HAND_HALF_LENGTH`` by ``HAND_HALF_WIDTH``, each object a disc
    of its radius and a unit of margin), or None. The open fingers' reach is the profile's rule at
    any turn (a disc about the sponge)."""
    held = scene.objects[sponge]
    angle = math.radians(held.degrees)
    u, v = (math.cos(angle), math.sin(angle)), (-math.sin(angle), math.cos(angle))
    level = grasp_height(held.height) + HAND_LIFT
    for k, obj in enumerate(scene.objects):
        if k == sponge or obj.shape in AREAS or obj.height <= level:
            continue
        dx, dy = obj.x - held.x, obj.y - held.y
        along, across = abs(dx * u[0] + dy * u[1]), abs(dx * v[0] + dy * v[1])
        if _box_meets_disc(HAND_HALF_LENGTH, HAND_HALF_WIDTH, along, across, SHAPE_GEOMETRY[obj.shape].radius + 1.0):
            return obj
    return None


def _box_meets_disc(half_u: float, half_v: float, along: float, across: float, radius: float) -> bool:
    """Whether a disc at (along, across) from a box's centre, in its frame, meets the box."""
    du, dv = max(0.0, along - half_u), max(0.0, across - half_v)
    return du * du + dv * dv < radius * radius


WIPE = register(Wipe())
