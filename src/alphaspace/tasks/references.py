"""Relative references: naming an object by where it is, as EB-Manipulation's spatial tasks do.

A ``Reference`` picks one object out of a group of candidates by a measure:

* left / right: the smallest / largest ``y`` of exactly two candidates; front / rear: the smallest /
  largest ``x`` (EB-Manipulation's words: front is toward the robot; left and right as seen by a
  person facing the robot across the table, where EB's front camera stands);
* leftmost / rightmost / frontmost / rearmost: the same among three or more;
* tallest / shortest: the largest / smallest height;
* nearest: the smallest distance to an anchor object, ``|dx| + |dy|`` in grid units.

The group is ``object`` (every object but containers and the wipe's flat areas), ``container``,
``area`` (the wipe's areas, of any outline), or one shape. A target's candidates
never include the task's source (an object is not stacked on itself).

The generator only writes references that hold with a margin (``MARGINS``): the chosen candidate is
that far ahead of every other along the measure, so a person reading the scene agrees at a glance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from alphaspace.errors import TaskError
from alphaspace.world import AREAS, CONTAINER, SHAPES, WIPE_SHAPES, Scene

# relation word -> (measure, direction)
RELATIONS: dict[str, tuple[str, str]] = {
    "left": ("y", "min"),
    "right": ("y", "max"),
    "front": ("x", "min"),
    "rear": ("x", "max"),
    "leftmost": ("y", "min"),
    "rightmost": ("y", "max"),
    "frontmost": ("x", "min"),
    "rearmost": ("x", "max"),
    "tallest": ("height", "max"),
    "shortest": ("height", "min"),
    "nearest": ("distance", "min"),
}
PAIR_RELATIONS = ("left", "right", "front", "rear")  # EB-Manipulation's: one of exactly two candidates
EXTREME_RELATIONS = ("leftmost", "rightmost", "frontmost", "rearmost")  # among three or more
MEASURES = ("x", "y", "height", "distance")
# The least lead of the chosen candidate over every other, in grid units (5 mm): 7.5 cm along the
# table, 2.5 cm of height.
MARGINS = {"x": 15, "y": 15, "height": 5, "distance": 15}
AREA = "area"  # the group of the wipe's areas: "the left area"
GROUPS = ("object", CONTAINER, *(s for s in SHAPES if s != CONTAINER), AREA, *WIPE_SHAPES)
_NOT_OBJECTS = frozenset({CONTAINER, *AREAS})


@dataclass(frozen=True)
class Reference:
    """``relation`` among ``group`` (``object``, ``container`` or a shape); ``anchor``: the object a
    ``nearest`` reference measures from (an index of ``Scene.objects``)."""

    relation: str
    group: str
    anchor: int | None = None

    def __post_init__(self) -> None:
        if self.relation not in RELATIONS:
            raise TaskError(f"unknown relation {self.relation!r}; allowed: {', '.join(RELATIONS)}")
        if self.group not in GROUPS:
            raise TaskError(f"unknown reference group {self.group!r}; allowed: {', '.join(GROUPS)}")
        if (self.relation == "nearest") != (self.anchor is not None):
            raise TaskError("a 'nearest' reference needs an anchor object, and only it has one")

    @property
    def measure(self) -> str:
        return RELATIONS[self.relation][0]

    @property
    def direction(self) -> str:
        return RELATIONS[self.relation][1]

    def in_group(self, scene: Scene, index: int) -> bool:
        obj = scene.objects[index]
        if self.group == "object":
            return obj.shape not in _NOT_OBJECTS
        if self.group == AREA:
            return obj.shape in AREAS
        return obj.shape == self.group

    def candidates(self, scene: Scene, exclude: int | None = None) -> list[int]:
        """The objects the reference chooses among, in scene order."""
        # ``in_group`` written out: the generator asks this of every reference it tries.
        group, anchor = self.group, self.anchor
        if group == "object":
            return [
                i
                for i, obj in enumerate(scene.objects)
                if obj.shape not in _NOT_OBJECTS and i != exclude and i != anchor
            ]
        if group == AREA:
            return [i for i, obj in enumerate(scene.objects) if obj.shape in AREAS and i != exclude and i != anchor]
        return [i for i, obj in enumerate(scene.objects) if obj.shape == group and i != exclude and i != anchor]

    def value(self, scene: Scene, index: int) -> int:
        """The candidate's measure: its x, y or height, or its distance to the anchor."""
        obj = scene.objects[index]
        if self.measure == "x":
            return obj.x
        if self.measure == "y":
            return obj.y
        if self.measure == "height":
            return obj.height
        assert self.anchor is not None
        anchor = scene.objects[self.anchor]
        return abs(obj.x - anchor.x) + abs(obj.y - anchor.y)

    def _ranking(self, scene: Scene, exclude: int | None) -> list[tuple[int, int]] | None:
        """(value, index) of every candidate, the chosen first; None when there are too few (or the
        anchor is no object of the scene)."""
        objects = scene.objects
        if self.anchor is not None and not 0 <= self.anchor < len(objects):
            return None
        found = self.candidates(scene, exclude)
        relation = self.relation
        if relation in PAIR_RELATIONS:
            if len(found) != 2:
                return None
        elif len(found) < (3 if relation in EXTREME_RELATIONS else 2):
            return None
        measure = self.measure
        if measure == "distance":
            anchor = objects[self.anchor]  # type: ignore[index]
            ranked = sorted((abs(objects[i].x - anchor.x) + abs(objects[i].y - anchor.y), i) for i in found)
        else:  # the measure is the attribute's name (``value``)
            ranked = sorted((getattr(objects[i], measure), i) for i in found)
        return ranked if self.direction == "min" else sorted(ranked, key=lambda p: (-p[0], p[1]))

    def _ranked(self, scene: Scene, exclude: int | None) -> list[tuple[int, int]]:
        """(value, index) of every candidate, the chosen first; ``TaskError`` when there are too few."""
        ranked = self._ranking(scene, exclude)
        if ranked is not None:
            return ranked
        if self.anchor is not None and not 0 <= self.anchor < len(scene.objects):
            raise TaskError(f"anchor index {self.anchor} out of range [0, {len(scene.objects) - 1}]")
        found = self.candidates(scene, exclude)
        least = 3 if self.relation in EXTREME_RELATIONS else 2
        wanted = "exactly 2" if self.relation in PAIR_RELATIONS else f"at least {least}"
        names = ", ".join(scene.objects[i].name for i in found) or "none"
        raise TaskError(f"'{self.words(scene)}' needs {wanted} candidates, the scene has {len(found)}: {names}")

    def resolve(self, scene: Scene, exclude: int | None = None) -> int:
        """The index of the object this reference names; ``TaskError`` naming the reference and its
        candidates when there are too few of them or the first two tie."""
        ranked = self._ranked(scene, exclude)
        if ranked[0][0] == ranked[1][0]:
            tied = ", ".join(f"the {scene.objects[i].name} ({self.measure} {v})" for v, i in ranked[:2])
            raise TaskError(f"'{self.words(scene)}' is ambiguous: {tied} tie")
        return ranked[0][1]

    def margin(self, scene: Scene, exclude: int | None = None) -> float:
        """How far the chosen candidate leads the next along the measure (for ``nearest``, the
        smaller of the lead in ``|dx| + |dy|`` and in straight-line distance)."""
        return self._lead(scene, self._ranked(scene, exclude))

    def _lead(self, scene: Scene, ranked: list[tuple[int, int]]) -> float:
        lead = float(abs(ranked[0][0] - ranked[1][0]))
        if self.measure == "distance":
            assert self.anchor is not None
            anchor = scene.objects[self.anchor]
            straight = sorted(
                math.dist((scene.objects[i].x, scene.objects[i].y), (anchor.x, anchor.y)) for _, i in ranked
            )
            lead = min(lead, straight[1] - straight[0])
        return lead

    def is_clear(self, scene: Scene, exclude: int | None = None) -> bool:
        """Whether the reference resolves with the generator's margin."""
        ranked = self._ranking(scene, exclude)
        return ranked is not None and self._lead(scene, ranked) >= MARGINS[self.measure]

    def names_clearly(self, scene: Scene, index: int, exclude: int | None = None) -> bool:
        """Whether the reference resolves to object ``index`` with the generator's margin: ``is_clear``
        and ``resolve(...) == index`` from one ranking (a margin above 0 leaves no tie to refuse)."""
        ranked = self._ranking(scene, exclude)
        return ranked is not None and ranked[0][1] == index and self._lead(scene, ranked) >= MARGINS[self.measure]

    def dominates(self, scene: Scene, exclude: int | None = None) -> bool:
        """Whether a pair word (left / right / front / rear) holds by EB-Manipulation's rule: of
        exactly two candidates, the word's axis carries more of the offset between them than the
        other axis does (45-degree sectors). A lead along the axis alone is not enough."""
        if self.relation not in PAIR_RELATIONS:
            return False
        try:
            first, second = (scene.objects[k] for k in self.candidates(scene, exclude))
        except (TaskError, ValueError):
            return False
        dx, dy = first.x - second.x, first.y - second.y
        along, across = (dx, dy) if self.measure == "x" else (dy, dx)
        return abs(along) > abs(across)

    def words(self, scene: Scene) -> str:
        """How an instruction says it: "the left star", "the cube nearest to the red container"."""
        noun = "object" if self.group == "object" else self.group
        if self.relation == "nearest":
            assert self.anchor is not None
            anchor = scene.objects[self.anchor] if 0 <= self.anchor < len(scene.objects) else None
            anchor_name = direct_name(scene, self.anchor) if anchor is not None else f"object {self.anchor}"
            return f"the {noun} nearest to the {anchor_name}"
        return f"the {self.relation} {noun}"

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {"relation": self.relation, "group": self.group}
        if self.anchor is not None:
            data["anchor"] = self.anchor
        return data

    @classmethod
    def from_dict(cls, data: Any) -> Reference:
        if not isinstance(data, dict) or "relation" not in data or "group" not in data:
            raise TaskError(f"a reference must be a mapping with 'relation' and 'group', got {data!r}")
        return cls(str(data["relation"]), str(data["group"]), data.get("anchor"))


