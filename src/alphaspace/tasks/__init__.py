"""Task kinds, the tasks themselves, and sampling of (scene, task) episodes.

Each kind is one module registered in ``alphaspace.tasks.kinds`` (``task_kinds()``, ``get_kind``):

* place (``tasks.place``): put a graspable object into a container.
* stack (``tasks.stack``): put a graspable object on top of another graspable object. "Stack the A and
  the B in sequence" (EB-Manipulation's wording, and the published generator's) names the base first:
  B goes on top of A.
* move (``tasks.move``): put a graspable object down at a free fine cell [x, y].
* sort (``tasks.sort``): put a graspable object into a shape sorter through the hole of its shape.
* wipe (``tasks.wipe``): wipe an area of the table with the sponge (its own scenes: ``Wipe.sample``).

Instructions are language over a task (``alphaspace.tasks.language``): many frames, request forms and
coordinate formats, objects named directly or by relative references (``alphaspace.tasks.references``).
"""

from __future__ import annotations

import copy
import random
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from typing import Any

from alphaspace.errors import ConstraintError, TaskError
from alphaspace.tasks import language, move, place, sort, stack, wipe  # noqa: F401  (the built-in kinds register)
from alphaspace.tasks.kinds import get_kind, task_kinds
from alphaspace.tasks.references import Reference
from alphaspace.world import (
    COLORS,
    CONTAINER,
    GRASPABLE_SHAPES,
    GRID_SIZE,
    REFUSAL_REASONS,
    SHAPES,
    Scene,
    SceneProfile,
    draw_identities,
    place_objects,
)

TASK_KINDS = task_kinds()  # the built-in kinds; what is registered now: task_kinds()
MIN_MOVE_DISTANCE = 8  # a move target lies at least this far from where the object stands


