"""A task kind is one module implementing ``TaskKind``: a toy kind defined only here (``lift``: carry
an object high and set it down at a point) is sampled, worded, planned, judged and tabulated by the
same code as the built-in kinds once it is registered."""

import dataclasses
import math
import random
from typing import ClassVar

import pytest

from alphaspace import planner, tokens
from alphaspace.dataset import GenerateConfig, generate, load
from alphaspace.decoding import AnswerGrammar
from alphaspace.errors import ParseError, SceneError, TaskError
from alphaspace.evaluation.runner import EvalResult, markdown_table
from alphaspace.judging.kinematic import kinematic_execute
from alphaspace.policies import OraclePolicy, RandomPolicy, respond
from alphaspace.serve.eb import step_words
from alphaspace.tasks import Task, free_cell, parse_instruction, sample_episode, sample_spatial_episode
from alphaspace.tasks.conditions import TABLE
from alphaspace.tasks.kinds import TaskKind, get_kind, register, task_kinds, unregister
from alphaspace.tasks.language import held_out_parts, is_held_out
from alphaspace.tasks.pick_place import PickAndPlace, pick_and_place, pick_place_values
from alphaspace.tasks.schema import PICK_AND_PLACE, Facts, PlanSchema, StepSpec
from alphaspace.world import CLOSED, OPEN, YAW_BINS, YAW_DEGREES, Action, Plan, SceneObject, canonical_yaw, get_profile
from test_policies import _walk

LIFT_HEIGHT = 40


class Lift(PickAndPlace):
    name = "lift"
    target = "point"
    check_name = "carried_high_to_the_point"
    summary = "carry a graspable object at least 40 units high and set it down at a point"
    frames: ClassVar[dict[str, str]] = {
        "lift-to": "lift {source} high and set it down at {point}",
        "raise": "raise {source} over to {point}",
    }
    held_out_frames = frozenset({"raise"})

    def success(self, scene, task, poses, trajectory=()):
        source = poses[task.source]
        highest = max((step.action[2] for step in trajectory if len(step.action) > 2), default=0)
        distance = math.hypot(source.position[0] - task.target_cell[0], source.position[1] - task.target_cell[1])
        if highest < LIFT_HEIGHT:
            return False, f"the gripper rose to {highest}, under {LIFT_HEIGHT}"
        if tuple(source.touching) != (TABLE,) or distance > 2:
            return False, f"the {source.name} is {distance:.1f} units from the point"
        return True, f"the {source.name} was lifted to {highest} and stands at the point"


@pytest.fixture
def lift():
    kind = register(Lift())
    yield kind
    unregister("lift")


def _capped(plan, top):
    """``plan`` with no step higher than ``top``."""
    return Plan(tuple(Action(a.x, a.y, min(a.z, top), a.roll, a.pitch, a.yaw, a.gripper) for a in plan.actions))


def test_a_registered_kind_is_listed_checked_planned_and_judged(lift):
    assert task_kinds() == ("place", "stack", "move", "sort", "wipe", "lift") and get_kind("lift") is lift
    scene, task = sample_episode(random.Random(3), "lift", get_profile("default"))
    assert task.kind == "lift" and task.target is None and task.target_cell is not None
    assert task.family.split("/")[:2] == ["lift", "lift-to"] and " high and set it down at " in task.instruction
    spatial_scene, spatial = sample_spatial_episode(random.Random(4), "lift", get_profile("default"))
    assert spatial.kind == "lift" and spatial.source_ref is not None and len(spatial_scene.objects) == 4
    with pytest.raises(TaskError, match="a lift needs a target cell"):
        Task("lift", task.source, target_cell=None).check(scene)
    plan = planner.plan(scene, task)
    assert (plan.actions[-1].x, plan.actions[-1].y) == task.target_cell and "Target: [" in plan.reasoning
    assert max(a.z for a in plan.actions) >= LIFT_HEIGHT  # this scene's oracle carries it high enough
    high = kinematic_execute(scene, task, plan)
    low = kinematic_execute(scene, task, _capped(plan, LIFT_HEIGHT - 1))
    assert low.check == high.check == "carried_high_to_the_point"
    assert high.success, high.describe()
    assert not low.success and f"rose to {LIFT_HEIGHT - 1}, under {LIFT_HEIGHT}" in low.reason  # the trajectory


