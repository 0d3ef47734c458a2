"""stack: put a graspable object on top of another graspable object. "Stack the A and the B in
sequence" (EB-Manipulation's wording, and the published generator's) names the base first: B goes on
top of A."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from alphaspace.tasks.kinds import TaskKind, register

if TYPE_CHECKING:
    from alphaspace.tasks import Task
    from alphaspace.world import Scene


class Stack(TaskKind):
    name = "stack"
    order = 1
    target = "object"
    check_name = "object_on_target"
    summary = "put a graspable object on top of another graspable object"

    def success(self, scene: Scene, task: Task, poses: Sequence[Any], trajectory: Sequence[Any] = ()) -> Any:
        from alphaspace.sim.checks import object_on_target

        return object_on_target(scene, task, list(poses))


STACK = register(Stack())