@dataclass(frozen=True)
class Task:
    """What to do in a scene. ``source`` and ``target`` index ``Scene.objects``; a move has a
    ``target_cell`` (fine x, y) instead of a target object. ``source_ref`` / ``target_ref``: the
    relative references the instruction names them by (None: named directly); ``family``: the
    instruction's template family (``language.is_held_out``).

    A kind whose plan schema names more roles than the source and the target (``tasks.schema``)
    gives them in ``roles`` ((name, object index) pairs; a mapping is taken too), and ``points`` is
    the task's ordered list of points of the table, fine (x, y) each: a sweep's waypoints, a move's
    one point (its ``target_cell``; either fills the other when only it is given)."""

    kind: str
    source: int
    target: int | None = None
    target_cell: tuple[int, int] | None = None
    instruction: str = ""
    source_ref: Reference | None = None
    target_ref: Reference | None = None
    family: str = ""
    roles: tuple[tuple[str, int], ...] = ()
    points: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        kind = get_kind(self.kind)  # TaskError for a kind nobody registered
        if self.target_cell is None and self.points and kind.target == "point":
            object.__setattr__(self, "target_cell", self.points[0])  # a move given as its one point
        if self.target_cell is not None:
            object.__setattr__(self, "target_cell", tuple(self.target_cell))
        pairs = self.roles.items() if isinstance(self.roles, Mapping) else self.roles
        object.__setattr__(self, "roles", tuple((str(name), index) for name, index in pairs))
        points = tuple(tuple(point) for point in self.points)
        object.__setattr__(self, "points", points or ((self.target_cell,) if self.target_cell is not None else ()))

    def role(self, name: str) -> int | None:
        """The object index that fills role ``name`` (``source``, ``target`` or one of ``roles``), or
        None where the task has none (a move's target is its point)."""
        if name == "source":
            return self.source
        if name == "target":
            return self.target
        return dict(self.roles).get(name)

    def check(self, scene: Scene) -> None:
        """Raise ``TaskError`` unless this task makes sense in ``scene`` (its references included)."""
        count = len(scene.objects)
        if not 0 <= self.source < count:
            raise TaskError(f"source index {self.source} out of range [0, {count - 1}]")
        source = scene.objects[self.source]
        if not source.is_graspable:
            raise TaskError(f"the source must be graspable, got the {source.name}")
        if self.source_ref is not None and self.source_ref.resolve(scene) != self.source:
            raise TaskError(f"'{self.source_ref.words(scene)}' names another object than the {source.name}")
        kind = get_kind(self.kind)
        kind.check_target(scene, self)
        self._check_roles(scene)
        if self.target is None:
            return
        target = scene.objects[self.target]
        if self.target_ref is not None and self.target_ref.resolve(scene, exclude=self.source) != self.target:
            raise TaskError(f"'{self.target_ref.words(scene)}' names another object than the {target.name}")

    def _check_roles(self, scene: Scene) -> None:
        """Raise ``TaskError`` unless ``roles`` are the kind's other roles, each a distinct object of
        ``scene``, and ``points`` are as many points of the table as the kind's plan visits."""
        kind = get_kind(self.kind)
        schema = kind.schema
        others = list(schema.object_roles)
        names = [name for name, _ in self.roles]
        for name in names:
            if name not in others:
                offered = ", ".join(others) if others else "none besides the source and the target"
                raise TaskError(f"the {self.kind} kind has no role {name!r} (its other roles: {offered})")
        missing = [role for role in others if role not in names]
        if missing or len(set(names)) != len(names):
            raise TaskError(f"a {self.kind} task names each of its roles {others} once, got {names}")
        count = len(scene.objects)
        taken = {self.source, self.target}
        for name, index in self.roles:
            if type(index) is not int or not 0 <= index < count or index in taken:
                raise TaskError(f"the {name} must be another object in [0, {count - 1}], got {index!r}")
            taken.add(index)
        wanted = schema.point_count if kind.target != "point" else max(schema.point_count, 1)
        if len(self.points) != wanted:
            raise TaskError(f"a {self.kind} task has {wanted} points, got {len(self.points)}")
        for point in self.points:
            if len(point) != 2 or not all(type(v) is int and 0 <= v < GRID_SIZE for v in point):
                raise TaskError(f"a point is a fine cell [x, y] in [0, {GRID_SIZE - 1}], got {list(point)!r}")

    def with_instruction(self, phrasing: language.Phrasing) -> Task:
        # A copy with the new words, not ``replace``: that runs ``__init__`` and its checks again on
        # fields already checked (three times slower), and the generator words a task up to four times.
        task = copy.copy(self)
        object.__setattr__(task, "instruction", phrasing.text)
        object.__setattr__(task, "family", phrasing.family)
        return task

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "kind": self.kind,
            "source": self.source,
            "target": self.target,
            "target_cell": list(self.target_cell) if self.target_cell else None,
            "instruction": self.instruction,
        }
        for name, reference in (("source_ref", self.source_ref), ("target_ref", self.target_ref)):
            if reference is not None:
                data[name] = reference.to_dict()
        if self.family:
            data["family"] = self.family
        if self.roles:
            data["roles"] = dict(self.roles)
        if self.points != ((self.target_cell,) if self.target_cell is not None else ()):
            data["points"] = [list(point) for point in self.points]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Task:
        if not isinstance(data, dict) or "kind" not in data or "source" not in data:
            raise TaskError("a task must be a mapping with at least 'kind' and 'source'")
        cell = data.get("target_cell")
        references = [Reference.from_dict(data[k]) if data.get(k) else None for k in ("source_ref", "target_ref")]
        return cls(
            data["kind"],
            data["source"],
            data.get("target"),
            tuple(cell) if cell else None,
            data.get("instruction", ""),
            references[0],
            references[1],
            str(data.get("family", "")),
            _roles_of(data.get("roles")),
            tuple(tuple(point) for point in data.get("points") or ()),
        )


def _roles_of(data: object) -> tuple[tuple[str, int], ...]:
    if data is None:
        return ()
    if not isinstance(data, dict):
        raise TaskError(f"a task's roles are a mapping of role to object index, got {data!r}")
    return tuple(data.items())


ROLES = ("source", "target", "request")