def test_the_instruction_reader_reads_a_registered_kind(lift):
    scene, task = sample_episode(random.Random(3), "lift", get_profile("default"))
    read = parse_instruction(scene, task.instruction)
    assert (read.kind, read.source, read.target, read.target_cell) == ("lift", task.source, None, task.target_cell)
    assert read.family.startswith("lift/lift-to/")
    assert "raise" in held_out_parts() and is_held_out("lift/raise/plain/brackets")
    unregister("lift")
    assert "raise" not in held_out_parts()
    with pytest.raises(TaskError, match="matches none of our phrasings"):
        parse_instruction(scene, task.instruction)


def test_a_registered_kind_reaches_the_dataset_and_the_report(lift, tmp_path):
    config = GenerateConfig(samples=24, mix={"lift": 1, "move": 1}, seed=2)
    generate(config, tmp_path / "ds", workers=1, progress=False)
    rows = load(tmp_path / "ds")["train"]
    assert set(rows["task_kind"]) == {"lift", "move", "refusal"}
    borrowed = {f.split("/")[0] for f, k in zip(rows["family"], rows["task_kind"], strict=True) if k == "refusal"}
    assert borrowed <= {"lift", "move", "unsupported", "sequence"}  # a refusal words the dataset's own kinds
    families = {f for f, k in zip(rows["family"], rows["task_kind"], strict=True) if k == "lift"}
    assert families and all(f.split("/")[1] == "lift-to" for f in families)  # "raise" is held out
    table = markdown_table([EvalResult("toy", "oracle", "kinematic", [])])
    assert " | move | sort | wipe | lift | " in table.splitlines()[0]


class Hover(Lift):
    """A lift whose plan ends with one more step, back up over the point at the safe height: eight
    steps, its own plan and its own plan schema."""

    name = "hover"
    steps = range(8, 10)
    check_name = "carried_high_to_the_point"
    schema = PlanSchema("hover", (*PICK_AND_PLACE.steps, StepSpec("target", "safe", OPEN)), PICK_AND_PLACE.heights)

    def plan(self, scene, task):
        made = pick_and_place(scene, task)
        last = made.actions[-1]
        over = Action(last.x, last.y, made.actions[0].z, last.roll, last.pitch, last.yaw, last.gripper)
        return Plan((*made.actions, over), made.reasoning)


@pytest.fixture
def hover():
    kind = register(Hover())
    yield kind
    unregister("hover")


def test_a_kind_plans_its_own_steps_and_its_range_is_checked(hover):
    scene, task = sample_episode(random.Random(5), "hover", get_profile("default"))
    plan = planner.plan(scene, task)
    assert len(plan.actions) == 8 and plan.actions[-1].z == plan.actions[0].z
    assert all(8 <= len(RandomPolicy(seed).plan(scene, task).actions) <= 9 for seed in range(6))
    seven = pick_and_place(scene, task)
    assert hover.violations(scene, task, seven) == [("steps", "7 steps; the hover kind's plans have 8 to 9")]
    hover.steps = range(9, 10)  # a plan outside the kind's own range is the kind's bug
    try:
        with pytest.raises(TaskError, match="planned 8 steps, outside its range"):
            planner.plan(scene, task)
    finally:
        del hover.steps
    with pytest.raises(TaskError, match="steps must be a non-empty range"):
        register(type("Stepless", (Lift,), {"name": "stepless", "steps": range(0)})())
    with pytest.raises(TaskError, match="schema has 8 steps, outside its range"):
        register(type("Short", (Hover,), {"name": "short", "steps": range(7, 8)})())
    assert "stepless" not in task_kinds() and "short" not in task_kinds()


