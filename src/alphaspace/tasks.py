"""Task kinds, their instruction phrasings, and sampling of (scene, task) episodes.

* place: put a graspable object into a container.
* stack: put a graspable object on top of another graspable object. "Stack the X and the Y in
  sequence" (EB-Manipulation's wording) means the same: X goes on top of Y.
* move: put a graspable object down at a free fine cell [x, y].
"""

from __future__ import annotations

import random
import re
from dataclasses import dataclass
from typing import Any

from alphaspace.errors import ConstraintError, TaskError
from alphaspace.world import (
    COLORS,
    CONTAINER,
    GRASPABLE_SHAPES,
    GRID_SIZE,
    SHAPES,
    Scene,
    SceneProfile,
    place_objects,
)

TASK_KINDS = ("place", "stack", "move")
MIN_MOVE_DISTANCE = 8  # a move target lies at least this far from where the object stands

PHRASINGS: dict[str, tuple[str, ...]] = {
    "place": (
        "Pick up the {source} and place it into the {target}",
        "Put the {source} into the {target}",
        "Place the {source} in the {target}",
        "Pick up the {source} and drop it into the {target}",
    ),
    "stack": (
        "Stack the {source} on top of the {target}",
        "Stack the {source} and the {target} in sequence",
        "Put the {source} on top of the {target}",
        "Place the {source} onto the {target}",
    ),
    "move": (
        "Move the {source} to [{x}, {y}]",
        "Put the {source} down at [{x}, {y}]",
        "Pick up the {source} and set it down at [{x}, {y}]",
    ),
}


