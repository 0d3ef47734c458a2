"""The task-kind interface and its registry.

A task kind is one subclass of ``TaskKind`` in one module (``alphaspace.tasks.place``, ``.stack``,
``.move``), registered with ``register``. It says, for its tasks:

* ``target``: what the target is: a ``container``, another graspable ``object``, or a ``point``;
* ``steps``: how many steps a plan may have (``range``): the oracle's plan must have a count in it,
  ``validate`` reports a plan outside it, the random policy draws that many actions;
* ``schema``: what each step is (``tasks.schema``: the role whose cell it goes to, the height line
  for its Z, its gripper value; the built-in kinds' is the seven-step pick and place), which the
  answer grammar, its grounding and the Lark export lay a plan out by;
* ``plan``: the oracle's plan with its reasoning (a ``tasks.pick_place.PickAndPlace`` kind, as every
  built-in one, plans the seven-step pick and place onto ``destination``);
* ``check_target``: whether a task's target makes sense in a scene (``TaskError`` when not);
* ``complete``: a sampled episode made whole: the further roles and points its schema names, and
  any turned objects;
* ``target_shape``: the target's shape when a scene is sampled for it (None for a point);
* ``destination`` and ``resting``: where the source goes and where it comes to rest there (the
  oracle's plan and the grounded grammar's height lines);
* ``violations``: the physical rules a plan breaks, as ``validate`` reports them;
* ``frames``, ``held_out_frames``, ``opening_target_frames``, ``eb_frame``: its phrasings;
  ``spatial_source_group``: how an EB-like spatial scene names its source;
* ``conditions`` and ``achieved``: what must hold of the final poses (``tasks.conditions``, in the
  style of RLBench's conditions) and what a success says; ``success``, the physics and kinematic
  judges' verdict from them (a kind may instead judge the trajectory the plan went through), and
  ``check_name`` names it.

What lists or tells kinds apart asks the registry: ``Task``, episode sampling, the planner, the
physics and kinematic judges, ``validate``, the dataset's mix and kind schedule, ``render --kind``,
the Gymnasium env and the evaluation report's columns. The fixed suites and the demo name their own
kinds' episode counts. Adding a kind is one module that registers it, plus its tests.
"""

from __future__ import annotations

import dataclasses
import random
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

from alphaspace.errors import TaskError
from alphaspace.tasks.conditions import Condition, ObjectPose, Verdict, all_hold
from alphaspace.tasks.schema import PICK_AND_PLACE, PlanSchema
from alphaspace.world import CONTAINER, GRID_SIZE

if TYPE_CHECKING:
    from alphaspace.tasks import Task
    from alphaspace.world import Scene, SceneObject


TARGETS = ("container", "object", "point")  # the target types ``TaskKind`` checks and samples itself


