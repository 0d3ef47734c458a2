"""move: put a graspable object down at a free fine cell [x, y] of the table."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from alphaspace.tasks.kinds import TaskKind, register

if TYPE_CHECKING:
    from alphaspace.tasks import Task
    from alphaspace.world import Scene


class Move(TaskKind):
    name = "move"
    order = 2
    target = "point"
    check_name = "object_at_cell"
    summary = "put a graspable object down at a free point [x, y] of the table"

    def success(self, scene: Scene, task: Task, poses: Sequence[Any], trajectory: Sequence[Any] = ()) -> Any:
        from alphaspace.sim.checks import object_at_cell

        return object_at_cell(scene, task, list(poses))


MOVE = register(Move())
