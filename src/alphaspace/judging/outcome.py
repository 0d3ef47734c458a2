"""What executing a plan returns: per-action feedback in the spirit of EB-Manipulation's, the judge's
verdict and the final poses; and what a judge's episode driven a step at a time reads back (an
``Observation``) and offers (a ``SteppedEpisode``). Shared by the physics simulator and the kinematic
checker."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from alphaspace.errors import ActionError
from alphaspace.tasks.conditions import ObjectPose
from alphaspace.world import (
    GRID_SIZE,
    MAX_HEIGHT,
    MAX_ROTATION,
    MAX_Z,
    MIN_HEIGHT,
    YAW_DEGREES,
    Action,
    Plan,
    Scene,
    SceneObject,
    canonical_pose,
)

MAX_STEPS = 15  # EB-Manipulation's episode limit; later steps are skipped with feedback
# What a step that closes the gripper between no object says (both judges): the step itself is
# reached, but a closed loop takes it for a failed action (``evaluation.closed_loop.failed``).
EMPTY_GRASP = "The gripper closed on nothing."
REACHED, UNREACHABLE, OUTSIDE, COLLIDED, DROPPED, INVALID, SKIPPED = (
    "reached",
    "unreachable",
    "outside-workspace",
    "collided",
    "dropped",
    "invalid",
    "skipped",
)


@dataclass(frozen=True)
class StepFeedback:
    index: int  # 1-based step number
    action: tuple[Any, ...]
    status: str
    message: str
    # The target area's dirt spots (indices of ``shapes.dirt_spots``) this step's sponge wiped first
    # (a wipe's steps; empty for every other step).
    wiped: tuple[int, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        data = {"step": self.index, "action": list(self.action), "status": self.status, "message": self.message}
        return data | {"wiped": list(self.wiped)} if self.wiped else data


@dataclass(frozen=True)
class Outcome:
    success: bool
    check: str
    reason: str
    steps: tuple[StepFeedback, ...]
    final_poses: tuple[ObjectPose, ...]
    sim_time: float = 0.0
    judge: str = "physics"
    notes: tuple[str, ...] = field(default=())

    @property
    def feedback(self) -> list[str]:
        return [f"Step {s.index}: {s.message}" for s in self.steps]

    def statuses(self) -> list[str]:
        return [s.status for s in self.steps]

    def describe(self) -> str:
        verdict = "success" if self.success else "failure"
        lines = [f"{verdict} ({self.judge}, {self.check}): {self.reason}", *self.feedback]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "success": self.success,
            "check": self.check,
            "reason": self.reason,
            "judge": self.judge,
            "sim_time": round(self.sim_time, 4),
            "steps": [s.to_dict() for s in self.steps],
            "final_poses": [p.to_dict() for p in self.final_poses],
        }


def plan_steps(plan: Plan | list[Any] | tuple[Any, ...]) -> list[Any]:
    """The raw steps of a plan: a ``Plan``'s actions or any sequence of 7-value sequences."""
    if isinstance(plan, Plan):
        return list(plan.actions)
    if isinstance(plan, list | tuple):
        return list(plan)
    raise ActionError(f"a plan must be a Plan or a list of actions, got {type(plan).__name__}")


def read_step(raw: Any) -> tuple[Action | None, str, str]:
    """(action, status, message): the step as an ``Action``, or None with the reason it cannot run."""
    if isinstance(raw, Action):
        return raw, REACHED, ""
    try:
        values = list(raw)
    except TypeError:
        return None, INVALID, f"Invalid action {raw!r}: expected 7 integers [x, y, z, roll, pitch, yaw, gripper]"
    if len(values) != 7:
        return None, INVALID, f"Invalid action {values}: expected 7 values, got {len(values)}"
    integers = []
    for value in values:
        if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
            return None, INVALID, f"Invalid action {values}: every value must be an integer"
        integers.append(int(value))
    x, y, z = integers[:3]
    if not (0 <= x < GRID_SIZE and 0 <= y < GRID_SIZE and 0 <= z <= MAX_Z):
        return (
            None,
            OUTSIDE,
            (f"Outside the workspace: [{x}, {y}, {z}] (x and y in [0, {GRID_SIZE - 1}], z in [0, {MAX_Z}])"),
        )
    if not all(0 <= v <= MAX_ROTATION for v in integers[3:6]) or integers[6] not in (0, 1):
        return None, INVALID, f"Invalid action {integers}: rotations in [0, {MAX_ROTATION}], gripper 0 or 1"
    return Action(*integers), REACHED, ""


