"""Success checks, one per task kind, over the objects' final poses (the same for physics and the
kinematic checker). All lengths are grid units (1 unit = 5 mm); a pose's ``position`` is the centre of
the object's bottom face and ``touching`` lists what the object is in contact with.

* ``object_in_container`` (place): the object's bottom centre lies inside the container's inner walls,
  below the rim; the object touches the container, not the table, not the robot; the container stands.
* ``object_on_target`` (stack): the object touches the target and nothing else (not the table, not the
  robot), its bottom sits within ``STACK_HEIGHT_TOLERANCE`` of the target's top and its bottom centre
  within the target's footprint; both stand upright and the target still stands on the table.
* ``object_at_cell`` (move): the object stands upright on the table alone, its bottom centre within
  ``MOVE_TOLERANCE`` of the target cell's centre.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from alphaspace.tasks import Task
from alphaspace.tasks.kinds import get_kind
from alphaspace.world import CONTAINER_WALL, SHAPE_GEOMETRY, Scene

MOVE_TOLERANCE = 2.0  # units (1 cm) between the object's bottom centre and the target cell's centre
STACK_HEIGHT_TOLERANCE = 1.5  # units between the object's bottom and the target's top
UPRIGHT_DEGREES = 20.0  # a standing object leans less than this
TABLE, ROBOT, FLOOR = "table", "robot", "floor"


@dataclass(frozen=True)
class ObjectPose:
    """Where an object ended up. ``quaternion`` is (w, x, y, z) in the table frame; ``touching`` holds
    ``"table"``, ``"robot"``, ``"floor"`` and the indices of touched objects."""

    name: str
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    touching: tuple[str | int, ...]

    @property
    def tilt(self) -> float:
        """Degrees between the object's up axis and the vertical."""
        _, x, y, _ = self.quaternion
        up_z = 1 - 2 * (x * x + y * y)
        return math.degrees(math.acos(max(-1.0, min(1.0, up_z))))

    def rotation(self) -> np.ndarray:
        w, x, y, z = self.quaternion
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "position": [round(v, 3) for v in self.position],
            "tilt": round(self.tilt, 2),
            "touching": list(self.touching),
        }


Verdict = tuple[bool, str]


def object_in_container(scene: Scene, task: Task, poses: list[ObjectPose]) -> Verdict:
    assert task.target is not None
    source, container = poses[task.source], poses[task.target]
    box = scene.objects[task.target]
    if container.tilt > UPRIGHT_DEGREES:
        return False, f"the {box.name} tipped over ({container.tilt:.0f} degrees)"
    if ROBOT in source.touching:
        return False, f"the {source.name} is still in the gripper"
    local = container.rotation().T @ (np.array(source.position) - np.array(container.position))
    inner = SHAPE_GEOMETRY[box.shape].width / 2 - CONTAINER_WALL
    if abs(local[0]) > inner or abs(local[1]) > inner or local[2] > box.height:
        return False, (
            f"the {source.name} is not inside the {box.name}'s walls "
            f"(offset [{local[0]:.1f}, {local[1]:.1f}, {local[2]:.1f}] units, inner half-width {inner:.1f})"
        )
    if task.target not in source.touching or TABLE in source.touching:
        return False, f"the {source.name} does not rest in the {box.name} (touching {list(source.touching)})"
    return True, f"the {source.name} rests inside the {box.name}"


def object_on_target(scene: Scene, task: Task, poses: list[ObjectPose]) -> Verdict:
    assert task.target is not None
    source, target = poses[task.source], poses[task.target]
    base = scene.objects[task.target]
    if target.tilt > UPRIGHT_DEGREES or TABLE not in target.touching:
        return False, f"the {base.name} no longer stands on the table (tilt {target.tilt:.0f} degrees)"
    if ROBOT in source.touching:
        return False, f"the {source.name} is still in the gripper"
    if task.target not in source.touching:
        return False, f"the {source.name} does not touch the {base.name} (touching {list(source.touching)})"
    others = [t for t in source.touching if t != task.target]
    if others:
        return False, f"the {source.name} also rests on {others}, not on the {base.name} alone"
    top = target.rotation() @ np.array([0.0, 0.0, base.height]) + np.array(target.position)
    gap = source.position[2] - top[2]
    offset = math.hypot(source.position[0] - top[0], source.position[1] - top[1])
    if abs(gap) > STACK_HEIGHT_TOLERANCE or source.tilt > UPRIGHT_DEGREES:
        return False, f"the {source.name} is not flat on the {base.name}'s top (gap {gap:.1f}, tilt {source.tilt:.0f})"
    if offset > SHAPE_GEOMETRY[base.shape].radius:
        return False, f"the {source.name}'s centre is {offset:.1f} units off the {base.name}'s top"
    return True, f"the {source.name} rests on the {base.name}"


def object_at_cell(scene: Scene, task: Task, poses: list[ObjectPose]) -> Verdict:
    assert task.target_cell is not None
    source = poses[task.source]
    if tuple(source.touching) != (TABLE,):
        return False, f"the {source.name} does not stand on the table alone (touching {list(source.touching)})"
    if source.tilt > UPRIGHT_DEGREES:
        return False, f"the {source.name} fell over ({source.tilt:.0f} degrees)"
    distance = math.hypot(source.position[0] - task.target_cell[0], source.position[1] - task.target_cell[1])
    if distance > MOVE_TOLERANCE:
        return (
            False,
            f"the {source.name} stands {distance:.1f} units from [{task.target_cell[0]}, {task.target_cell[1]}]",
        )
    return True, f"the {source.name} stands at [{task.target_cell[0]}, {task.target_cell[1]}]"


CHECKS: dict[str, Callable[[Scene, Task, list[ObjectPose]], Verdict]] = {
    "object_in_container": object_in_container,
    "object_on_target": object_on_target,
    "object_at_cell": object_at_cell,
}  # the built-in kinds' checks by name; a task kind's ``success`` says which it uses


def judge(scene: Scene, task: Task, poses: list[ObjectPose], trajectory: Sequence[Any] = ()) -> tuple[bool, str, str]:
    """(success, the check's name, why) for ``task`` given the final ``poses`` and the executed
    steps' feedback (``trajectory``), by the task kind's ``success``."""
    kind = get_kind(task.kind)
    success, reason = kind.success(scene, task, poses, trajectory)
    return success, kind.check_name, reason
