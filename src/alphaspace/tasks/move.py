"""move: put a graspable object down at a free fine cell [x, y] of the table."""

from __future__ import annotations

from typing import ClassVar

from alphaspace.tasks.kinds import TaskKind, register


class Move(TaskKind):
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
    }
    held_out_frames = frozenset({"relocate", "grab-drop", "shift", "take-leave"})
    opening_target_frames = ()
    summary = "put a graspable object down at a free point [x, y] of the table"


MOVE = register(Move())
