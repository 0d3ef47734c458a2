"""stack: put a graspable object on top of another graspable object. "Stack the A and the B in
sequence" (EB-Manipulation's wording, and the published generator's) names the base first: B goes on
top of A."""

from __future__ import annotations

from typing import ClassVar

from alphaspace.tasks.kinds import TaskKind, register


class Stack(TaskKind):
    name = "stack"
    order = 1
    target = "object"
    check_name = "object_on_target"
    frames: ClassVar[dict[str, str]] = {
        "stack-on-top": "stack {source} on top of {target}",
        # EB-Manipulation's wording: the first-named object is the base.
        "in-sequence": "stack {target} and {source} in sequence",
        "put-on-top": "put {source} on top of {target}",
        "place-onto": "place {source} onto {target}",
        "set-on": "set {source} on {target}",
        "stack-onto": "stack {source} onto {target}",
        "put-on": "put {source} on {target}",
        "onto-stack": "onto {target}, stack {source}",
        # held out
        "grab-put-on": "grab {source} and put it on top of {target}",
        "pile": "pile {source} on {target}",
        "take-set": "take {source} and set it on {target}",
        "balance": "balance {source} on top of {target}",
    }
    held_out_frames = frozenset({"grab-put-on", "pile", "take-set", "balance"})
    opening_target_frames = ("onto-stack",)
    summary = "put a graspable object on top of another graspable object"
    eb_frame = "in-sequence"


STACK = register(Stack())