class TaskKind:
    """One kind of task; subclass it, set ``name`` and ``target``, and ``register`` an instance."""

    name: ClassVar[str] = ""
    target: ClassVar[str] = "object"
    steps: ClassVar[range] = range(7, 8)
    # What each step of the kind's plans is (``tasks.schema``): the answer grammar, its grounding and
    # the Lark export lay a plan out by it; its step count must be in ``steps``.
    schema: ClassVar[PlanSchema] = PICK_AND_PLACE
    check_name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    # Where the kind stands in ``task_kinds()`` (then registration order): the built-in kinds' order
    # fixes the dataset's kind schedule, so it does not depend on the order modules are imported.
    order: ClassVar[int] = 100
    # The kind's instruction frames ({source}, {target}, {point}); ``held_out_frames`` of them are the
    # held-out suites' only, never a dataset's. The instruction reader (``language.parse_instruction``)
    # reads every registered kind's frames.
    frames: ClassVar[dict[str, str]] = {}
    held_out_frames: ClassVar[frozenset[str]] = frozenset()
    # Frames that open with the target ("into {target}, put {source}"): they take a request form
    # only at their end.
    opening_target_frames: ClassVar[tuple[str, ...]] = ()
    # Frames that are whole sentences of their own: a goal stated ("{source} should be in {target}")
    # or an object named first and then called "it" ("pick up {source}. Then put it into {target}").
    # They take no request form and are drawn only for natural phrasings (``language.natural_phrase``);
    # those in ``held_out_frames`` too are the natural suite's only.
    natural_frames: ClassVar[frozenset[str]] = frozenset()
    # EB-Manipulation's own sentence for the kind (a frame name), where it has one, and what its
    # episodes name the source among (None: the source's shape, "the left star").
    eb_frame: ClassVar[str | None] = None
    eb_source_group: ClassVar[str | None] = None
    # The shape of the fixture the kind works with and no other kind does (a shape sorter), where it
    # has one: an instruction that names it asks for this kind (``tasks.kind_named_by``).
    fixture: ClassVar[str | None] = None
    # The shape of the object the kind's frames that name no source take as their source (a wipe's
    # sponge: "wipe the left area"), where it has one: the scene's one object of that shape.
    tool: ClassVar[str | None] = None
    # The fewest objects the kind's scenes may hold where fewer than the profile's (EB's sorter
    # scenes: the sorter and two objects); None: the profile's.
    fewest_objects: ClassVar[int | None] = None

    def takes(self, obj: SceneObject) -> bool:
        """Whether ``obj`` may be this kind's target (the instruction reader tells kinds of one
        wording apart by it: "put the star into the box" or "... into the shape sorter")."""
        if self.target == "container":
            return obj.is_container
        return self.target == "object" and obj.is_graspable

    def check_target(self, scene: Scene, task: Task) -> None:
        """Raise ``TaskError`` unless ``task``'s target fits this kind in ``scene``."""
        if self.target == "point":
            cell = task.target_cell
            if cell is None or len(cell) != 2 or not all(isinstance(v, int) and 0 <= v < GRID_SIZE for v in cell):
                raise TaskError(f"a {self.name} needs a target cell [x, y] in [0, {GRID_SIZE - 1}], got {cell!r}")
            if task.target_ref is not None:
                raise TaskError(f"a {self.name}'s target is a point, not a referenced object")
            return
        count = len(scene.objects)
        if task.target is None or not 0 <= task.target < count or task.target == task.source:
            raise TaskError(f"target index {task.target!r} must be another object in [0, {count - 1}]")
        target = scene.objects[task.target]
        if self.target == "container" and not target.is_container:
            raise TaskError(f"a {self.name} target must be a container, got the {target.name}")
        if self.target == "object" and not target.is_graspable:
            raise TaskError(f"a {self.name} target must not be a container, got the {target.name}")

    def target_shape(self, rng: random.Random, graspable: list[str]) -> str | None:
        """The target's shape for a sampled scene (``graspable``: the shapes still unused, shuffled;
        take one by popping it), or None when the target is a point."""
        if self.target == "point":
            return None
        return CONTAINER if self.target == "container" else graspable.pop()

    def spatial_shapes(
        self, rng: random.Random, first: str, second: str, others: Sequence[str]
    ) -> tuple[list[str], tuple[int, ...]]:
        """The shapes of an EB-like spatial scene (``first`` and ``second``, then ``others``: the
        graspable shapes shuffled) and the indices among them the target may be: two objects of
        ``first`` (the source and its twin), and two containers (place), two objects of ``second``
        (stack) or two other objects (a point's kind)."""
        target_shape = {"container": CONTAINER, "object": second}.get(self.target)
        if target_shape is None:
            return [first, first, *others[:2]], ()
        return [first, first, target_shape, target_shape], (2, 3)

    def spatial_source_group(self, rng: random.Random, shape: str) -> str:
        """What an EB-like spatial scene names its source among: its ``shape`` ("the left cube"), or
        ``object`` ("the left object")."""
        return shape

    # Whether the kind lays out its own scenes (``sample``) rather than through the generic samplers,
    # which draw the source first among graspable shapes and the target by ``target_shape``.
    own_scenes: ClassVar[bool] = False

    def sample(
        self, rng: random.Random, profile: Any, spatial: bool = False, attempts: int = 200
    ) -> tuple[Scene, int, int] | None:
        """A scene of the kind's own layout and its (source, target) indices, for a kind with
        ``own_scenes`` (a wipe's: its source is a tool no instruction names); ``spatial``: EB's
        scene. None where none fits in ``attempts``."""
        raise TaskError(f"the {self.name} kind draws its scenes through the generic samplers")

    def complete(self, rng: random.Random, scene: Scene, task: Task, profile: Any) -> tuple[Scene, Task] | None:
        """A sampled episode made whole for this kind (``sample_episode`` and
        ``sample_spatial_episode`` call it once the source and the target are drawn): a kind with
        further roles or points (``schema``) draws them here, and may turn objects (their yaw);
        None to draw another scene. The built-in kinds need nothing and draw nothing."""
        return scene, task

    def destination(self, scene: Scene, task: Task) -> tuple[int, int]:
        """Fine (x, y) where the source should end up."""
        if self.target == "point":
            assert task.target_cell is not None
            return task.target_cell
        assert task.target is not None
        target = scene.objects[task.target]
        return target.x, target.y

    def resting(self, scene: Scene, task: Task) -> tuple[str, int]:
        """Where the source comes to rest, as the release line names it, and that height (the pick
        and place's: ``pick_place.rest_on``)."""
        raise TaskError(f"the {self.name} kind says nothing of where its source comes to rest")

    def plan(self, scene: Scene, task: Task) -> Any:
        """The oracle's ``Plan`` (``world.Plan``) for a checked ``task`` of this kind (the seven-step
        pick and place for a ``pick_place.PickAndPlace`` kind)."""
        raise TaskError(f"the {self.name} kind has no oracle plan")

    def violations(self, scene: Scene, task: Task, plan: Any) -> list[tuple[str, str]]:
        """The physical rules ``plan`` breaks, as ``validate`` reports them by kind: a step count
        outside ``steps``, and a gripper value other than the one its ``schema`` gives the step (a
        ``pick_place.PickAndPlace`` kind adds the pick and place's rules)."""
        if len(plan.actions) not in self.steps:
            return [("steps", f"{len(plan.actions)} steps; the {self.name} kind's plans have {_counts(self.steps)}")]
        grippers = tuple(action.gripper for action in plan.actions)
        if len(grippers) == self.schema.count and grippers != self.schema.grippers:
            expected = list(self.schema.grippers)
            return [("gripper-sequence", f"gripper values {list(grippers)}, expected {expected}")]
        return []

    def conditions(self, scene: Scene, task: Task) -> Sequence[Condition]:
        """What must hold of the final poses for ``task`` to have succeeded (``tasks.conditions``),
        in the order they are checked."""
        raise TaskError(f"the {self.name} kind defines neither conditions nor its own success")

    def achieved(self, scene: Scene, task: Task) -> str:
        """What a success says ("the red cube rests inside the blue container")."""
        return f"the {scene.objects[task.source].name} is where the {self.name} puts it"

    def success(self, scene: Scene, task: Task, poses: Sequence[ObjectPose], trajectory: Sequence[Any] = ()) -> Verdict:
        """(success, why) from the final ``poses`` and the steps' feedback the plan went through: by
        default every one of ``conditions`` holds (why: the first that does not, else ``achieved``)."""
        return all_hold(scene, poses, self.conditions(scene, task), self.achieved(scene, task))