@dataclass(frozen=True)
class Impossible:
    """A request that cannot be done in its scene (``tasks.refusals`` samples them), and why: one of
    ``world.REFUSAL_REASONS``. ``role``: what the reason is about, the ``source`` or ``target``
    phrase ``phrase`` of the instruction, or the ``request`` as a whole (unsupported); ``source``
    and ``source_phrase``: the object the instruction names fine as its source, where the reason is
    about the target; ``point``: the point a move names (off the table, or taken). ``kind``: the
    task kind whose sentence it borrows ("" for none); ``family``: the instruction's family."""

    kind: str
    reason: str
    instruction: str = ""
    role: str = "request"
    phrase: str = ""
    source: int | None = None
    source_phrase: str = ""
    point: tuple[int, int] | None = None
    family: str = ""

    def __post_init__(self) -> None:
        if self.reason not in REFUSAL_REASONS:
            raise TaskError(f"unknown refusal reason {self.reason!r}; allowed: {', '.join(REFUSAL_REASONS)}")
        if self.role not in ROLES:
            raise TaskError(f"unknown role {self.role!r}; allowed: {', '.join(ROLES)}")
        if self.kind:
            get_kind(self.kind)
        if self.point is not None:
            object.__setattr__(self, "point", tuple(self.point))

    def check(self, scene: Scene) -> None:
        """Raise ``TaskError`` unless the request's parts fit ``scene``."""
        count = len(scene.objects)
        if self.source is not None and not 0 <= self.source < count:
            raise TaskError(f"source index {self.source} out of range [0, {count - 1}]")
        if self.role == "target" and self.source is None:
            raise TaskError("a refusal about the target needs the source the instruction names")
        if self.reason in ("off-table", "unreachable") and self.point is None:
            raise TaskError(f"an {self.reason} refusal needs the point the instruction names")

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {"refusal": self.reason, "kind": self.kind, "instruction": self.instruction}
        data |= {"role": self.role, "phrase": self.phrase, "source": self.source, "source_phrase": self.source_phrase}
        data["point"] = list(self.point) if self.point is not None else None
        if self.family:
            data["family"] = self.family
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Impossible:
        if not isinstance(data, dict) or "refusal" not in data:
            raise TaskError("an impossible request must be a mapping with a 'refusal' reason")
        point = data.get("point")
        return cls(
            str(data.get("kind", "")),
            data["refusal"],
            str(data.get("instruction", "")),
            str(data.get("role", "request")),
            str(data.get("phrase", "")),
            data.get("source"),
            str(data.get("source_phrase", "")),
            tuple(point) if point else None,
            str(data.get("family", "")),
        )


def request_from_dict(data: dict[str, Any]) -> Task | Impossible:
    """A suite's or dataset's task: a ``Task``, or an ``Impossible`` request (it has ``refusal``)."""
    if isinstance(data, dict) and "refusal" in data:
        return Impossible.from_dict(data)
    return Task.from_dict(data)


@dataclass(frozen=True)
class Episode:
    """A scene and a task: what a policy answers, a judge scores and a suite lists. ``suite``,
    ``episode`` and ``seed`` say where it comes from (a suite's name, its index and seed there).
    It unpacks as ``scene, task``; the task may be an ``Impossible`` request, which a policy
    should refuse."""

    scene: Scene
    task: Task | Impossible
    suite: str = ""
    episode: int = 0
    seed: int = 0

    def __iter__(self) -> Iterator[Any]:
        return iter((self.scene, self.task))

    def to_dict(self, version: int | None = None) -> dict[str, Any]:
        """A suite line (``version``: the suite format's, where it has one)."""
        data: dict[str, Any] = {"suite": self.suite}
        if version is not None:
            data["version"] = version
        data |= {"episode": self.episode, "seed": self.seed, "scene": self.scene.to_dict(), "task": self.task.to_dict()}
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Episode:
        scene = Scene.from_dict(data["scene"])
        task = request_from_dict(data["task"])
        task.check(scene)
        return cls(scene, task, str(data["suite"]), int(data["episode"]), int(data["seed"]))


def phrase(
    scene: Scene,
    task: Task,
    rng: random.Random,
    held_out: bool = False,
    frame: str | None = None,
    request: str | None = None,
) -> language.Phrasing:
    """A random instruction for ``task``: objects named by the task's references, or directly (colour
    + shape, or the shape or colour alone where unique); ``held_out``: from a held-out frame;
    ``frame``, ``request``: those parts fixed (``language.compose``)."""
    source = language.reference_words(scene, task.source, task.source_ref, rng)
    target = None
    kind = get_kind(task.kind)
    if task.target is not None and frame is not None and frame == kind.eb_frame and kind.fixture:
        target = f"the {kind.fixture}"  # EB names its one fixture by its shape: "the shape sorter"
    elif task.target is not None:
        target = language.reference_words(scene, task.target, task.target_ref, rng)
    further = further_names(scene, task, rng)
    return language.compose(
        task.kind, source, target, task.target_cell, rng, held_out, frame, request, further=further, points=task.points
    )


