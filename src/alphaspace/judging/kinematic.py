"""A kinematic checker with the same interface as ``sim.execute``: geometry rules only, no physics
and no simulator (it imports neither MuJoCo nor ``alphaspace.sim``).

It is a quick filter (a plan in about 10 ms, against about 0.3 s in physics). The hand is modelled
as the simulator's Panda is built, in grid units: two fingers 2.1 units wide across the closing axis
that span ``FINGER_GAP`` to ``FINGER_REACH`` from the grasp centre along it when open (from the held
object's half-width to 5.3 units beyond it when closed), and a hand body 9.3 units above the
fingertips, 41.6 units along the closing axis and 12.6 across. Only top-down grasps (roll 0, pitch
60) are modelled, at any yaw: the fingers and the hand are rectangles turned with the action's yaw
(the closing axis along table x at yaw 90, the default), turned on the way from one yaw to the next
by the shorter way round, and a held object turns with them; other orientations are reported
unreachable.

Footprints are the circles of ``world.SHAPE_GEOMETRY``, the same at any yaw, and so is the width a
grasp closes on; containers are square rings whose walls turn with the container's yaw. A shape
sorter is a square box of walls (``SORTER_WALL`` thick, as tall as the sorter) under its lid, turned
by its yaw; from outside, the hand, the fingers and a held object meet it as one solid square block
as tall as the sorter, holes and all: the oracle lets go above the lid, and no finger or held object
is lowered into a hole (one that tries stops on the lid).

Rules: a move is sampled every half unit (of the tip's path, and of the hand's end's arc when it
turns) and stops before the fingers, the hand or the held object would enter another object (or the
held object the table); a close grasps the graspable object between the fingers whose top is above
the fingertips; an open lets the held object fall straight down onto what is under its centre: the
container's floor, an object's top (it stays there when the drop is at most ``MAX_STACK_DROP`` and
its centre is over the top, else it topples onto the table) or the table. Over a shape sorter (its
centre inside the sorter's square), the object drops through a hole when its outline, at its body
origin and yaw as held at that moment, lies wholly inside the hole's (``shapes.fits_through``; any
hole, not only its shape's), and lands inside the sorter on the table (or on what stands under the
hole); else it jams and rests on the lid, at any drop, and the step's feedback says how far from its
own hole's yaw and cell it was (in the terms a scene writes: ``world.canonical_pose``). The drop
itself is not modelled: an object that fits falls straight, never catching an edge.

A wipe's areas (``world.AREAS``) are patches flush with the table: nothing collides with them and
nothing lands on them (a dropped object falls through to the table); only a disturbance moves
one, and the target's dirt spots with it. The sponge is grasped like any object (its footprint a
circle too; held at the grasp height its underside is on the table, and a drag there does not enter
the table). In a wipe, at every sample of a move that carries the sponge, its underside (centred on
the tip, turned with the hand: 0 degrees at the default yaw) wipes the target area's dirt spots it
covers (``shapes.wiped``: none while it is more than ``world.CONTACT_TOLERANCE`` above the table);
the step's feedback lists the spots it wiped first (``StepFeedback.wiped``) and its message says
how many ("Wiped 23 dirt spots.", as the physics judge says it).

``KinematicEpisode`` runs a plan a step at a time (``judging.outcome.SteppedEpisode``; between a
closed loop's plans ``withdraw`` lifts the tip as the physics judge withdraws its tool) and
``kinematic_execute`` runs it whole; its ``slip`` and ``move_object`` are the hooks
``judging.disturbances`` acts through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from alphaspace.judging.outcome import (
    COLLIDED,
    DROPPED,
    EMPTY_GRASP,
    UNREACHABLE,
    Observation,
    Outcome,
    StepFeedback,
    observed_object,
    plan_steps,
    read_step,
    skipped,
    step_values,
)
from alphaspace.shapes import Point, dirt_spots, fits_through, wiped
from alphaspace.tasks import Task
from alphaspace.tasks.conditions import ROBOT, TABLE, ObjectPose
from alphaspace.tasks.kinds import judge
from alphaspace.world import (
    AREAS,
    CLOSED,
    CONTAINER,
    CONTAINER_FLOOR,
    CONTAINER_WALL,
    DEFAULT_ORIENTATION,
    FINGER_REACH,
    GRIPPER_OPENING,
    HAND_HALF_LENGTH,
    HAND_HALF_WIDTH,
    SHAPE_GEOMETRY,
    SORTABLE_SHAPES,
    SORTER,
    SORTER_LID,
    SPONGE,
    START_POSE,
    YAW_DEGREES,
    YAW_PERIODS,
    Hole,
    Plan,
    Scene,
    canonical_pose,
    sorter_holes,
)

FINGER_GAP = GRIPPER_OPENING / 2  # the open pads' inner faces
FINGER_HALF_WIDTH = 2.1  # across the closing axis
FINGER_THICKNESS = 5.3  # a closed finger's outer face beyond the object it holds
FINGER_LENGTH = 9.3  # fingertips to the hand's underside
CENTRING_TOLERANCE = 1.5  # across the closing axis, the object's centre within this of the pads' centre
MAX_STACK_DROP = 3.0
SAMPLE_STEP = 0.5
WITHDRAW_HEIGHT = 20.0  # units the tip lifts after a plan: the physics judge's 10 cm
# An action's rotation bins are 3 degrees; at DEFAULT_ORIENTATION's yaw bin the closing axis is the
# table's x, and the hand's turn from there is (bin - UNTURNED_YAW) * 3 degrees, counter-clockwise.
ACTION_DEGREES_PER_BIN = 3
UNTURNED_YAW = DEFAULT_ORIENTATION[2]

# A rectangle as (cos, sin, u0, u1, v0, v1): its sides run along the axes of a frame turned by that
# angle about the table's origin, and it spans [u0, u1] x [v0, v1] in that frame. Turning about the
# origin (not the rectangle's centre) keeps unturned geometry's arithmetic exactly the table frame's.
Box = tuple[float, float, float, float, float, float]


def _rotation(degrees: float) -> tuple[float, float]:
    """(cos, sin) of a turn counter-clockwise; exactly (1, 0) for none."""
    radians = math.radians(degrees % 360)
    return math.cos(radians), math.sin(radians)


def _into(rotation: tuple[float, float], x: float, y: float) -> tuple[float, float]:
    """A table point in the frame turned by ``rotation``."""
    cos, sin = rotation
    return cos * x + sin * y, cos * y - sin * x


def _out_of(rotation: tuple[float, float], u: float, v: float) -> tuple[float, float]:
    """A point of the frame turned by ``rotation`` in the table frame."""
    cos, sin = rotation
    return cos * u - sin * v, sin * u + cos * v


@dataclass
class _Body:
    shape: str
    height: int
    x: float
    y: float
    bottom: float
    yaw: float = 0.0  # degrees, counter-clockwise
    upright: bool = True
    resting_on: str | int = TABLE

    @property
    def top(self) -> float:
        return self.bottom + self.height

    @property
    def radius(self) -> float:
        return SHAPE_GEOMETRY[self.shape].radius


def _box_circle_overlap(box: Box, cx: float, cy: float, r: float) -> bool:
    cos, sin, x0, x1, y0, y1 = box
    u, v = cos * cx + sin * cy, cos * cy - sin * cx  # _into, inlined: the checker's hottest line
    nearest_u, nearest_v = min(max(u, x0), x1), min(max(v, y0), y1)
    return (u - nearest_u) ** 2 + (v - nearest_v) ** 2 < r * r


def _corners(box: Box) -> list[tuple[float, float]]:
    cos, sin, u0, u1, v0, v1 = box
    return [_out_of((cos, sin), u, v) for u in (u0, u1) for v in (v0, v1)]


def _boxes_overlap(a: Box, b: Box) -> bool:
    """Whether two rectangles share more than an edge: side by side in a common frame, else by the
    separating axis test on both frames' axes."""
    if a[:2] == b[:2]:
        return a[2] < b[3] and b[2] < a[3] and a[4] < b[5] and b[4] < a[5]
    corners_a, corners_b = _corners(a), _corners(b)
    for cos, sin in (a[:2], b[:2]):
        for axis_x, axis_y in ((cos, sin), (-sin, cos)):
            along_a = [axis_x * x + axis_y * y for x, y in corners_a]
            along_b = [axis_x * x + axis_y * y for x, y in corners_b]
            if max(along_a) <= min(along_b) or max(along_b) <= min(along_a):
                return False
    return True