REGISTRY: dict[str, TaskKind] = {}


def judge(scene: Scene, task: Task, poses: list[ObjectPose], trajectory: Sequence[Any] = ()) -> tuple[bool, str, str]:
    """(success, the check's name, why) for ``task`` given the final ``poses`` and the executed
    steps' feedback (``trajectory``), by the task kind's ``success``."""
    kind = get_kind(task.kind)
    success, reason = kind.success(scene, task, poses, trajectory)
    return success, kind.check_name, reason


def register(kind: TaskKind) -> TaskKind:
    """Add ``kind`` to the registry (a name already there is replaced: a kind's module re-imported)."""
    # A target of another type (an area to wipe, a sorter) is the kind's own to check and to sample.
    own = all(getattr(type(kind), name) is not getattr(TaskKind, name) for name in ("check_target", "target_shape"))
    if not kind.name or (kind.target not in TARGETS and not own):
        raise TaskError(
            f"a task kind needs a name and a target in {TARGETS} (or its own check_target and target_shape), "
            f"got {kind.name!r}, {kind.target!r}"
        )
    if not isinstance(kind.steps, range) or not kind.steps or kind.steps.start < 1 or kind.steps.step != 1:
        raise TaskError(f"the {kind.name} kind's steps must be a non-empty range of counts from 1, got {kind.steps!r}")
    if kind.schema.count not in kind.steps:
        raise TaskError(f"the {kind.name} kind's schema has {kind.schema.count} steps, outside its range {kind.steps}")
    REGISTRY[kind.name] = kind
    return kind


def _counts(steps: range) -> str:
    return str(steps.start) if len(steps) == 1 else f"{steps.start} to {steps.stop - 1}"


def unregister(name: str) -> None:
    REGISTRY.pop(name, None)


def task_kinds() -> tuple[str, ...]:
    """The registered kinds' names, by their ``order``, then in registration order."""
    names = list(REGISTRY)
    return tuple(sorted(names, key=lambda name: (REGISTRY[name].order, names.index(name))))


def kind_for_target(target: str) -> str:
    """The first registered kind (``task_kinds`` order) whose target is ``target`` (``TARGETS``): how a
    row that names only its objects, as the published format's do, says which kind it is."""
    found = next((name for name in task_kinds() if REGISTRY[name].target == target), None)
    if found is None:
        raise TaskError(f"no registered task kind has a {target} target")
    return found


def get_kind(name: str) -> TaskKind:
    try:
        return REGISTRY[name]
    except KeyError:
        raise TaskError(f"unknown task kind {name!r}; allowed: {', '.join(task_kinds())}") from None


def plan_violations(scene: Scene, task: Task, plan: Any) -> list[tuple[str, str]]:
    """The rules ``plan`` breaks for ``task`` in ``scene`` (``TaskKind.violations``). A plan from a
    scene whose held object is the source goes on from the grasp (``PlanSchema.from_grasp``): it is
    checked as the whole plan it completes, the kind's own steps up to the grasp and then its steps,
    in the scene with nothing held."""
    kind = get_kind(task.kind)
    if scene.held is None or scene.held != task.source:
        return kind.violations(scene, task, plan)
    free = dataclasses.replace(scene, held=None)
    grasp = kind.plan(free, task).actions[: kind.schema.grasp_steps]
    return kind.violations(free, task, dataclasses.replace(plan, actions=(*grasp, *plan.actions)))


def step_counts(kind: TaskKind) -> frozenset[int]:
    """The step counts ``kind``'s plans may have: its ``steps``, and its steps after the grasp (a
    plan from a scene whose held object is the source)."""
    return frozenset((*kind.steps, *(count - kind.schema.grasp_steps for count in kind.steps)))