# The relations a reference without an anchor may take, in the order the generator tries them.
UNANCHORED_RELATIONS = (*PAIR_RELATIONS, *EXTREME_RELATIONS, "tallest", "shortest")


def clear_references_in_group(scene: Scene, index: int, group: str, exclude: int | None = None) -> list[Reference]:
    """Every reference among ``group`` that names object ``index`` with the generator's margin
    (``Reference.names_clearly``): those of ``UNANCHORED_RELATIONS`` in that order, then ``nearest``
    from each other object in scene order (``exclude`` is never a candidate nor an anchor).

    The same answers as asking ``names_clearly`` of each, from one pass over the group's members: the
    chosen object leads every other candidate by the margin exactly when it is the first of the
    ranking and leads the second by it. The generator asks this of every object it names by place."""
    if group not in GROUPS:
        raise TaskError(f"unknown reference group {group!r}; allowed: {', '.join(GROUPS)}")
    objects = scene.objects
    if group == "object":
        members = [k for k, obj in enumerate(objects) if obj.shape not in _NOT_OBJECTS and k != exclude]
    elif group == AREA:
        members = [k for k, obj in enumerate(objects) if obj.shape in AREAS and k != exclude]
    else:
        members = [k for k, obj in enumerate(objects) if obj.shape == group and k != exclude]
    if index not in members:
        return []  # a reference only ever names one of its candidates
    chosen = objects[index]
    rivals = [k for k in members if k != index]
    found = []
    for relation in UNANCHORED_RELATIONS:
        if relation in PAIR_RELATIONS:
            if len(members) != 2:
                continue
        elif len(members) < (3 if relation in EXTREME_RELATIONS else 2):
            continue
        measure, direction = RELATIONS[relation]  # the measure is the attribute's name (``value``)
        margin, mine = MARGINS[measure], getattr(chosen, measure)
        if direction == "min":
            leads = all(getattr(objects[k], measure) - mine >= margin for k in rivals)
        else:
            leads = all(mine - getattr(objects[k], measure) >= margin for k in rivals)
        if leads:
            found.append(Reference(relation, group))
    margin = MARGINS["distance"]
    for anchor_index in range(len(objects)):
        if anchor_index in (index, exclude):
            continue
        candidates = [k for k in members if k != anchor_index]
        if len(candidates) < 2:
            continue
        anchor = objects[anchor_index]
        mine = abs(chosen.x - anchor.x) + abs(chosen.y - anchor.y)
        if not all(
            abs(objects[k].x - anchor.x) + abs(objects[k].y - anchor.y) - mine >= margin
            for k in rivals
            if k != anchor_index
        ):
            continue
        # and by straight-line distance too (``Reference.margin``), between the first two whoever they are
        straight = sorted(math.dist((objects[k].x, objects[k].y), (anchor.x, anchor.y)) for k in candidates)
        if straight[1] - straight[0] >= margin:
            found.append(Reference("nearest", group, anchor_index))
    return found


def direct_name(scene: Scene, index: int) -> str:
    """The shortest unambiguous direct name: the shape alone when unique, else colour + shape."""
    obj = scene.objects[index]
    if sum(o.shape == obj.shape for o in scene.objects) == 1:
        return obj.shape
    return obj.name
