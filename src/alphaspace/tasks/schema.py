"""A task kind's plan schema: how many steps its plans have and what each step is.

Each step says which role's cell it goes to (``at``: one of the schema's ``roles``), which of the
reasoning's height lines sets its Z (``z``: one of ``heights``, in the order the reasoning writes
them), and the gripper value it leaves (``gripper``). A schema that does not ``turn`` holds the
gripper at the default top-down orientation on every step. The answer grammar, its grounding and
the Lark export lay out a plan's steps from the schema; the planner's rule checks and ``validate``
read its step count and gripper sequence (``TaskKind.schema``).
"""

from __future__ import annotations

from dataclasses import dataclass

from alphaspace.errors import TaskError
from alphaspace.world import CLOSED, DEFAULT_ORIENTATION, OPEN


@dataclass(frozen=True)
class StepSpec:
    at: str
    z: str
    gripper: int


@dataclass(frozen=True)
class PlanSchema:
    name: str
    steps: tuple[StepSpec, ...]
    heights: tuple[str, ...]
    roles: tuple[str, ...] = ("source", "target")
    turns: bool = False

    def __post_init__(self) -> None:
        if not self.steps:
            raise TaskError(f"the {self.name} schema has no steps")
        for k, step in enumerate(self.steps, 1):
            if step.at not in self.roles or step.z not in self.heights or step.gripper not in (OPEN, CLOSED):
                raise TaskError(
                    f"the {self.name} schema's step {k} ({step}) must go to one of {self.roles}, take its Z "
                    f"from one of {self.heights} and leave the gripper {OPEN} or {CLOSED}"
                )

    @property
    def count(self) -> int:
        return len(self.steps)

    @property
    def grippers(self) -> tuple[int, ...]:
        return tuple(step.gripper for step in self.steps)

    def hand(self, k: int) -> tuple[int, int, int, int] | None:
        """Step ``k``'s (1-based) roll, pitch, yaw and gripper where the schema fixes them (it does
        not turn), else None."""
        return None if self.turns else (*DEFAULT_ORIENTATION, self.steps[k - 1].gripper)


# The paper's seven-step pick and place: approach at the safe height, lower, grasp, lift, carry over
# the destination, lower, release; the reasoning's heights in its order (``pick_place.height_lines``).
PICK_AND_PLACE = PlanSchema(
    "pick-and-place",
    (
        StepSpec("source", "safe", OPEN),
        StepSpec("source", "grasp", OPEN),
        StepSpec("source", "grasp", CLOSED),
        StepSpec("source", "safe", CLOSED),
        StepSpec("target", "safe", CLOSED),
        StepSpec("target", "release", CLOSED),
        StepSpec("target", "release", OPEN),
    ),
    ("grasp", "safe", "release"),
)
