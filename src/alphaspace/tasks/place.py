"""place: put a graspable object into a container."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from alphaspace.tasks.kinds import TaskKind, register

if TYPE_CHECKING:
    from alphaspace.tasks import Task
    from alphaspace.world import Scene


class Place(TaskKind):
    name = "place"
    order = 0
    target = "container"
    check_name = "object_in_container"
    summary = "put a graspable object into a container"

    def success(self, scene: Scene, task: Task, poses: Sequence[Any], trajectory: Sequence[Any] = ()) -> Any:
        from alphaspace.sim.checks import object_in_container

        return object_in_container(scene, task, list(poses))


PLACE = register(Place())
