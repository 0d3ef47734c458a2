"""A task kind's plan schema: how many steps its plans have and what each step is.

Each step says where it goes (``at``: one of the schema's ``roles``, whose object's cell it takes,
or ``point k``, the task's k-th point, counted from 1), which of the reasoning's value lines sets
its Z (``z``: one of ``heights``, in the order the reasoning writes them), which sets its yaw
(``yaw``: one of ``heights`` as well, a gripper yaw bin; None: the default top-down orientation)
and the gripper value it leaves (``gripper``). A schema ``turns`` where some step has a yaw line.
The answer grammar, its grounding and the Lark export lay out a plan's steps from the schema; the
planner's rule checks and ``validate`` read its step count and gripper sequence
(``TaskKind.schema``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import NamedTuple

from alphaspace.errors import TaskError
from alphaspace.world import CLOSED, DEFAULT_ORIENTATION, OPEN


class Facts(NamedTuple):
    """What a reasoning line quotes of an object, as a kind's value lines read it: its fine cell, its
    height, its shape, its yaw and its colour; a point of the table has height 0, no shape and no
    colour."""

    x: int
    y: int
    height: int
    shape: str | None = None
    yaw: int = 0
    color: str | None = None


# A kind's value lines from the lines its reasoning quoted: (lines, values), the values in the order
# of the schema's ``heights``. Given the facts of each role's line (None: the target is a point) and
# of the tallest object's.
ValueLines = Callable[[Mapping[str, "Facts | None"], Facts], tuple[list[str], tuple[int, ...]]]
# Whether a further role may quote a line: given the role's name, the facts of the lines the roles
# before it quoted (source, target, ...) and the candidate line's facts.
LinePicks = Callable[[str, Mapping[str, "Facts | None"], Facts], bool]

POINT = "point "  # ``StepSpec.at`` of a step at one of the task's points: "point 1", "point 2", ...


@dataclass(frozen=True)
class StepSpec:
    at: str
    z: str
    gripper: int
    yaw: str | None = None

    @property
    def point(self) -> int | None:
        """The 0-based index in the task's points of the point this step goes to, or None."""
        if not self.at.startswith(POINT) or not self.at[len(POINT) :].isdigit():
            return None
        return int(self.at[len(POINT) :]) - 1


@dataclass(frozen=True)
class PlanSchema:
    name: str
    steps: tuple[StepSpec, ...]
    heights: tuple[str, ...]
    roles: tuple[str, ...] = ("source", "target")
    # The value lines the grounded grammar writes after the quoted lines (None: the pick and
    # place's three height lines, ``pick_place.pick_place_values``).
    values: ValueLines | None = None
    # Further roles that quote a line the prompt writes for another role's object rather than an
    # object of their own (a sorter's hole): the task names no object for them.
    features: tuple[str, ...] = ()
    # Which lines each further role may quote (None: any line no role before it quoted).
    picks: LinePicks | None = None
    # The shape of the object the source role quotes where the instruction names no source (a
    # wipe's sponge): the header's ``Source:`` line then quotes a line of that shape, copying no phrase.
    tool: str | None = None

    def __post_init__(self) -> None:
        if not self.steps:
            raise TaskError(f"the {self.name} schema has no steps")
        if len(set(self.roles)) != len(self.roles) or "source" not in self.roles:
            raise TaskError(f"the {self.name} schema's roles {self.roles} must be distinct and include the source")
        for k, step in enumerate(self.steps, 1):
            at = step.at in self.roles or (step.point is not None and step.point >= 0)
            if not at or step.z not in self.heights or step.gripper not in (OPEN, CLOSED):
                raise TaskError(
                    f"the {self.name} schema's step {k} ({step}) must go to one of {self.roles} or a point "
                    f"('{POINT}1', ...), take its Z from one of {self.heights} and leave the gripper {OPEN} or {CLOSED}"
                )
            if step.yaw is not None and step.yaw not in self.heights:
                raise TaskError(f"the {self.name} schema's step {k} takes its yaw from {step.yaw!r}, not a value line")

    @property
    def object_roles(self) -> tuple[str, ...]:
        """The further roles a task names an object for: those besides the source, the target and
        the ``features``."""
        return tuple(role for role in self.roles if role not in ("source", "target", *self.features))

    @property
    def count(self) -> int:
        return len(self.steps)

    @property
    def grippers(self) -> tuple[int, ...]:
        return tuple(step.gripper for step in self.steps)

    @property
    def turns(self) -> bool:
        """Whether some step turns the gripper (takes its yaw from a value line)."""
        return any(step.yaw is not None for step in self.steps)

    @property
    def point_count(self) -> int:
        """How many of the task's points the plan visits (the highest ``point k`` of a step)."""
        return max((step.point + 1 for step in self.steps if step.point is not None), default=0)

    @property
    def grounds(self) -> bool:
        """Whether the grounded grammar (``decoding.grounding``) and its Lark export can ground
        plans of this schema: they write a reasoning header of the tallest object, the source, the
        target, any further roles, the points and then the value lines, so the schema has a source
        and a target, and its own value lines where its heights are not the pick and place's."""
        own = self.values is not None or self.heights == ("grasp", "safe", "release")
        return "target" in self.roles and own

    @property
    def places(self) -> tuple[str, ...]:
        """Where steps may go, in the order the grounded header quotes them: the roles, then the
        points (``point 1``, ...)."""
        return (*self.roles, *(f"{POINT}{k}" for k in range(1, self.point_count + 1)))

    @property
    def grasp_steps(self) -> int:
        """How many steps come up to and including the grasp: the last step at the source that
        closes the gripper (the one before it left it open). The rest (a pick and place's lift,
        carry, lower and release) carry on from the gripper."""
        closing = [
            k
            for k, step in enumerate(self.steps)
            if step.at == "source" and step.gripper == CLOSED and (k == 0 or self.steps[k - 1].gripper == OPEN)
        ]
        if not closing:
            raise TaskError(f"the {self.name} schema never closes the gripper at the source")
        return closing[-1] + 1

    def from_grasp(self) -> PlanSchema:
        """The schema of a plan that goes on with the source already held (a scene whose ``held`` is
        the source): the steps after ``grasp_steps``, the same roles, value lines and yaws. A
        schema whose last step is the grasp has nothing to go on with."""
        rest = self.steps[self.grasp_steps :]
        if not rest:
            raise TaskError(f"the {self.name} schema ends with the grasp: nothing goes on from the gripper")
        return dataclasses.replace(self, name=f"{self.name} from the grasp", steps=rest)

    def hand(self, k: int) -> tuple[int, int, int, int] | None:
        """Step ``k``'s (1-based) roll, pitch, yaw and gripper where the schema fixes them all (the
        step does not turn), else None."""
        step = self.steps[k - 1]
        return None if step.yaw is not None else (*DEFAULT_ORIENTATION, step.gripper)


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