class KinematicWorld:
    """The bodies and the hand of one kinematic episode. ``turn`` is the hand's yaw from the default
    grasp (degrees, counter-clockwise). ``dirt_area``: the index of a wipe's target area, whose dirt
    spots (``spots``) a held sponge wipes; ``wiped`` holds the indices of those gone."""

    def __init__(self, scene: Scene, dirt_area: int | None = None) -> None:
        self.scene = scene
        self.bodies = [_Body(o.shape, o.height, float(o.x), float(o.y), 0.0, float(o.degrees)) for o in scene.objects]
        self.solid = [index for index, obj in enumerate(scene.objects) if obj.shape not in AREAS]  # areas are flush
        self.dirt_area = dirt_area
        self.spots: list[Point] = [] if dirt_area is None else list(dirt_spots(scene.objects[dirt_area]))
        self.wiped: set[int] = set()
        self.tip = [float(START_POSE[0]), float(START_POSE[1]), float(START_POSE[2])]
        self.turn = 0.0
        self.open = True
        self.held: int | None = None
        self.hang = 0.0
        self.held_yaw = 0.0  # the held body's yaw less the hand's turn

    def _blocked(self, x: float, y: float, z: float, rotation: tuple[float, float]) -> int | str | None:
        """What the hand, fingers or held object would be inside with the tip at (x, y, z) and the
        hand turned by ``rotation``."""
        held = self.held
        inner = (
            FINGER_GAP
            if self.open
            else (SHAPE_GEOMETRY[self.bodies[held].shape].width / 2 if held is not None else 0.0)
        )
        outer = FINGER_REACH if self.open else inner + FINGER_THICKNESS
        lowest = z if held is None else z - self.hang  # the lowest point of the fingers or the load
        u, v = _into(rotation, x, y)
        cos, sin = rotation
        fingers: list[Box] = []
        for sign in (-1, 1):
            near, far = sorted((u + sign * inner, u + sign * outer))
            fingers.append((cos, sin, near, far, v - FINGER_HALF_WIDTH, v + FINGER_HALF_WIDTH))
        hand = (cos, sin, u - HAND_HALF_LENGTH, u + HAND_HALF_LENGTH, v - HAND_HALF_WIDTH, v + HAND_HALF_WIDTH)
        for index in self.solid:
            body = self.bodies[index]
            if index == held or lowest >= body.top:
                continue  # everything that moves is above this body
            parts = _solid_parts(body)
            for part in parts:
                top = body.top
                for finger in fingers:
                    if z < top and _hits(body, part, finger):
                        return index
                if z + FINGER_LENGTH < top and _hits(body, part, hand):
                    return index
            if held is not None and z - self.hang < body.top:
                radius = self.bodies[held].radius
                for part in parts:
                    if part is None and math.hypot(body.x - x, body.y - y) < body.radius + radius:
                        return index
                    if part is not None and _box_circle_overlap(part, x, y, radius):
                        return index
        if held is not None and z - self.hang < 0:
            return TABLE
        return None

    def move(self, x: float, y: float, z: float, degrees: float = 0.0) -> str | int | None:
        """Move the tip to (x, y, z) with the hand turned ``degrees``; what stopped it, or None."""
        start, start_turn = self.tip, self.turn
        swing = (degrees - start_turn + 180) % 360 - 180  # the shorter way round
        length = math.dist(start, (x, y, z))
        arc = HAND_HALF_LENGTH * math.radians(abs(swing))
        samples = max(1, math.ceil(length / SAMPLE_STEP), math.ceil(arc / SAMPLE_STEP))
        rotation = _rotation(start_turn)
        already = self._blocked(start[0], start[1], start[2], rotation)
        for k in range(1, samples + 1):
            t = k / samples
            point = [start[i] + t * ((x, y, z)[i] - start[i]) for i in range(3)]
            turned = start_turn + t * swing
            if swing:
                rotation = _rotation(turned)
            hit = self._blocked(point[0], point[1], point[2], rotation)
            if hit is not None and hit != already:
                return hit
            self.tip, self.turn = point, turned
            if self.held is not None:
                body = self.bodies[self.held]
                body.x, body.y, body.bottom = point[0], point[1], point[2] - self.hang
                body.yaw = self.held_yaw + turned
                if self.spots and body.shape == SPONGE:
                    self.wiped |= wiped(self.spots, body.x, body.y, body.yaw, body.bottom)
        return None

    def close(self) -> str:
        self.open = False
        x, y, z = self.tip
        rotation = _rotation(self.turn)
        tip_u, tip_v = _into(rotation, x, y)
        for index, body in enumerate(self.bodies):
            width = SHAPE_GEOMETRY[body.shape].width
            if not self.scene.objects[index].is_graspable or not body.upright:
                continue
            u, v = _into(rotation, body.x, body.y)
            between = abs(u - tip_u) <= (GRIPPER_OPENING - width) / 2 and abs(v - tip_v) <= CENTRING_TOLERANCE
            if between and body.bottom <= z < body.top - 0.5:
                self.held, self.hang, self.held_yaw = index, z - body.bottom, body.yaw - self.turn
                body.x, body.y = _out_of(rotation, tip_u, v)  # the fingers centre it along the closing axis
                return f" Grasped the {self.scene.objects[index].name}."
        return f" {EMPTY_GRASP}"

    def release(self) -> str:
        """Open the gripper and let the held object fall (the rules above); the feedback to add to
        the step's message: what a shape sorter did with it, or nothing."""
        self.open = True
        if self.held is None:
            return ""
        body = self.bodies[self.held]
        index, self.held = self.held, None
        floor: float = 0.0  # what the object lands on when nothing stands under it
        base: str | int = TABLE
        dropped = jammed = ""
        for other_index, other in enumerate(self.bodies):
            if other.shape == SORTER and body.bottom >= other.top - SORTER_LID and _over_square(other, body.x, body.y):
                holes = sorter_holes(self.scene.objects[other_index])
                through = _hole_fitting(body, holes)
                name = self.scene.objects[index].name
                if through is None:
                    floor, base = other.top, other_index
                    jammed = f" The {name} jammed on the lid: {_jam(body, holes)}."
                else:
                    dropped = f" The {name} dropped through the {through.shape} hole."
                break
        rest, support = floor, base
        for other_index, other in enumerate(self.bodies):
            if other_index == index or other.shape == SORTER or other.shape in AREAS:
                continue  # an area is flush with the table: the object falls through it
            if other.shape == CONTAINER:
                inner = SHAPE_GEOMETRY[other.shape].width / 2 - CONTAINER_WALL
                u, v = _into(_rotation(other.yaw), body.x - other.x, body.y - other.y)
                if abs(u) < inner and abs(v) < inner and other.bottom + CONTAINER_FLOOR > rest:
                    rest, support = other.bottom + CONTAINER_FLOOR, other_index
            elif math.hypot(body.x - other.x, body.y - other.y) < other.radius and rest <= other.top <= body.bottom:
                rest, support = other.top, other_index
        drop = body.bottom - rest
        on_object = isinstance(support, int) and support != base and self.bodies[support].shape != CONTAINER
        if on_object and drop > MAX_STACK_DROP:
            body.bottom, body.upright, body.resting_on = floor, False, base  # bounces off and topples
            return dropped
        body.bottom, body.resting_on = rest, support
        return dropped + (jammed if support == base else "")  # on an object on the lid, it did not jam

    def poses(self) -> list[ObjectPose]:
        """Each body's pose; a toppled one lies on its side (turned a quarter about its x axis)."""
        lean_cos, lean_sin = math.cos(math.pi / 4), math.sin(math.pi / 4)
        poses = []
        for index, body in enumerate(self.bodies):
            touching: tuple[str | int, ...] = (ROBOT,) if index == self.held else (body.resting_on,)
            half_yaw = math.radians(body.yaw % 360) / 2
            yaw_cos, yaw_sin = math.cos(half_yaw), math.sin(half_yaw)
            if body.upright:
                quaternion = (yaw_cos, 0.0, 0.0, yaw_sin)
            else:
                quaternion = (yaw_cos * lean_cos, yaw_cos * lean_sin, yaw_sin * lean_sin, yaw_sin * lean_cos)
            poses.append(
                ObjectPose(self.scene.objects[index].name, (body.x, body.y, body.bottom), quaternion, touching)
            )
        return poses

    def observe(self) -> Observation:
        """The scene read back from the bodies (rounded as ``Observation`` says). The kinematic world
        does not model which way an object falls: a toppled one stays centred where it was and lies
        on its side, as tall as its shape's width (its collisions still use its standing height).
        The held object is off the table once its bottom is above it."""
        objects, toppled = [], []
        for index, (obj, body) in enumerate(zip(self.scene.objects, self.bodies, strict=True)):
            lying = None if body.upright else SHAPE_GEOMETRY[body.shape].width
            objects.append(observed_object(obj, body.x, body.y, body.yaw, lying))
            if not body.upright:
                toppled.append(index)
        held = self.held if self.held is not None and self.bodies[self.held].bottom > 0 else None
        return Observation(Scene(tuple(objects), self.scene.profile, held), tuple(toppled))