def further_names(scene: Scene, task: Task, rng: random.Random) -> dict[str, str]:
    """A name for each further role of ``task`` (``Task.roles``), as its kind's frames say them
    (``{via}``): the object's direct name."""
    return {role: language.reference_words(scene, index, None, rng) for role, index in task.roles}


def natural_phrase(
    scene: Scene,
    task: Task,
    rng: random.Random,
    held_out: bool = False,
    frames: str = "",
    style: str = "",
) -> language.Phrasing:
    """An instruction for ``task`` written as people write them rather than as our frames do: each
    name in a style of ``language.name_style`` (no article, the direction after the noun, another
    direction word) and, half the time or when both names keep ours, a natural frame of the kind
    (a goal stated, or the object named and then called "it"). The family gains each style used.
    ``held_out``: held-out frames, prepositions and synonyms only (the ``natural-900`` suite).
    ``frames`` (``natural`` or ``ordinary``) and ``style`` (one of ``language.NAME_STYLES``) fix
    those choices where the task allows them."""
    names: list[str | None] = []
    styles = []
    tool = get_kind(task.kind).tool is not None  # its frames name no source (a wipe's sponge)
    for index, reference in ((task.source, task.source_ref), (task.target, task.target_ref)):
        if index == task.source and tool:
            names.append(language.reference_words(scene, index, None, rng))
            continue
        if index is None:
            names.append(None)
            continue
        chosen = language.name_style(reference, rng, held_out, style)
        names.append(language.styled_name(language.reference_words(scene, index, reference, rng), reference, chosen))
        styles.append(chosen)
    natural = frames == "natural" or (frames != "ordinary" and (rng.random() < 0.5 or set(styles) == {"article"}))
    source, target = names
    assert source is not None
    further = further_names(scene, task, rng)
    phrasing = language.compose(
        task.kind, source, target, task.target_cell, rng, held_out, natural=natural, further=further, points=task.points
    )
    parts = [s for s in dict.fromkeys(styles) if s != "article"]
    return language.Phrasing(phrasing.text, "/".join([phrasing.family, *parts]))


def profile_violations(scene: Scene, kind: str, profile: SceneProfile) -> list[str]:
    """``profile.violations(scene)`` for an episode of ``kind``: a kind whose scenes may hold fewer
    objects than the profile's least (``TaskKind.fewest_objects``: EB's sorter scenes) is not held
    to that count."""
    problems = profile.violations(scene)
    fewest = get_kind(kind).fewest_objects
    if fewest is not None and fewest <= len(scene.objects) < profile.min_objects:
        problems = [problem for problem in problems if not problem.startswith("object-count:")]
    return problems


def kind_named_by(instruction: str) -> str | None:
    """The kind an instruction asks for by the fixture it names ("... into the shape sorter": sort)
    or by an area it names ("... the left area": wipe), whatever its wording; None where it names
    neither (``TaskKind.fixture``)."""
    said = [language.describe(phrase) for phrase in language.name_phrases(instruction)]
    shapes = {description.shape for description in said} - {None}
    fixture = next((name for name in task_kinds() if get_kind(name).fixture in shapes), None)
    if fixture is None and any(description.area for description in said):  # "wipe the left area"
        return next((name for name in task_kinds() if get_kind(name).target == "area"), None)
    return fixture


def parse_instruction(scene: Scene, instruction: str) -> Task:
    """The task an instruction in one of our phrasings (``language``) asks for in ``scene``;
    ``TaskError`` saying which part could not be read."""
    kind, source, target, point, family = language.parse_instruction(scene, instruction)
    task = Task(kind, source, target, point, instruction, family=family)
    task.check(scene)
    return task


def with_references(rng: random.Random, scene: Scene, task: Task) -> Task:
    """``task`` with relative references for its source, its target or both, where the scene offers
    clear ones (``language.clear_references``); unchanged where it offers none."""
    source_ref = language.pick_reference(rng, language.clear_references(scene, task.source))
    target_ref = None
    if task.target is not None:
        target_ref = language.pick_reference(rng, language.clear_references(scene, task.target, exclude=task.source))
    if source_ref is not None and target_ref is not None:
        keep = rng.choice(("source", "target", "both"))
        source_ref = source_ref if keep != "target" else None
        target_ref = target_ref if keep != "source" else None
    return replace(task, instruction="", family="", source_ref=source_ref, target_ref=target_ref)


