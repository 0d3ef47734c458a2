"""The oracle planner: each task kind's own plan (``TaskKind.plan``; the built-in kinds' is the
seven-step pick and place of ``tasks.pick_place``), its refusal of a request that cannot be done,
and the published generator's height rules for comparison."""

from __future__ import annotations

import random

from alphaspace.errors import TaskError
from alphaspace.tasks import Impossible, Task
from alphaspace.tasks.kinds import get_kind
from alphaspace.tasks.language import copied_name, describe
from alphaspace.tasks.pick_place import destination
from alphaspace.tokens import compact_line, compact_order, point_line
from alphaspace.world import (
    CLOSED,
    DEFAULT_ORIENTATION,
    OPEN,
    Action,
    Plan,
    Refusal,
    Scene,
)


def plan(scene: Scene, task: Task) -> Plan:
    """The oracle's plan for ``task`` in ``scene``, with a reasoning that states every value it uses:
    the plan of the task's kind (``TaskKind.plan``), whose step count must be in the kind's range.

    Where the scene's ``held`` object is the source (a scene observed mid-episode), the plan goes on
    from the gripper: the kind's plan without its steps up to the grasp
    (``PlanSchema.from_grasp``), its reasoning ending ``Held: the <source's name>``. An object held
    that is not the source is let go by the whole plan's first step, which opens the gripper."""
    task.check(scene)
    kind = get_kind(task.kind)
    made = kind.plan(scene, task)
    if len(made.actions) not in kind.steps:
        raise TaskError(f"the {kind.name} kind planned {len(made.actions)} steps, outside its range {kind.steps}")
    if scene.held is None or scene.held != task.source:
        return made
    held = f"Held: the {scene.objects[task.source].name}"  # words: a Lark export's later reasoning is text
    return Plan(made.actions[kind.schema.grasp_steps :], f"{made.reasoning}\n{held}")


def refuse(scene: Scene, request: Impossible) -> Refusal:
    """The oracle's refusal of ``request``, with a reasoning that says where the request fails:

    ``Tallest: <line>``, then ``Request: unsupported`` (after the source's line where the request
    names one), or the role whose phrase fails with the reason
    (``Source, the purple cube: absent``; ``Target, the container: ambiguous``; ``Source, the blue
    box: not-graspable``), after the source's own line where the target fails (``Target: off-table``,
    ``Target: <point line>: unreachable``). An ambiguous refusal lists the objects that fit (in the
    prompt's order)."""
    request.check(scene)
    order = compact_order(scene)
    lines = [f"Tallest: {compact_line(scene.objects[order[0]])}"]
    candidates: tuple[int, ...] = ()
    if request.role == "request":
        if request.source is not None:  # what to act on is named: the rest of the request is what fails
            lines.append(f"Source, {copied_name(request.source_phrase)}: {compact_line(scene.objects[request.source])}")
        lines.append("Request: unsupported")
    else:
        if request.role == "target":
            assert request.source is not None
            line = compact_line(scene.objects[request.source])
            if request.source_phrase:
                lines.append(f"Source, {copied_name(request.source_phrase)}: {line}")
            else:  # a kind's tool, which its sentence does not name (a wipe's sponge)
                lines.append(f"Source: {line}")
        role = request.role.capitalize()
        if request.reason == "off-table":
            lines.append("Target: off-table")
        elif request.reason == "unreachable":
            assert request.point is not None
            lines.append(f"Target: {point_line(*request.point)}: unreachable")
        else:
            lines.append(f"{role}, {copied_name(request.phrase)}: {request.reason}")
        if request.reason == "ambiguous":
            said = describe(request.phrase)
            eligible = [k for k in order if k != request.source]
            if request.role == "source":
                eligible = [k for k in eligible if not scene.objects[k].is_container]
            candidates = tuple(k for k in eligible if said.fits(scene.objects[k].shape, scene.objects[k].color))
            if len(candidates) < 2:
                raise TaskError(f"'{request.phrase}' fits {len(candidates)} object(s), so it is not ambiguous")
    return Refusal(request.reason, "\n".join(lines), tuple(scene.objects[k] for k in candidates))


def published_plan(scene: Scene, task: Task, rng: random.Random) -> Plan:
    """The published generator's height rules, for comparison: transport Z drawn from
    [h + 10, max(h + 10, 15)] (approach and lift drawn independently), grasp at Z 0, release at the
    target's height + 1 (stack) or the container's height (place), 1 (move)."""
    task.check(scene)
    source = scene.objects[task.source]
    dest_x, dest_y = destination(scene, task)
    low = source.height + 10
    approach_z, lift_z = rng.randint(low, max(low, 15)), rng.randint(low, max(low, 15))
    target = get_kind(task.kind).target
    if target == "object":
        assert task.target is not None
        release_z = scene.objects[task.target].height + 1
    elif target == "container":
        assert task.target is not None
        release_z = scene.objects[task.target].height
    else:
        release_z = 1
    roll, pitch, yaw = DEFAULT_ORIENTATION
    actions = (
        Action(source.x, source.y, approach_z, roll, pitch, yaw, OPEN),
        Action(source.x, source.y, 0, roll, pitch, yaw, OPEN),
        Action(source.x, source.y, 0, roll, pitch, yaw, CLOSED),
        Action(source.x, source.y, lift_z, roll, pitch, yaw, CLOSED),
        Action(dest_x, dest_y, lift_z, roll, pitch, yaw, CLOSED),
        Action(dest_x, dest_y, release_z, roll, pitch, yaw, CLOSED),
        Action(dest_x, dest_y, release_z, roll, pitch, yaw, OPEN),
    )
    return Plan(actions, "")
