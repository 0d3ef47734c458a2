"""The seven-step pick and place, the skill place, stack and move build on (``PickAndPlace``): its
plan with physically right heights, its reasoning lines and its rule checks.

Every height is a rule a model can learn from the prompt's heights alone (all in grid units, Z = the
gripper tip's height above the table):

* grasp: ``grasp_z = max(h_source - GRASP_DEPTH, min(1, h_source - 1))``: the fingers close around the
  top ``GRASP_DEPTH`` units of the object, their tips 1 unit above the table for short objects.
  While held, the object's bottom hangs ``grasp_z`` below the tip.
* safe height (approach, lift and transport): ``grasp_z + tallest + CLEARANCE``, where ``tallest`` is
  the tallest object on the table, source and target included (the compact prompt's first line); the
  carried object's bottom then clears every object on the table. Leaving the source out would save a
  few units of lift when it is the tallest, but a small model then has to skip the first scene line
  exactly when it names the source, and the tiny model picked a lower object instead in 4-8% of
  held-out samples (docs/benchmarks.md).
* release: the object's bottom ``RELEASE_GAP`` above where it will rest: the target's top (stack),
  the container's floor (place) or the table (move).

The reasoning is six short lines, each one step a small model can take from what is above it: the
tallest object, the source and the target written exactly as the compact prompt lists them (an
object the instruction names by a relative reference is first resolved from the numbers: its
candidates' lines with the compared value, then the best value; ``resolution_lines``)
(``<|shape|><|color|><|r-c|><|local-i-j|> height``, so finding an object is copying its line), a move's
target point with its cell tokens as the compact prompt's ``Target:`` line gives them, then each
height as its sum. The steps copy the cells and heights from the reasoning. The tallest comes first
so that the source and the target are the last two object lines before the heights, whichever object
is the tallest.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from alphaspace.lines import compact_line, compact_order, point_line
from alphaspace.tasks.kinds import TaskKind, get_kind
from alphaspace.tasks.language import (
    SOURCE,
    TARGET,
    canonical_name,
    copied_name,
    direct_names,
    phrase_roles,
)
from alphaspace.tasks.references import Reference
from alphaspace.tasks.schema import PICK_AND_PLACE, Facts
from alphaspace.world import (
    CLOSED,
    CONTAINER,
    CONTAINER_FLOOR,
    DEFAULT_ORIENTATION,
    GRASP_DEPTH,
    MAX_Z,
    OPEN,
    Action,
    Plan,
    Scene,
    grasp_height,
)

if TYPE_CHECKING:
    from alphaspace.tasks import Task

CLEARANCE = 3
RELEASE_GAP = 1
STEP_NAMES = (
    "move above the source with the gripper open",
    "lower to the grasp height",
    "close the gripper",
    "lift to the safe height",
    "move above the target",
    "lower to the release height",
    "open the gripper",
)


def destination(scene: Scene, task: Task) -> tuple[int, int]:
    """Fine (x, y) where the source object should end up (the task kind's ``destination``)."""
    return get_kind(task.kind).destination(scene, task)


def rest_on(target_shape: str | None, target_height: int = 0) -> tuple[str, int]:
    """Where the source comes to rest, as the release line names it, and that height: the top of an
    object (stack), a container's floor (place), or the table (a move's point: ``target_shape`` None)."""
    if target_shape is None:
        return "table", 0
    if target_shape == CONTAINER:
        return "floor", CONTAINER_FLOOR
    return "top", target_height


def resting(scene: Scene, task: Task) -> tuple[str, int]:
    """``rest_on`` for ``task``'s target (the task kind's ``resting``)."""
    return get_kind(task.kind).resting(scene, task)


def rest_height(scene: Scene, task: Task) -> int:
    """Height the source's bottom rests at once placed."""
    return resting(scene, task)[1]


def pick_and_place(scene: Scene, task: Task) -> Plan:
    """The seven-step pick and place of ``task``'s source onto its destination (``destination``):
    approach, lower, grasp, lift, carry over the destination, lower, release."""
    source = scene.objects[task.source]
    tallest = scene.objects[compact_order(scene)[0]]
    heights, (grasp_z, safe_z, release_z) = height_lines(source.height, tallest.height, *resting(scene, task))
    dest_x, dest_y = destination(scene, task)
    roll, pitch, yaw = DEFAULT_ORIENTATION

    lines = [f"Tallest: {compact_line(tallest)}"]
    lines += role_lines(scene, task, "Source", task.source, task.source_ref)
    if get_kind(task.kind).target == "point":
        # The compact prompt's own target line (``tokens.target_line``), copied like an object's.
        lines.append(f"Target: {point_line(dest_x, dest_y)}")
    else:
        assert task.target is not None
        lines += role_lines(scene, task, "Target", task.target, task.target_ref, exclude=task.source)
    lines += heights
    actions = (
        Action(source.x, source.y, safe_z, roll, pitch, yaw, OPEN),
        Action(source.x, source.y, grasp_z, roll, pitch, yaw, OPEN),
        Action(source.x, source.y, grasp_z, roll, pitch, yaw, CLOSED),
        Action(source.x, source.y, safe_z, roll, pitch, yaw, CLOSED),
        Action(dest_x, dest_y, safe_z, roll, pitch, yaw, CLOSED),
        Action(dest_x, dest_y, release_z, roll, pitch, yaw, CLOSED),
        Action(dest_x, dest_y, release_z, roll, pitch, yaw, OPEN),
    )
    return Plan(actions, "\n".join(lines))


def height_lines(source_height: int, tallest_height: int, resting: str, rest: int) -> tuple[list[str], tuple[int, ...]]:
    """The reasoning's three height lines and their values (grasp, safe, release Z), from the
    source's height, the tallest's, where the source comes to rest (``RESTING``) and that height."""
    grasp_z = grasp_height(source_height)
    safe_z = min(MAX_Z, grasp_z + tallest_height + CLEARANCE)
    release_z = rest + grasp_z + RELEASE_GAP
    lines = [
        f"Grasp Z = max({source_height} - {GRASP_DEPTH}, {min(1, source_height - 1)}) = {grasp_z}",
        f"Safe Z = {grasp_z} + {tallest_height} + {CLEARANCE} = {safe_z}",
        f"Release Z = {resting} {rest} + {grasp_z} + {RELEASE_GAP} = {release_z}",
    ]
    return lines, (grasp_z, safe_z, release_z)


def pick_place_values(chosen: Mapping[str, Facts | None], tallest: Facts) -> tuple[list[str], tuple[int, ...]]:
    """The pick and place's value lines (``height_lines``) from the facts of the lines the reasoning
    quoted: the source's height, the tallest's, and where the target says the source comes to rest
    (a container's floor, an object's top, the table at a point)."""
    target = chosen.get("target")
    resting = rest_on(None) if target is None or target.shape is None else rest_on(target.shape, target.height)
    source = chosen["source"]
    assert source is not None
    return height_lines(source.height, tallest.height, *resting)


def named_as(scene: Scene, task: Task, index: int, reference: Reference | None, role: str = "Source") -> str:
    """The noun phrase of the instruction (``name_phrases``) that names object ``index`` ("the left
    cube", "the red one") in ``role``, as the reasoning copies it; "" when the instruction holds none
    of its names. Of two phrases that say the same, the first the role may copy
    (``language.phrase_roles``): not one after a placing preposition for the source ("on top of
    object nearest to container"), nor one after a relating one for the target."""
    names = [reference.words(scene)] if reference is not None else []
    names += direct_names(scene, index)
    wanted = SOURCE if role == "Source" else TARGET
    offered: dict[str, list[tuple[str, frozenset[str]]]] = {}
    for phrase, roles in phrase_roles(task.instruction).items():
        # In our own words: "red cube", "the cube on the left" and "the back cube" are "the red
        # cube", "the left cube" and "the rear cube".
        offered.setdefault(canonical_name(phrase), []).append((phrase, roles))
    for name in names:
        fitting = [phrase for phrase, roles in offered.get(name, []) if wanted in roles]
        if fitting:
            return copied_name(fitting[0] if role == "Source" else fitting[-1])
    return ""


def role_lines(
    scene: Scene, task: Task, role: str, index: int, reference: Reference | None, exclude: int | None = None
) -> list[str]:
    """The reasoning's lines for the source or the target: the instruction's name for it copied,
    then its scene line (``Source, the red cube: <line>``) or, for a relative reference, the
    resolution (``resolution_lines``) and then ``Source: <line>``."""
    named = named_as(scene, task, index, reference, role)
    head = f"{role}, {named}" if named else role
    line = compact_line(scene.objects[index])
    if reference is None:
        return [f"{head}: {line}"]
    return [*resolution_lines(scene, head, reference, exclude), f"{role}: {line}"]


def resolution_lines(scene: Scene, head: str, reference: Reference, exclude: int | None = None) -> list[str]:
    """How the reasoning resolves a relative reference from the numbers: the measure and direction,
    each candidate's line (in the prompt's order) with its value, then the best value; the role's
    line that follows quotes the candidate that has it.

    ``Source, the left star, by y, min:`` / ``<|star|><|red|><|3-5|><|local-1-2|> 12 y 13`` / ... /
    ``min 13``; a ``nearest`` reference measures ``distance to <anchor's line>`` (``|dx| + |dy|``).
    """
    measure = reference.measure
    if measure == "distance":
        assert reference.anchor is not None
        measure_words = f"distance to {compact_line(scene.objects[reference.anchor])}"
    else:
        measure_words = measure
    candidates = set(reference.candidates(scene, exclude))
    lines = [f"{head}, by {measure_words}, {reference.direction}:"]
    values = []
    for index in compact_order(scene):
        if index in candidates:
            value = reference.value(scene, index)
            values.append(value)
            lines.append(f"{compact_line(scene.objects[index])} {measure} {value}")
    best = min(values) if reference.direction == "min" else max(values)
    lines.append(f"{reference.direction} {best}")
    return lines


MAX_DROP = 3  # a release more than this above the resting height counts as a drop


def plan_violations(scene: Scene, task: Task, plan: Plan) -> list[tuple[str, str]]:
    """The physical rules ``plan`` breaks for ``task`` in ``scene``, as (kind, message) pairs.

    The rules are geometric, not the oracle's exact numbers: any plan that picks the right object at a
    height the fingers can hold, carries it clear of every object and releases it just above its
    resting place passes. Kinds: ``steps``, ``gripper-sequence``, ``wrong-object``, ``wrong-destination``,
    ``approach-height``, ``grasp-height``, ``transport-height``, ``transport-below-release``,
    ``release-too-low``, ``release-too-high``.
    """
    actions = plan.actions
    expected = PICK_AND_PLACE.grippers
    if len(actions) != PICK_AND_PLACE.count:
        return [("steps", f"{len(actions)} steps, expected {PICK_AND_PLACE.count}")]
    problems: list[tuple[str, str]] = []
    grippers = tuple(a.gripper for a in actions)
    if grippers != expected:
        problems.append(("gripper-sequence", f"gripper values {list(grippers)}, expected {list(expected)}"))
    source = scene.objects[task.source]
    if any((a.x, a.y) != (source.x, source.y) for a in actions[:4]):
        problems.append(("wrong-object", f"steps 1-4 must be at the {source.name} [{source.x}, {source.y}]"))
    dest = destination(scene, task)
    if any((a.x, a.y) != dest for a in actions[4:]):
        problems.append(("wrong-destination", f"steps 5-7 must be at [{dest[0]}, {dest[1]}]"))
    grasp_z = actions[2].z
    if actions[0].z <= source.height:
        problems.append(("approach-height", f"approach Z {actions[0].z} is not above the source's top {source.height}"))
    lowest_grasp = min(1, source.height - 1)
    if not lowest_grasp <= grasp_z <= source.height - 1 or actions[1].z != grasp_z:
        problems.append(
            (
                "grasp-height",
                f"grasp Z {grasp_z} must be in [{lowest_grasp}, {source.height - 1}] for height {source.height}",
            )
        )
    tallest = max((o.height for i, o in enumerate(scene.objects) if i != task.source), default=0)
    carried_bottom = min(actions[3].z, actions[4].z) - grasp_z
    if carried_bottom <= tallest:
        problems.append(
            (
                "transport-height",
                f"the carried object's bottom at {carried_bottom} does not clear the tallest object {tallest}",
            )
        )
    if min(actions[3].z, actions[4].z) <= actions[5].z:
        problems.append(
            (
                "transport-below-release",
                f"transport Z {min(actions[3].z, actions[4].z)} is not above release Z {actions[5].z}",
            )
        )
    rest = rest_height(scene, task)
    release_bottom = actions[5].z - grasp_z
    if actions[6].z != actions[5].z:
        problems.append(
            ("release-too-high", f"the gripper opens at Z {actions[6].z}, not at the release Z {actions[5].z}")
        )
    if release_bottom < rest:
        problems.append(
            ("release-too-low", f"released with its bottom at {release_bottom}, below its resting height {rest}")
        )
    elif release_bottom > rest + MAX_DROP:
        problems.append(
            (
                "release-too-high",
                f"released with its bottom at {release_bottom}, over {MAX_DROP} above its resting height {rest}",
            )
        )
    return problems


class PickAndPlace(TaskKind):
    """A kind whose plans are the seven-step pick and place onto its ``destination`` (the schema
    ``tasks.schema.PICK_AND_PLACE``): the oracle's plan is ``pick_and_place``, its rule checks
    ``plan_violations``, and the source rests on what ``rest_on`` says of the target."""

    def resting(self, scene: Scene, task: Task) -> tuple[str, int]:
        if self.target == "point":
            return rest_on(None)
        assert task.target is not None
        target = scene.objects[task.target]
        return rest_on(target.shape, target.height)

    def plan(self, scene: Scene, task: Task) -> Plan:
        return pick_and_place(scene, task)

    def violations(self, scene: Scene, task: Task, plan: Any) -> list[tuple[str, str]]:
        """A step count outside ``steps``, else: for the pick and place's own schema its rules
        (``plan_violations``), for another the gripper values its schema gives the steps."""
        if len(plan.actions) not in self.steps or self.schema != PICK_AND_PLACE:
            return super().violations(scene, task, plan)
        return plan_violations(scene, task, plan)