def test_a_kind_with_eight_steps_has_its_answer_read_and_its_grammar_laid_out_by_its_schema(hover, tokenizer):
    scene, task = sample_episode(random.Random(5), "hover", get_profile("default"))
    plan = planner.plan(scene, task)
    answer = tokens.encode_answer(plan)
    # Read with the step counts the registered kinds allow: seven, eight and nine while hover is one,
    # and each less the three up to the grasp (a plan from a scene whose held object is the source).
    assert tokens.kind_step_counts() == {7, 8, 9, 4, 5, 6}
    assert tokens.parse_answer(answer).actions == plan.actions
    assert hover.violations(scene, task, plan) == []
    opened = Plan((*plan.actions[:7], dataclasses.replace(plan.actions[7], gripper=CLOSED)), plan.reasoning)
    assert hover.violations(scene, task, opened)[0][0] == "gripper-sequence"
    lines = [tokens.compact_line(scene.objects[k]) for k in tokens.compact_order(scene)]
    point = tokens.named_point_line(task.instruction)
    own = AnswerGrammar(tokenizer, reasoning_budget=4000, schema=hover.schema).grounded(lines, point, task.instruction)
    assert own.steps == 8
    state = _walk(own, tokenizer, answer)
    assert state is not None and own.is_final(state)
    # The pick and place's grammar has no eighth step; the kind's own holds the eighth's values.
    seven = AnswerGrammar(tokenizer, reasoning_budget=4000).grounded(lines, point, task.instruction)
    assert _walk(seven, tokenizer, answer) is None
    step8 = answer.splitlines()[-1]
    assert _walk(own, tokenizer, answer.replace(step8, step8.replace(", 60, 90, 1]", ", 60, 90, 0]"))) is None
    unregister("hover")
    with pytest.raises(ParseError, match="the answer has 8 steps, expected one of 4, 7"):
        tokens.parse_answer(answer)


def test_an_unregistered_kind_is_refused():
    assert "lift" not in task_kinds()
    with pytest.raises(TaskError, match="unknown task kind 'lift'"):
        Task("lift", 0, target_cell=(1, 1))
    with pytest.raises(TaskError, match="needs a name and a target"):
        register(type("Nameless", (TaskKind,), {})())
    with pytest.raises(TaskError, match="or its own check_target and target_shape"):
        register(type("Areal", (TaskKind,), {"name": "areal", "target": "area"})())
    own = {"name": "areal", "target": "area", "check_target": lambda *a: None, "target_shape": lambda *a: "cube"}
    assert register(type("Areal", (TaskKind,), own)()).target == "area"  # a target type of the kind's own
    unregister("areal")