def step_values(raw: Any) -> tuple[Any, ...]:
    if isinstance(raw, Action):
        return tuple(raw.to_list())
    try:
        return tuple(raw)
    except TypeError:
        return (raw,)


@dataclass(frozen=True)
class Observation:
    """The scene as a judge's state has it now, in the scene's own terms, so that a closed loop can
    plan again from it.

    ``scene`` lists the original scene's objects in the same order: index k is the same object, which
    is how identity is kept (never by matching colours or positions). Each object is read back as
    ``observed_object`` rounds it: its yaw to the nearest ``YAW_DEGREES`` bin (halves up), then
    brought below its shape's period as a scene writes it (``world.canonical_pose``: a cube turned 135
    degrees is at yaw 15 bins, and a prism or a star so brought back stands at the grasp point of the
    equivalent pose); its centre, so moved, to the nearest fine cell (halves up), clamped to the
    grid; its height as built, but for a toppled object its vertical extent now (rounded, halves up,
    within ``MIN_HEIGHT`` and ``MAX_HEIGHT``). The scene's ``held`` is the index of the object
    between the fingers and off the table (None when there is none); ``toppled`` the indices of the
    objects that no longer stand upright, in order."""

    scene: Scene
    toppled: tuple[int, ...]

    @property
    def held(self) -> int | None:
        return self.scene.held


def _nearest(value: float) -> int:
    return math.floor(value + 0.5)


def observed_object(obj: SceneObject, x: float, y: float, degrees: float, height: float | None = None) -> SceneObject:
    """``obj`` as a judge reads it back: its grasp point at (``x``, ``y``) fine units, turned
    ``degrees`` counter-clockwise and, when given, ``height`` units tall, rounded and brought below its
    shape's period as ``Observation`` says."""
    x, y, yaw = canonical_pose(obj.shape, x, y, _nearest(degrees / YAW_DEGREES) * YAW_DEGREES)
    cell_x, cell_y = (min(max(_nearest(v), 0), GRID_SIZE - 1) for v in (x, y))
    tall = obj.height if height is None else min(max(_nearest(height), MIN_HEIGHT), MAX_HEIGHT)
    return SceneObject(obj.color, obj.shape, cell_x, cell_y, tall, yaw)


class SteppedEpisode(Protocol):
    """One episode a judge runs a step at a time, so that it can stop, be observed and go on (the
    kinematic ``KinematicEpisode`` and the physics ``sim.PhysicsEpisode``, each made from a scene and
    a task). ``step`` runs one raw action (an ``Action`` or any 7 values; bad ones become feedback)
    and returns its feedback, a step over ``MAX_STEPS`` being skipped; ``observe`` reads the scene
    back; ``finish`` does what the judge does after a whole plan; ``outcome`` is the verdict from
    the current poses and the steps run so far. Executing a plan is its steps in a row, then
    ``finish`` and ``outcome``."""

    def step(self, raw: Any) -> StepFeedback: ...

    def observe(self) -> Observation: ...

    def finish(self) -> None: ...

    def outcome(self) -> Outcome: ...


def skipped(number: int, raw: Any) -> StepFeedback | None:
    """The feedback of step ``number`` when it is over ``MAX_STEPS`` (it is not run), else None."""
    if number <= MAX_STEPS:
        return None
    return StepFeedback(number, step_values(raw), SKIPPED, f"Skipped: over {MAX_STEPS} steps.")