@dataclass(frozen=True)
class Task:
    """What to do in a scene. ``source`` and ``target`` index ``Scene.objects``; a move has a
    ``target_cell`` (fine x, y) instead of a target object."""

    kind: str
    source: int
    target: int | None = None
    target_cell: tuple[int, int] | None = None
    instruction: str = ""

    def __post_init__(self) -> None:
        if self.kind not in TASK_KINDS:
            raise TaskError(f"unknown task kind {self.kind!r}; allowed: {', '.join(TASK_KINDS)}")
        if self.target_cell is not None:
            object.__setattr__(self, "target_cell", tuple(self.target_cell))

    def check(self, scene: Scene) -> None:
        """Raise ``TaskError`` unless this task makes sense in ``scene``."""
        count = len(scene.objects)
        if not 0 <= self.source < count:
            raise TaskError(f"source index {self.source} out of range [0, {count - 1}]")
        source = scene.objects[self.source]
        if source.is_container:
            raise TaskError(f"the source must be graspable, got the {source.name}")
        if self.kind == "move":
            cell = self.target_cell
            if cell is None or len(cell) != 2 or not all(isinstance(v, int) and 0 <= v < GRID_SIZE for v in cell):
                raise TaskError(f"a move needs a target cell [x, y] in [0, {GRID_SIZE - 1}], got {cell!r}")
            return
        if self.target is None or not 0 <= self.target < count or self.target == self.source:
            raise TaskError(f"target index {self.target!r} must be another object in [0, {count - 1}]")
        target = scene.objects[self.target]
        if self.kind == "place" and not target.is_container:
            raise TaskError(f"a place target must be a container, got the {target.name}")
        if self.kind == "stack" and target.is_container:
            raise TaskError(f"a stack target must not be a container, got the {target.name}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "source": self.source,
            "target": self.target,
            "target_cell": list(self.target_cell) if self.target_cell else None,
            "instruction": self.instruction,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Task:
        if not isinstance(data, dict) or "kind" not in data or "source" not in data:
            raise TaskError("a task must be a mapping with at least 'kind' and 'source'")
        cell = data.get("target_cell")
        return cls(
            data["kind"], data["source"], data.get("target"), tuple(cell) if cell else None, data.get("instruction", "")
        )


def object_name(scene: Scene, index: int, shape_only: bool = False) -> str:
    """How an instruction names an object: colour + shape, or the shape alone when asked and unique."""
    obj = scene.objects[index]
    if shape_only and sum(o.shape == obj.shape for o in scene.objects) == 1:
        return obj.shape
    return obj.name


def phrase(scene: Scene, task: Task, rng: random.Random) -> str:
    """A random phrasing of ``task``, naming objects by shape alone half the time it is unambiguous."""
    template = rng.choice(PHRASINGS[task.kind])
    source = object_name(scene, task.source, rng.random() < 0.5)
    if task.kind == "move":
        assert task.target_cell is not None
        return template.format(source=source, x=task.target_cell[0], y=task.target_cell[1])
    assert task.target is not None
    return template.format(source=source, target=object_name(scene, task.target, rng.random() < 0.5))


_NAME = "(?P<{}>(?:(?:" + "|".join(COLORS) + ") )?(?:" + "|".join(sorted(SHAPES, key=len, reverse=True)) + "))"
_INSTRUCTION_PATTERNS = [
    (
        kind,
        re.compile(
            "^"
            + re.escape(template)
            .replace(r"\{source\}", _NAME.format("source"))
            .replace(r"\{target\}", _NAME.format("target"))
            .replace(r"\{x\}", r"(?P<x>\d+)")
            .replace(r"\{y\}", r"(?P<y>\d+)")
            .replace(r"\ ", r"\s+")
            + r"\s*[.!]?$",
            re.IGNORECASE,
        ),
    )
    for kind, templates in PHRASINGS.items()
    for template in templates
]


def resolve_name(scene: Scene, name: str) -> int:
    """Index of the object that ``name`` ("red cube", or "cube" when unique) refers to."""
    name = " ".join(name.lower().split())
    matches = [i for i, o in enumerate(scene.objects) if name in (o.name, o.shape)]
    if len(matches) != 1:
        kind = "no object" if not matches else f"{len(matches)} objects"
        raise TaskError(f"{kind} in the scene match {name!r}")
    return matches[0]


def parse_instruction(scene: Scene, instruction: str) -> Task:
    """The task an instruction in one of ``PHRASINGS`` asks for in ``scene``."""
    text = " ".join(instruction.split())
    for kind, pattern in _INSTRUCTION_PATTERNS:
        match = pattern.match(text)
        if match is None:
            continue
        source = resolve_name(scene, match["source"])
        if kind == "move":
            task = Task(kind, source, target_cell=(int(match["x"]), int(match["y"])), instruction=instruction)
        else:
            task = Task(kind, source, resolve_name(scene, match["target"]), instruction=instruction)
        task.check(scene)
        return task
    raise TaskError(f"instruction not understood: {instruction!r}")


def _identities(rng: random.Random, kind: str, profile: SceneProfile, unique: bool) -> list[tuple[str, str, int]]:
    count = rng.randint(profile.min_objects, profile.max_objects)
    graspable = list(GRASPABLE_SHAPES)
    rng.shuffle(graspable)
    shapes = [graspable.pop()]  # the source
    shapes.append(CONTAINER if kind == "place" else graspable.pop() if kind == "stack" else None)  # type: ignore[arg-type]
    if shapes[-1] is None:
        shapes.pop()
    while len(shapes) < count:
        if unique:
            shapes.append(graspable.pop() if graspable and rng.random() < 5 / 6 else CONTAINER)
        else:
            shapes.append(rng.choice(SHAPES))
    used: set[tuple[str, str]] = set()
    identities = []
    colors = list(COLORS)
    for shape in shapes:
        color = rng.choice(colors)
        while (color, shape) in used:
            color = rng.choice(colors)
        used.add((color, shape))
        low, high = profile.height_range(shape)
        identities.append((color, shape, rng.randint(low, high)))
    return identities


def sample_episode(
    rng: random.Random, kind: str, profile: SceneProfile, unique: bool = False, attempts: int = 20
) -> tuple[Scene, Task]:
    """A random scene holding the task's objects plus distractors, and the task with its instruction.

    With ``unique``, no two objects share a shape (containers aside).
    """
    if kind not in TASK_KINDS:
        raise TaskError(f"unknown task kind {kind!r}; allowed: {', '.join(TASK_KINDS)}")
    for _ in range(attempts):
        identities = _identities(rng, kind, profile, unique)
        order = list(range(len(identities)))
        rng.shuffle(order)
        try:
            scene = place_objects(rng, [identities[i] for i in order], profile)
        except ConstraintError:
            continue  # these objects did not fit: draw another set
        source = order.index(0)
        if kind != "move":
            task = Task(kind, source, order.index(1))
        else:
            cell = free_cell(rng, scene, source, profile)
            if cell is None:
                continue
            task = Task(kind, source, target_cell=cell)
        return scene, Task(task.kind, task.source, task.target, task.target_cell, phrase(scene, task, rng))
    raise ConstraintError(f"no {kind} episode fits under profile {profile.name!r} in {attempts} attempts")


def free_cell(
    rng: random.Random, scene: Scene, source: int, profile: SceneProfile, tries: int = 400
) -> tuple[int, int] | None:
    """A random cell where the source could stand, away from where it is; ``None`` if none is found."""
    obj = scene.objects[source]
    low, high = profile.position_range(obj.shape)
    for _ in range(tries):
        x, y = rng.randint(low, high), rng.randint(low, high)
        if (x - obj.x) ** 2 + (y - obj.y) ** 2 >= MIN_MOVE_DISTANCE**2 and profile.is_free(
            scene, x, y, obj.shape, source
        ):
            return x, y
    return None
