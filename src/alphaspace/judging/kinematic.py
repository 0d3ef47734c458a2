"""A kinematic checker with the same interface as ``sim.execute``: geometry rules only, no physics
and no simulator (it imports neither MuJoCo nor ``alphaspace.sim``).

It is a quick filter (a plan in about 10 ms, against about 0.3 s in physics). The hand is modelled
as the simulator's Panda is built, in grid units: two fingers 2.1 units wide along y that span
``FINGER_GAP`` to ``FINGER_REACH`` from the grasp centre along x when open (from the held object's
half-width to 5.3 units beyond it when closed), and a hand body 9.3 units above the fingertips,
41.6 x 12.6 units. Footprints are the circles of ``world.SHAPE_GEOMETRY``; containers are square
rings. Only the top-down orientation (0, 60, 90) is modelled; others are reported unreachable.

Rules: a move is sampled every half unit and stops before the fingers, the hand or the held object
would enter another object (or the held object the table); a close grasps the object between the
fingers whose top is above the fingertips; an open lets the held object fall straight down onto what
is under its centre: the container's floor, an object's top (it stays there when the drop is at most
``MAX_STACK_DROP`` and its centre is over the top, else it topples onto the table) or the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from alphaspace.judging.outcome import (
    COLLIDED,
    MAX_STEPS,
    SKIPPED,
    UNREACHABLE,
    Outcome,
    StepFeedback,
    plan_steps,
    read_step,
    step_values,
)
from alphaspace.tasks import Task
from alphaspace.tasks.conditions import ROBOT, TABLE, ObjectPose
from alphaspace.tasks.kinds import judge
from alphaspace.world import (
    CLOSED,
    CONTAINER_FLOOR,
    CONTAINER_WALL,
    DEFAULT_ORIENTATION,
    FINGER_REACH,
    GRIPPER_OPENING,
    HAND_HALF_LENGTH,
    HAND_HALF_WIDTH,
    SHAPE_GEOMETRY,
    START_POSE,
    Plan,
    Scene,
)

FINGER_GAP = GRIPPER_OPENING / 2  # the open pads' inner faces
FINGER_HALF_WIDTH = 2.1  # across the closing axis
FINGER_THICKNESS = 5.3  # a closed finger's outer face beyond the object it holds
FINGER_LENGTH = 9.3  # fingertips to the hand's underside
CENTRING_TOLERANCE = 1.5  # across the closing axis, the object's centre within this of the pads' centre
MAX_STACK_DROP = 3.0
SAMPLE_STEP = 0.5


@dataclass
class _Body:
    shape: str
    height: int
    x: float
    y: float
    bottom: float
    upright: bool = True
    resting_on: str | int = TABLE

    @property
    def top(self) -> float:
        return self.bottom + self.height

    @property
    def radius(self) -> float:
        return SHAPE_GEOMETRY[self.shape].radius


def _box_circle_overlap(cx: float, cy: float, x0: float, x1: float, y0: float, y1: float, r: float) -> bool:
    nearest_x, nearest_y = min(max(cx, x0), x1), min(max(cy, y0), y1)
    return (cx - nearest_x) ** 2 + (cy - nearest_y) ** 2 < r * r


class KinematicWorld:
    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.bodies = [_Body(o.shape, o.height, float(o.x), float(o.y), 0.0) for o in scene.objects]
        self.tip = [float(START_POSE[0]), float(START_POSE[1]), float(START_POSE[2])]
        self.open = True
        self.held: int | None = None
        self.hang = 0.0

    def _blocked(self, x: float, y: float, z: float) -> int | str | None:
        """What the hand, fingers or held object would be inside with the tip at (x, y, z)."""
        held = self.held
        inner = (
            FINGER_GAP
            if self.open
            else (SHAPE_GEOMETRY[self.bodies[held].shape].width / 2 if held is not None else 0.0)
        )
        outer = FINGER_REACH if self.open else inner + FINGER_THICKNESS
        lowest = z if held is None else z - self.hang  # the lowest point of the fingers or the load
        for index, body in enumerate(self.bodies):
            if index == held or lowest >= body.top:
                continue  # everything that moves is above this body
            parts: list[tuple[float, float, float, float] | None] = (
                list(_container_walls(body)) if body.shape == "container" else [None]
            )
            for part in parts:
                top = body.top
                for sign in (-1, 1):  # the two fingers
                    x0, x1 = sorted((x + sign * inner, x + sign * outer))
                    if z < top and _hits(body, part, x0, x1, y - FINGER_HALF_WIDTH, y + FINGER_HALF_WIDTH):
                        return index
                hand_bottom = z + FINGER_LENGTH
                if hand_bottom < top and _hits(
                    body, part, x - HAND_HALF_LENGTH, x + HAND_HALF_LENGTH, y - HAND_HALF_WIDTH, y + HAND_HALF_WIDTH
                ):
                    return index
            if held is not None:
                carried = self.bodies[held]
                bottom = z - self.hang
                if body.shape == "container":
                    for wall in _container_walls(body):
                        if bottom < body.top and _box_circle_overlap(x, y, *wall, carried.radius):
                            return index
                elif bottom < body.top and math.hypot(body.x - x, body.y - y) < body.radius + carried.radius:
                    return index
        if held is not None and z - self.hang < 0:
            return TABLE
        return None

    def move(self, x: float, y: float, z: float) -> str | int | None:
        start = self.tip
        length = math.dist(start, (x, y, z))
        samples = max(1, math.ceil(length / SAMPLE_STEP))
        already = self._blocked(*start)
        for k in range(1, samples + 1):
            t = k / samples
            point = [start[i] + t * ((x, y, z)[i] - start[i]) for i in range(3)]
            hit = self._blocked(*point)
            if hit is not None and hit != already:
                return hit
            self.tip = point
            if self.held is not None:
                body = self.bodies[self.held]
                body.x, body.y, body.bottom = point[0], point[1], point[2] - self.hang
        return None

    def close(self) -> str:
        self.open = False
        x, y, z = self.tip
        for index, body in enumerate(self.bodies):
            width = SHAPE_GEOMETRY[body.shape].width
            if body.shape == "container" or not body.upright:
                continue
            between = abs(body.x - x) <= (GRIPPER_OPENING - width) / 2 and abs(body.y - y) <= CENTRING_TOLERANCE
            if between and body.bottom <= z < body.top - 0.5:
                self.held, self.hang = index, z - body.bottom
                body.x = x  # the fingers centre it along the closing axis
                return f" Grasped the {self.scene.objects[index].name}."
        return " The gripper closed on nothing."

    def release(self) -> None:
        self.open = True
        if self.held is None:
            return
        body = self.bodies[self.held]
        index, self.held = self.held, None
        rest: float = 0.0
        support: str | int = TABLE
        for other_index, other in enumerate(self.bodies):
            if other_index == index:
                continue
            if other.shape == "container":
                inner = SHAPE_GEOMETRY[other.shape].width / 2 - CONTAINER_WALL
                if (
                    abs(body.x - other.x) < inner
                    and abs(body.y - other.y) < inner
                    and other.bottom + CONTAINER_FLOOR > rest
                ):
                    rest, support = other.bottom + CONTAINER_FLOOR, other_index
            elif math.hypot(body.x - other.x, body.y - other.y) < other.radius and rest <= other.top <= body.bottom:
                rest, support = other.top, other_index
        drop = body.bottom - rest
        if isinstance(support, int) and self.bodies[support].shape != "container" and drop > MAX_STACK_DROP:
            body.bottom, body.upright, body.resting_on = 0.0, False, TABLE  # bounces off and topples
            return
        body.bottom, body.resting_on = rest, support

    def poses(self) -> list[ObjectPose]:
        tilted = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)
        poses = []
        for index, body in enumerate(self.bodies):
            touching: tuple[str | int, ...] = (ROBOT,) if index == self.held else (body.resting_on,)
            quaternion = (1.0, 0.0, 0.0, 0.0) if body.upright else tilted
            poses.append(
                ObjectPose(self.scene.objects[index].name, (body.x, body.y, body.bottom), quaternion, touching)
            )
        return poses


def _container_walls(body: _Body) -> list[tuple[float, float, float, float]]:
    half = SHAPE_GEOMETRY[body.shape].width / 2
    inner = half - CONTAINER_WALL
    x, y = body.x, body.y
    return [
        (x - half, x - inner, y - half, y + half),
        (x + inner, x + half, y - half, y + half),
        (x - half, x + half, y - half, y - inner),
        (x - half, x + half, y + inner, y + half),
    ]


def _hits(
    body: _Body, wall: tuple[float, float, float, float] | None, x0: float, x1: float, y0: float, y1: float
) -> bool:
    if wall is None:
        return _box_circle_overlap(body.x, body.y, x0, x1, y0, y1, body.radius)
    return x0 < wall[1] and wall[0] < x1 and y0 < wall[3] and wall[2] < y1


def kinematic_execute(scene: Scene, task: Task, plan: Plan | list[Any]) -> Outcome:
    """Judge ``plan`` by the geometry rules above; the same ``Outcome`` as ``execute``."""
    task.check(scene)
    world = KinematicWorld(scene)
    feedback = []
    for number, raw in enumerate(plan_steps(plan), start=1):
        values = step_values(raw)
        if number > MAX_STEPS:
            feedback.append(StepFeedback(number, values, SKIPPED, f"Skipped: over {MAX_STEPS} steps."))
            continue
        action, status, message = read_step(raw)
        if action is None:
            feedback.append(StepFeedback(number, values, status, message))
            continue
        if (action.roll, action.pitch, action.yaw) != DEFAULT_ORIENTATION:
            feedback.append(
                StepFeedback(number, values, UNREACHABLE, "Could not find a path (only top-down yaw 90 is modelled).")
            )
            continue
        hit = world.move(action.x, action.y, action.z)
        if hit is None:
            status, message = "reached", f"Reached [{action.x}, {action.y}, {action.z}]."
        else:
            name = "the table" if hit == TABLE else f"the {scene.objects[hit].name}"  # type: ignore[index]
            status, message = COLLIDED, f"Collided with {name}."
        if action.gripper == CLOSED and world.open:
            message += world.close()
        elif action.gripper != CLOSED and not world.open:
            world.release()
        feedback.append(StepFeedback(number, values, status, message))
    poses = world.poses()
    success, check, reason = judge(scene, task, poses, feedback)
    return Outcome(success, check, reason, tuple(feedback), tuple(poses), 0.0, judge="kinematic")