def test_the_task_layer_imports_no_planner_judge_or_simulator():
    """``alphaspace.tasks`` (kinds, their skill, conditions, language) sits below the planner, the
    judges, the simulator and the decoders: none of its modules imports them, not even when called."""
    import ast
    from pathlib import Path

    import alphaspace.tasks

    above = ("alphaspace.planner", "alphaspace.sim", "alphaspace.judging", "alphaspace.decoding", "alphaspace.policies")
    for path in Path(alphaspace.tasks.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            else:
                continue
            assert not [n for n in names if n.startswith(above)], (path.name, names)


def test_a_model_decodes_a_kind_with_its_own_plan_schema(hover, tmp_path):
    from alphaspace.policies import ModelPolicy
    from alphaspace.world import Refusal
    from train_helpers import tiny_checkpoint

    policy = ModelPolicy(tiny_checkpoint(tmp_path / "tiny"))
    scene, task = sample_episode(random.Random(5), "hover", get_profile("default"))
    assert policy.grammar_for(scene, task).steps == 8  # the task's kind's schema
    assert policy.grammar_for(scene, task.instruction).steps == 7  # words alone: the pick and place's
    answer = policy.plan(scene, task)
    assert isinstance(answer, Refusal) or len(answer.actions) == 8
    if not isinstance(answer, Refusal):  # the eighth step as the schema lays it out: over the point, open
        assert (answer.actions[7].x, answer.actions[7].y) == task.target_cell and answer.actions[7].gripper == OPEN


def _turn(source):
    """The gripper's yaw bin to grasp ``source`` across its faces: a cube repeats every 90 degrees,
    so the least of its yaws from the default top-down grasp (90); any other shape is not turned."""
    quarter = 90 // YAW_DEGREES
    offset = (source.yaw + quarter // 2) % quarter - quarter // 2 if source.shape == "cube" else 0
    return offset, 90 + offset


def tour_values(chosen, tallest):
    """The pick and place's height lines, then the turn the source's yaw asks for."""
    lines, values = pick_place_values(chosen, tallest)
    offset, turn = _turn(chosen["source"])
    return [*lines, f"Turn = 90 {'-' if offset < 0 else '+'} {abs(offset)} = {turn}"], (*values, turn)


class Tour(PickAndPlace):
    """A toy kind with a plan of its own shape: grasp a turned cube across its faces (the gripper
    turned to the cube's yaw, as the reasoning's ``Turn`` line computes it), carry it over a third
    object (the ``via`` role) and through the two points the instruction names, then drop it into a
    container and rise: eleven steps, three roles, a list of points and a non-zero yaw."""

    name = "tour"
    target = "container"
    check_name = "object_in_container"
    steps = range(11, 12)
    schema = PlanSchema(
        "tour",
        (
            StepSpec("source", "safe", OPEN, yaw="turn"),
            StepSpec("source", "grasp", OPEN, yaw="turn"),
            StepSpec("source", "grasp", CLOSED, yaw="turn"),
            StepSpec("source", "safe", CLOSED, yaw="turn"),
            StepSpec("via", "safe", CLOSED),
            StepSpec("point 1", "safe", CLOSED),
            StepSpec("point 2", "safe", CLOSED),
            StepSpec("target", "safe", CLOSED),
            StepSpec("target", "release", CLOSED),
            StepSpec("target", "release", OPEN),
            StepSpec("target", "safe", OPEN),
        ),
        ("grasp", "safe", "release", "turn"),
        roles=("source", "target", "via"),
        values=tour_values,
    )

    frames: ClassVar[dict[str, str]] = {"tour": "take {source} past {via} over {points} and drop it into {target}"}

    def conditions(self, scene, task):
        return get_kind("place").conditions(scene, task)

    def complete(self, rng, scene, task, profile):
        """The source turned by a random yaw, another object to pass over and two free points."""
        others = [k for k in range(len(scene.objects)) if k not in (task.source, task.target)]
        points = [free_cell(rng, scene, task.source, profile) for _ in range(2)]
        if not others or None in points:
            return None
        objects = list(scene.objects)
        source = objects[task.source]
        objects[task.source] = dataclasses.replace(source, yaw=canonical_yaw(source.shape, rng.randrange(YAW_BINS)))
        task = dataclasses.replace(task, roles={"via": rng.choice(others)}, points=tuple(points))
        return dataclasses.replace(scene, objects=tuple(objects)), task

    def plan(self, scene, task):
        """The reasoning as the grounded header writes it: the tallest, source and target lines,
        then the via's and the points', then the value lines; the steps from them."""
        made = pick_and_place(scene, task)
        quoted = made.reasoning.splitlines()[:-3]
        source, via = scene.objects[task.source], scene.objects[task.role("via")]
        target = scene.objects[task.target]
        tallest = scene.objects[tokens.compact_order(scene)[0]]
        facts = {
            name: Facts(o.x, o.y, o.height, o.shape, o.yaw) for name, o in (("source", source), ("target", target))
        }
        values, (grasp_z, safe_z, release_z, turn) = tour_values(facts, Facts(0, 0, tallest.height))
        lines = [
            *quoted,
            f"Via: {tokens.compact_line(via)}",
            *(f"Point {k}: {tokens.point_line(*point)}" for k, point in enumerate(task.points, 1)),
            *values,
        ]
        at = {"source": (source.x, source.y), "via": (via.x, via.y), "target": (target.x, target.y)}
        z = {"grasp": grasp_z, "safe": safe_z, "release": release_z}
        actions = []
        for spec in self.schema.steps:
            x, y = task.points[spec.point] if spec.point is not None else at[spec.at]
            actions.append(Action(x, y, z[spec.z], 0, 60, turn if spec.yaw else 90, spec.gripper))
        return Plan(tuple(actions), "\n".join(lines))


@pytest.fixture
def tour():
    kind = register(Tour())
    yield kind
    unregister("tour")


def _tour_episode(seed=11):
    """A place episode's scene with its source a cube turned 36 degrees, and a tour of it past
    another object and through two free points."""
    rng = random.Random(seed)
    profile = get_profile("default")
    while True:
        scene, task = sample_episode(rng, "place", profile)
        source = scene.objects[task.source]
        others = [k for k in range(len(scene.objects)) if k not in (task.source, task.target)]
        points = [free_cell(rng, scene, task.source, profile) for _ in range(2)]
        if source.shape == "cube" and others and None not in points:
            break
    objects = list(scene.objects)
    objects[task.source] = dataclasses.replace(source, yaw=12)
    scene = dataclasses.replace(scene, objects=tuple(objects))
    names = [f"the {scene.objects[k].name}" for k in (task.source, others[0], task.target)]
    (ax, ay), (bx, by) = points
    instruction = f"take {names[0]} past {names[1]} over [{ax}, {ay}] and [{bx}, {by}] and drop it into {names[2]}"
    return scene, Task(
        "tour", task.source, task.target, None, instruction, roles={"via": others[0]}, points=tuple(points)
    )


def test_a_kind_of_eleven_steps_three_roles_points_and_a_yaw_goes_through_every_stage(tour, tokenizer):
    scene, task = _tour_episode()
    task.check(scene)
    assert Task.from_dict(task.to_dict()) == task and task.to_dict()["roles"] == {"via": task.role("via")}
    plan = planner.plan(scene, task)  # the planner checks the count against the kind's range
    assert len(plan.actions) == 11 and {a.yaw for a in plan.actions[:4]} == {102} and plan.actions[4].yaw == 90
    assert [(a.x, a.y) for a in plan.actions[5:7]] == list(task.points) and "Turn = 90 + 12 = 102" in plan.reasoning
    assert "<|yaw-12|>" in tokens.encode_compact(scene, "x") and tour.violations(scene, task, plan) == []
    answer = tokens.encode_answer(plan)
    assert tokens.parse_answer(answer) == plan  # 11 is a registered kind's count
    assert len(RandomPolicy(0).plan(scene, task).actions) == 11
    # The answer grammar lays out the kind's eleven steps, and grounded, its header quotes the via's
    # line and the points the instruction names and computes the turn from the source's yaw.
    grammar = AnswerGrammar(tokenizer, reasoning_budget=4000, schema=tour.schema)
    state = _walk(grammar, tokenizer, answer)
    assert grammar.steps == 11 and state is not None and grammar.is_final(state)
    lines = [tokens.compact_line(scene.objects[k]) for k in tokens.compact_order(scene)]
    grounded = grammar.grounded(lines, tokens.named_point_line(task.instruction), task.instruction)
    state = _walk(grounded, tokenizer, answer)
    assert state is not None and grounded.is_final(state)
    wrongs = {
        "Turn = 90 + 12 = 102": ("Turn = 90 + 12 = 103", "Turn = 90 + 11 = 101"),  # a wrong sum, a wrong yaw
        ", 60, 102, 1]": (", 60, 99, 1]",),  # a yaw that is not the turn's
        ", 60, 90, 1]": (", 60, 102, 1]",),  # the release turned
    }
    for right, changes in wrongs.items():
        for wrong in changes:
            if wrong != right:
                assert _walk(grounded, tokenizer, answer.replace(right, wrong, 1)) is None, wrong
    other = next(k for k in range(len(scene.objects)) if k not in (task.source, task.target, task.role("via")))
    swapped = answer.replace(
        tokens.compact_line(scene.objects[task.role("via")]), tokens.compact_line(scene.objects[other])
    )
    assert _walk(grounded, tokenizer, swapped) is None  # another via line, but the fifth step still at the first
    assert Tour.schema.grounds
    # The Lark export, read by llguidance, takes the answer and not one turned the wrong way.
    import llguidance.hf

    from alphaspace.decoding.lark import grounded_lark
    from test_lark_export import _accepts

    lark = grounded_lark(tokenizer, lines, tokens.named_point_line(task.instruction), task.instruction, 11, tour.schema)
    lltokenizer = llguidance.hf.from_tokenizer(tokenizer)
    assert _accepts(lltokenizer, tokenizer, lark, answer)
    for wrong in (answer.replace(", 60, 102, 1]", ", 60, 99, 1]", 1), swapped):
        assert not _accepts(lltokenizer, tokenizer, lark, wrong)
    # Both judges: the oracle's tour ends in the container; one that never lets go does not.
    outcome = kinematic_execute(scene, task, plan)
    assert outcome.success and outcome.check == "object_in_container", outcome.describe()
    held = Plan((*plan.actions[:9], *(dataclasses.replace(a, gripper=CLOSED) for a in plan.actions[9:])))
    assert not kinematic_execute(scene, task, held).success
    (response,) = respond(OraclePolicy(), [(scene, task)])
    assert response.plan == plan and response.answer == answer
    said = step_words(plan)  # EB's language plan, from the steps themselves
    assert len(said) == 11 and said[0].endswith("turned to yaw 102") and said[2] == "close the gripper"
    assert said[4].endswith("turned to yaw 90") and said[9] == "open the gripper"
    assert " | tour | " in markdown_table([EvalResult("toy", "oracle", "kinematic", [])]).splitlines()[0]


def test_a_kind_says_what_it_lacks(tour):
    """A role the kind lacks, a missing one, a wrong number of points, a plan longer than the kind
    allows and a yaw out of range: each error names the kind (or the object) and the limit."""
    scene, task = _tour_episode()
    assert Task("move", 0, points=[(3, 4)]) == Task("move", 0, target_cell=(3, 4))  # a move's one point
    with pytest.raises(TaskError, match=r"the place kind has no role 'via' \(its other roles: none besides"):
        Task("place", task.source, task.target, roles={"via": 0}).check(scene)
    with pytest.raises(TaskError, match=r"the tour kind has no role 'over' \(its other roles: via\)"):
        dataclasses.replace(task, roles={"over": task.role("via")}).check(scene)
    with pytest.raises(TaskError, match=r"names each of its roles \['via'\] once, got \[\]"):
        dataclasses.replace(task, roles=()).check(scene)
    with pytest.raises(TaskError, match="a tour task has 2 points, got 1"):
        dataclasses.replace(task, points=task.points[:1]).check(scene)
    with pytest.raises(TaskError, match="the via must be another object"):
        dataclasses.replace(task, roles={"via": task.source}).check(scene)
    plan = planner.plan(scene, task)
    longer = Plan((*plan.actions, plan.actions[-1]), plan.reasoning)
    assert tour.violations(scene, task, longer) == [("steps", "12 steps; the tour kind's plans have 11")]
    with pytest.raises(SceneError, match=r"yaw of the red moon \(bins of 3 degrees\) must be in \[0, 119\], got 120"):
        SceneObject("red", "moon", 10, 10, 5, yaw=120)
    with pytest.raises(TaskError, match="step 1 takes its yaw from 'spin', not a value line"):
        PlanSchema("bad", (StepSpec("source", "safe", OPEN, yaw="spin"),), ("safe",))
    with pytest.raises(TaskError, match="must go to one of"):
        PlanSchema("bad", (StepSpec("via", "safe", OPEN),), ("safe",))


def test_a_kind_of_its_own_shape_is_generated_validated_trained_on_and_answered(tour, tmp_path):
    """The toy kind's episodes are sampled (its hook draws the further role, the points and the
    yaw), worded, written to a dataset that validates, trained on for a few steps, and answered by
    the trained model under the kind's grounded grammar; the oracle's tour succeeds in physics."""
    from alphaspace.policies import ModelPolicy
    from alphaspace.sim import execute
    from alphaspace.train.sft import train
    from alphaspace.validate import check_row
    from test_train_sft import _config

    config = GenerateConfig(samples=32, mix={"tour": 1}, seed=4, shard_size=32, validation_fraction=0.1)
    generate(config, tmp_path / "ds", workers=1, progress=False)
    rows = load(tmp_path / "ds")["train"]
    tours = [row for row in rows if row["task_kind"] == "tour"]
    assert tours and all(len(row["solution"]) == 11 for row in tours)
    worded = [row["instruction"].lower() for row in tours if not row["family"].endswith("/nonce")]
    assert worded and all(" past " in text and " over " in text for text in worded)
    assert any("<|yaw-" in row["Conversation"][0]["content"] for row in tours)
    assert [problem for row in rows for problem in check_row(row)] == []  # ``validate``'s check of every row
    result = train(_config(tmp_path / "ds", tmp_path / "run", "max_length=2048"))  # eleven steps are long
    assert result.steps == 3
    policy = ModelPolicy(result.run_dir, max_new_tokens=1500)
    scene, task = sample_episode(random.Random(9), "tour", get_profile("default"))
    assert policy.grammar_for(scene, task).steps == 11
    (response,) = respond(policy, [(scene, task)])
    assert response.error_kind is None, response.error
    assert response.refusal is not None or len(response.plan.actions) == 11
    scene, task = _tour_episode()
    outcome = execute(scene, task, planner.plan(scene, task))
    assert outcome.success, outcome.describe()