def _solid_parts(body: _Body) -> list[Box | None]:
    """What of ``body`` the hand and a held object may not enter: a container's four walls, a
    sorter's square (walls and lid as one block), else its footprint circle (None)."""
    if body.shape == CONTAINER:
        return list(_container_walls(body))
    if body.shape == SORTER:
        half = SHAPE_GEOMETRY[SORTER].width / 2
        rotation = _rotation(body.yaw)
        x, y = _into(rotation, body.x, body.y)
        return [(*rotation, x - half, x + half, y - half, y + half)]
    return [None]


def _over_square(sorter: _Body, x: float, y: float) -> bool:
    """Whether (x, y) lies over ``sorter``'s square (walls included)."""
    half = SHAPE_GEOMETRY[SORTER].width / 2
    u, v = _into(_rotation(sorter.yaw), x - sorter.x, y - sorter.y)
    return abs(u) < half and abs(v) < half


def _hole_fitting(body: _Body, holes: tuple[Hole, ...]) -> Hole | None:
    """The first of ``holes`` that ``body``, as it is now, drops through; None when it fits none."""
    if body.shape not in SORTABLE_SHAPES:
        return None  # no hole takes it
    for hole in holes:
        if fits_through(body.shape, body.x, body.y, body.yaw % 360, hole):
            return hole
    return None


