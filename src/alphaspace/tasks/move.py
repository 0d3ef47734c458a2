"""move: put a graspable object down at a free fine cell [x, y] of the table."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

from alphaspace.tasks import conditions as c
from alphaspace.tasks.kinds import register
from alphaspace.tasks.pick_place import PickAndPlace
from alphaspace.world import Scene

if TYPE_CHECKING:
    from alphaspace.tasks import Task


class Move(PickAndPlace):
    name = "move"
    order = 2
    target = "point"
    check_name = "object_at_cell"
    frames: ClassVar[dict[str, str]] = {
        "move-to": "move {source} to {point}",
        "put-down-at": "put {source} down at {point}",
        "pick-set-down": "pick up {source} and set it down at {point}",
        "place-at": "place {source} at {point}",
        "slide": "slide {source} to {point}",
        "bring": "bring {source} to {point}",
        # held out
        "relocate": "relocate {source} to {point}",
        "grab-drop": "grab {source} and drop it at {point}",
        "shift": "shift {source} over to {point}",
        "take-leave": "take {source} and leave it at {point}",
        # natural: a goal stated, or the object named first and then called "it"
        "goal-should-at": "{source} should be at {point}",
        "goal-goes-to": "{source} goes to {point}",
        "then-it-to": "pick up {source}. Then move it to {point}",
        "look-slide-it": "look at {source}. Slide it to {point}",
        # natural, held out
        "goal-belongs-at": "{source} belongs at {point}",
        "goal-end-at": "{source} has to end up at {point}",
        "see-it-to": "see {source}? Bring it to {point}",
        "there-it-down": "there is {source}. Put it down at {point}",
    }
    held_out_frames = frozenset(
        {"relocate", "grab-drop", "shift", "take-leave", "goal-belongs-at", "goal-end-at", "see-it-to", "there-it-down"}
    )
    natural_frames = frozenset(
        {"goal-should-at", "goal-goes-to", "then-it-to", "look-slide-it"}
        | {"goal-belongs-at", "goal-end-at", "see-it-to", "there-it-down"}
    )
    opening_target_frames = ()
    summary = "put a graspable object down at a free point [x, y] of the table"

    def conditions(self, scene: Scene, task: Task) -> Sequence[c.Condition]:
        """The object stands on the table alone, upright, its bottom centre within
        ``conditions.MOVE_TOLERANCE`` of the point."""
        assert task.target_cell is not None
        return (c.AloneOnTable(task.source), c.Upright(task.source), c.AtPoint(task.source, task.target_cell))

    def achieved(self, scene: Scene, task: Task) -> str:
        assert task.target_cell is not None
        x, y = task.target_cell
        return f"the {scene.objects[task.source].name} stands at [{x}, {y}]"


MOVE = register(Move())
