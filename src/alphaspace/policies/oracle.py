"""The oracle: the planner's exact plan, and its refusal of a request that cannot be done; in a closed
loop (``evaluation.closed_loop``) its next plan from what a judge observed (``replan``)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from alphaspace import planner
from alphaspace.judging.outcome import Observation
from alphaspace.policies.base import EpisodeLike
from alphaspace.tasks import Impossible, Task
from alphaspace.tasks.conditions import ROBOT, TABLE, ObjectPose
from alphaspace.tasks.kinds import get_kind
from alphaspace.world import (
    CONTAINER_FLOOR,
    SHAPE_GEOMETRY,
    SORTER,
    Plan,
    Refusal,
    Scene,
    SceneObject,
)


class OraclePolicy:
    name = "oracle"

    def plan(self, scene: Scene, task: Task | Impossible) -> Plan | Refusal:
        return planner.refuse(scene, task) if isinstance(task, Impossible) else planner.plan(scene, task)

    def plan_batch(self, episodes: Sequence[EpisodeLike]) -> list[Plan | Refusal]:
        return [self.plan(scene, task) for scene, task in episodes]

    def replan(self, observation: Observation, task: Task | Impossible) -> Plan | Refusal:
        """The next plan from ``observation`` for the same task, whose objects are the observed
        scene's in the same order (a relative reference is not read again: the object it named
        may have moved past its rival). Done (an empty plan) where the observation shows the task
        achieved (``observed_achieved``); else the oracle's plan from the observed scene, which goes
        on from the gripper where it holds the source (``planner.plan``)."""
        if isinstance(task, Impossible):
            return planner.refuse(observation.scene, task)
        task = dataclasses.replace(task, source_ref=None, target_ref=None)
        scene = observation.scene
        if observed_achieved(observation, task):
            return Plan((), f"Done: {get_kind(task.kind).achieved(scene, task)}.")
        return planner.plan(scene, task)

    def replan_batch(self, turns: Sequence[tuple[Observation, Task | Impossible]]) -> list[Plan | Refusal]:
        return [self.replan(observation, task) for observation, task in turns]


def observed_achieved(observation: Observation, task: Task) -> bool:
    """Whether the observed scene shows ``task`` done, by its kind's success check on the poses the
    scene implies (``observed_poses``)."""
    scene = observation.scene
    success, _ = get_kind(task.kind).success(scene, task, observed_poses(observation, task))
    return bool(success)


def observed_poses(observation: Observation, task: Task) -> list[ObjectPose]:
    """The poses an observed scene implies, which says where objects stand but not how high: every
    object on the table, upright unless ``toppled``, but the source, which rests on the first
    object (the target first) whose footprint holds its centre: a container's floor, an object's
    top, inside a shape sorter on the table (it went through); the held one is in the gripper."""
    scene = observation.scene
    poses = []
    touching: tuple[str | int, ...]
    for index, obj in enumerate(scene.objects):
        bottom, touching = 0.0, (TABLE,)
        if index == observation.held:
            bottom, touching = 1.0, (ROBOT,)
        elif index == task.source:
            bottom, touching = _support(scene, task, obj)
        poses.append(
            ObjectPose(obj.name, (obj.x, obj.y, bottom), _quaternion(obj, index in observation.toppled), touching)
        )
    return poses


def _support(scene: Scene, task: Task, source: SceneObject) -> tuple[float, tuple[str | int, ...]]:
    order = [k for k in (task.target, *range(len(scene.objects))) if k is not None and k != task.source]
    for index in dict.fromkeys(order):
        other = scene.objects[index]
        half = SHAPE_GEOMETRY[other.shape].width / 2
        dx, dy = source.x - other.x, source.y - other.y
        turn = math.radians(-other.degrees)
        u, v = dx * math.cos(turn) - dy * math.sin(turn), dx * math.sin(turn) + dy * math.cos(turn)
        square = abs(u) < half and abs(v) < half
        if other.is_container and square:
            return float(CONTAINER_FLOOR), (index,)
        if other.shape == SORTER and square:
            return 0.0, (TABLE,)
        if other.is_graspable and math.hypot(dx, dy) < SHAPE_GEOMETRY[other.shape].radius:
            return float(other.height), (index,)
    return 0.0, (TABLE,)


def _quaternion(obj: SceneObject, lying: bool) -> tuple[float, float, float, float]:
    half = math.radians(obj.degrees) / 2
    if not lying:
        return (math.cos(half), 0.0, 0.0, math.sin(half))
    lean = math.sqrt(0.5)  # a quarter turn about the x axis
    return (math.cos(half) * lean, math.cos(half) * lean, math.sin(half) * lean, math.sin(half) * lean)
