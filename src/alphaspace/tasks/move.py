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


MOVE = register(Move())
