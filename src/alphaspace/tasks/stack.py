"""stack: put a graspable object on top of another graspable object. "Stack the A and the B in
sequence" (EB-Manipulation's wording, and the published generator's) names the base first: B goes on
top of A."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

from alphaspace.tasks import conditions as c
from alphaspace.tasks.kinds import register
from alphaspace.tasks.pick_place import PickAndPlace
from alphaspace.world import Scene

if TYPE_CHECKING:
    from alphaspace.tasks import Task


class Stack(PickAndPlace):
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
        # natural: a goal stated, or the object named first and then called "it"
        "goal-should-on": "{source} should be on top of {target}",
        "goal-goes-on": "{source} goes on {target}",
        "then-it-on": "pick up {source}. Then set it on {target}",
        "look-stack-it": "look at {source}. Stack it onto {target}",
        # natural, held out
        "goal-belongs-on": "{source} belongs on top of {target}",
        "goal-sitting-on": "{source} ought to sit on {target}",
        "see-it-on": "see {source}? Put it on top of {target}",
        "there-it-onto": "there is {source}. Place it onto {target}",
    }
    held_out_frames = frozenset(
        {"grab-put-on", "pile", "take-set", "balance"}
        | {"goal-belongs-on", "goal-sitting-on", "see-it-on", "there-it-onto"}
    )
    natural_frames = frozenset(
        {"goal-should-on", "goal-goes-on", "then-it-on", "look-stack-it"}
        | {"goal-belongs-on", "goal-sitting-on", "see-it-on", "there-it-onto"}
    )
    opening_target_frames = ("onto-stack",)
    summary = "put a graspable object on top of another graspable object"
    eb_frame = "in-sequence"

    def conditions(self, scene: Scene, task: Task) -> Sequence[c.Condition]:
        """The base still stands on the table, the object is out of the gripper, touches the base
        and nothing else, and lies flat on its top with its centre over it."""
        assert task.target is not None
        source, base = task.source, task.target
        return (c.StandsOnTable(base), c.Released(source), c.RestsOnAlone(source, base), c.FlatOnTop(source, base))

    def achieved(self, scene: Scene, task: Task) -> str:
        assert task.target is not None
        return f"the {scene.objects[task.source].name} rests on the {scene.objects[task.target].name}"


STACK = register(Stack())