def _jam(body: _Body, holes: tuple[Hole, ...]) -> str:
    """Where a jammed object was: against its own hole, its pose as a scene writes it
    (``canonical_pose``) turned from the hole's yaw and off its cell; else the nearest hole."""
    x, y, yaw = canonical_pose(body.shape, body.x, body.y, body.yaw)
    own = [hole for hole in holes if hole.shape == body.shape]
    if not own:
        hole = min(holes, key=lambda h: math.hypot(h.x - x, h.y - y))
        distance = math.hypot(hole.x - x, hole.y - y)
        return f"{distance:.1f} units from the {hole.shape} hole's cell, and no hole takes a {body.shape}"
    hole = own[0]
    distance = math.hypot(hole.x - x, hole.y - y)
    period = YAW_PERIODS[body.shape]
    turn = (yaw - hole.yaw) % period
    turn = turn - period if 2 * turn > period else turn
    parts = []
    if turn and period > 1:
        way = "" if 2 * abs(turn) == period else (" counter-clockwise" if turn > 0 else " clockwise")
        parts.append(f"turned {abs(turn) * YAW_DEGREES} degrees{way} from the {hole.shape} hole")
    if distance >= 0.05:
        cell = "its cell" if parts else f"the {hole.shape} hole's cell"
        parts.append(f"{distance:.1f} units from {cell}")
    return ", ".join(parts) or f"at the {hole.shape} hole's cell and yaw"