def _identities(rng: random.Random, kind: str, profile: SceneProfile, unique: bool) -> list[tuple[str, str, int]]:
    count = rng.randint(profile.min_objects, profile.max_objects)
    graspable = list(GRASPABLE_SHAPES)
    rng.shuffle(graspable)
    shapes = [graspable.pop()]  # the source
    shapes.append(get_kind(kind).target_shape(rng, graspable))  # type: ignore[arg-type]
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
    rng: random.Random,
    kind: str,
    profile: SceneProfile,
    unique: bool = False,
    attempts: int = 20,
    references: float = 0.0,
    held_out: bool = False,
) -> tuple[Scene, Task]:
    """A random scene holding the task's objects plus distractors, and the task with its instruction.

    With ``unique``, no two objects share a shape (containers aside). ``references``: the chance that
    the instruction names the source or target by a relative reference (where the scene allows a
    clear one); ``held_out``: the instruction comes from a held-out family.
    """
    point = get_kind(kind).target == "point"
    if get_kind(kind).own_scenes:  # a kind that lays out its own scenes (a wipe's)
        return _own_episode(rng, kind, profile, references=references, held_out=held_out)
    for _ in range(attempts):
        identities = _identities(rng, kind, profile, unique)
        order = list(range(len(identities)))
        rng.shuffle(order)
        try:
            scene = place_objects(rng, [identities[i] for i in order], profile)
        except ConstraintError:
            continue  # these objects did not fit: draw another set
        source = order.index(0)
        if not point:
            task = Task(kind, source, order.index(1))
        else:
            cell = free_cell(rng, scene, source, profile)
            if cell is None:
                continue
            task = Task(kind, source, target_cell=cell)
        completed = get_kind(kind).complete(rng, scene, task, profile)
        if completed is None:
            continue
        scene, task = completed
        if references and rng.random() < references:
            task = with_references(rng, scene, task)
        return scene, task.with_instruction(phrase(scene, task, rng, held_out))
    raise ConstraintError(f"no {kind} episode fits under profile {profile.name!r} in {attempts} attempts")


def sample_spatial_episode(
    rng: random.Random,
    kind: str,
    profile: SceneProfile,
    attempts: int = 200,
    eb_wording: bool = False,
    eb_rule: bool = False,
) -> tuple[Scene, Task]:
    """A scene built like EB-Manipulation's spatial episodes, its objects named only by where they are.

    * place: two objects of one shape and two containers; "the left object" / "the rear container";
    * stack: two objects each of two shapes; "the right star" on "the front cube";
    * move (beyond EB): two objects of one shape and two other objects; "the left cube" to a point.

    Colours are random, so colour cannot tell the candidates apart. Every reference holds with the
    generator's margin, or with ``eb_rule`` (and always with ``eb_wording``) by EB's own test: the
    word's axis dominates the offset between the two candidates (``Reference.dominates``), scenes
    drawn again until one word holds. ``eb_wording``: EB's own sentences ("Pick up the left object and
    place it into the rear container.", "Stack the front cube and the right star in sequence."; its
    place episodes always say "object"), else any training family.
    """
    eb_rule = eb_rule or eb_wording
    task_kind = get_kind(kind)
    if task_kind.own_scenes:
        return _own_episode(rng, kind, profile, spatial=True, eb_wording=eb_wording, eb_rule=eb_rule)
    for _ in range(attempts):
        first, second, *others = rng.sample(list(GRASPABLE_SHAPES), len(GRASPABLE_SHAPES))
        shapes, slots = task_kind.spatial_shapes(rng, first, second, others)
        identities = draw_identities(rng, shapes, profile)
        order = list(range(len(shapes)))
        rng.shuffle(order)  # scene order tells nothing (the desk prompt lists heights in it)
        try:
            scene = place_objects(rng, [identities[i] for i in order], profile)
        except ConstraintError:
            continue
        source = order.index(rng.randrange(2))
        if len(slots) == 1:  # the one target of its kind (a sorter), named directly
            # the kind may lay the scene out anew (``complete``): the reference is drawn after
            completed = task_kind.complete(rng, scene, Task(kind, source, order.index(slots[0])), profile)
            if completed is None:
                continue
            scene, task = completed
            group = _source_group(rng, task_kind, shapes[0], eb_wording)
            source_ref = _pair_reference(rng, scene, source, group, eb_rule=eb_rule)
            if source_ref is None:
                continue
            task = replace(task, source_ref=source_ref)
            return scene, _spatial_words(rng, scene, task, eb_wording)
        group = _source_group(rng, task_kind, shapes[0], eb_wording)
        source_ref = _pair_reference(rng, scene, source, group, eb_rule=eb_rule)
        if not slots:
            cell = free_cell(rng, scene, source, profile)
            if source_ref is None or cell is None:
                continue
            task = Task(kind, source, target_cell=cell, source_ref=source_ref)
        else:
            target = order.index(rng.randrange(slots[0], slots[-1] + 1))
            target_ref = _pair_reference(rng, scene, target, shapes[slots[0]], source, eb_rule=eb_rule)
            if source_ref is None or target_ref is None:
                continue
            task = Task(kind, source, target, source_ref=source_ref, target_ref=target_ref)
        completed = task_kind.complete(rng, scene, task, profile)
        if completed is None:
            continue
        scene, task = completed
        return scene, _spatial_words(rng, scene, task, eb_wording)
    raise ConstraintError(f"no spatial {kind} episode with clear references in {attempts} attempts")