def _container_walls(body: _Body) -> list[Box]:
    half = SHAPE_GEOMETRY[body.shape].width / 2
    inner = half - CONTAINER_WALL
    rotation = _rotation(body.yaw)
    x, y = _into(rotation, body.x, body.y)
    return [
        (*rotation, x - half, x - inner, y - half, y + half),
        (*rotation, x + inner, x + half, y - half, y + half),
        (*rotation, x - half, x + half, y - half, y - inner),
        (*rotation, x - half, x + half, y + inner, y + half),
    ]


def _hits(body: _Body, wall: Box | None, box: Box) -> bool:
    if wall is None:
        return _box_circle_overlap(box, body.x, body.y, body.radius)
    return _boxes_overlap(box, wall)


class KinematicEpisode:
    """One episode judged by the rules above, a step at a time (``judging.outcome.SteppedEpisode``):
    ``kinematic_execute`` is its steps in a row, then ``finish`` and ``outcome``."""

    def __init__(self, scene: Scene, task: Task) -> None:
        task.check(scene)
        self.scene, self.task = scene, task
        self.world = KinematicWorld(scene, task.target if task.kind == "wipe" else None)
        self.steps: list[StepFeedback] = []
        self.slipped: int | None = None  # the object ``slip`` let fall, until a step reports it

    def step(self, raw: Any) -> StepFeedback:
        """Run one raw action and return its feedback (kept for ``outcome``)."""
        number = len(self.steps) + 1
        feedback = skipped(number, raw) or self._run(number, raw)
        self.steps.append(feedback)
        return feedback

    def _run(self, number: int, raw: Any) -> StepFeedback:
        values = step_values(raw)
        action, status, message = read_step(raw)
        if action is None:
            return StepFeedback(number, values, status, message)
        if (action.roll, action.pitch) != DEFAULT_ORIENTATION[:2]:
            message = "Could not find a path (only top-down grasps are modelled)."
            return StepFeedback(number, values, UNREACHABLE, message)
        world = self.world
        before = set(world.wiped)
        hit = world.move(action.x, action.y, action.z, (action.yaw - UNTURNED_YAW) * ACTION_DEGREES_PER_BIN)
        if hit is None:
            status, message = "reached", f"Reached [{action.x}, {action.y}, {action.z}]."
        else:
            name = "the table" if hit == TABLE else f"the {self.scene.objects[hit].name}"  # type: ignore[index]
            status, message = COLLIDED, f"Collided with {name}."
        fresh = tuple(sorted(world.wiped - before))
        if fresh:
            message += f" Wiped {len(fresh)} dirt spot{'' if len(fresh) == 1 else 's'}."
        if action.gripper == CLOSED and world.open:
            message += world.close()
        elif action.gripper != CLOSED and not world.open:
            message += world.release()
        slipped, self.slipped = self.slipped, None
        if slipped is not None and action.gripper == CLOSED:  # as the physics judge finds a load gone
            status, message = DROPPED, f"{message} Dropped the {self.scene.objects[slipped].name}."
        return StepFeedback(number, values, status, message, fresh)

    def observe(self) -> Observation:
        return self.world.observe()

    def slip(self) -> bool:
        """A disturbance (``judging.disturbances``): the held object falls out of the closed fingers
        as a release lets it fall, the gripper stays closed, and the next step that keeps it closed
        reports it dropped. False when nothing is held."""
        world = self.world
        if world.held is None:
            return False
        self.slipped = world.held
        world.release()
        world.open = False
        return True

    def move_object(self, index: int, dx: float, dy: float) -> None:
        """A disturbance: object ``index`` moves (``dx``, ``dy``) units on the table, as it stands; an
        area moves its dirt spots with it."""
        world = self.world
        body = world.bodies[index]
        body.x, body.y = body.x + dx, body.y + dy
        if index == world.dirt_area:
            world.spots = [(x + dx, y + dy) for x, y in world.spots]

    def finish(self) -> None:
        """Nothing to do: the kinematic world has no motion to settle (and the verdict is the plan's
        own: ``withdraw`` is the closed loop's)."""

    def withdraw(self) -> None:
        """Lift the tip ``WITHDRAW_HEIGHT`` straight up, the gripper as the plan left it, as the
        physics judge's ``finish`` does first: a closed loop calls it after judging a plan, so that
        the next plan starts clear of the table."""
        x, y, z = self.world.tip
        self.world.move(x, y, z + WITHDRAW_HEIGHT, self.world.turn)

    def outcome(self) -> Outcome:
        """The verdict from the current poses and the steps run so far."""
        poses = self.world.poses()
        success, check, reason = judge(self.scene, self.task, poses, self.steps)
        return Outcome(success, check, reason, tuple(self.steps), tuple(poses), 0.0, judge="kinematic")


def kinematic_execute(scene: Scene, task: Task, plan: Plan | list[Any]) -> Outcome:
    """Judge ``plan`` by the geometry rules above; the same ``Outcome`` as ``execute``."""
    episode = KinematicEpisode(scene, task)
    for raw in plan_steps(plan):
        episode.step(raw)
    episode.finish()
    return episode.outcome()