def _spatial_words(rng: random.Random, scene: Scene, task: Task, eb_wording: bool) -> Task:
    """``task`` worded for an EB-like scene: in EB's own sentence (the kind's ``eb_frame``, plain,
    with a full stop) with ``eb_wording``, else in any training family."""
    frame = get_kind(task.kind).eb_frame if eb_wording else None
    return task.with_instruction(phrase(scene, task, rng, frame=frame, request="plain" if frame else None))


def _own_episode(
    rng: random.Random,
    kind: str,
    profile: SceneProfile,
    spatial: bool = False,
    eb_wording: bool = False,
    eb_rule: bool = False,
    references: float = 0.0,
    held_out: bool = False,
    attempts: int = 50,
) -> tuple[Scene, Task]:
    """An episode of a kind that lays out its own scenes (``sample``: the scene, its source and its
    target): ``spatial``, its target named only by where it is, among the targets of its shape or
    (EB's words, ``TaskKind.eb_source_group``) of its group, by EB's rule with ``eb_rule``; else by
    a relative reference with chance ``references``, or directly."""
    task_kind = get_kind(kind)
    for _ in range(attempts):
        drawn = task_kind.sample(rng, profile, spatial=spatial)
        if drawn is None:
            break
        scene, source, target = drawn
        task = Task(kind, source, target)
        if spatial:
            group = task_kind.eb_source_group if eb_wording and task_kind.eb_source_group else None
            group = group or str(task_kind.spatial_source_group(rng, scene.objects[target].shape))
            target_ref = _pair_reference(rng, scene, target, group, source, eb_rule=eb_rule)
            if target_ref is None:
                continue
            task = replace(task, target_ref=target_ref)
            return scene, _spatial_words(rng, scene, task, eb_wording)
        if references and rng.random() < references:
            target_ref = language.pick_reference(rng, language.clear_references(scene, target, exclude=source))
            task = replace(task, target_ref=target_ref)
        return scene, task.with_instruction(phrase(scene, task, rng, held_out))
    raise ConstraintError(f"no {kind} episode fits under profile {profile.name!r} in {attempts} attempts")


def _source_group(rng: random.Random, task_kind: Any, shape: str, eb_wording: bool) -> str:
    """What an EB-like scene names its source among: as EB does (``TaskKind.eb_source_group``, else
    the shape), or as the kind's training episodes do (``spatial_source_group``)."""
    if eb_wording:
        return task_kind.eb_source_group or shape
    return str(task_kind.spatial_source_group(rng, shape))


def _pair_reference(
    rng: random.Random, scene: Scene, index: int, group: str, exclude: int | None = None, eb_rule: bool = False
) -> Reference | None:
    """A left / right / front / rear reference to ``index`` among ``group`` that holds with the
    generator's margin, or with ``eb_rule`` by EB's dominant axis (``Reference.dominates``); None
    where none does."""
    if eb_rule:
        options = [
            reference
            for reference in (Reference(relation, group) for relation in language.PAIR_RELATIONS)
            if reference.dominates(scene, exclude) and reference.resolve(scene, exclude) == index
        ]
    else:
        options = [
            reference
            for reference in language.clear_references(scene, index, group, exclude)
            if reference.relation in language.PAIR_RELATIONS
        ]
    return rng.choice(options) if options else None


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
