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
from alphaspace.errors import ParseError, TaskError
from alphaspace.evaluation.runner import EvalResult, markdown_table
from alphaspace.judging.kinematic import kinematic_execute
from alphaspace.policies import RandomPolicy
from alphaspace.tasks import Task, parse_instruction, sample_episode, sample_spatial_episode
from alphaspace.tasks.conditions import TABLE
from alphaspace.tasks.kinds import TaskKind, get_kind, register, task_kinds, unregister
from alphaspace.tasks.language import held_out_parts, is_held_out
from alphaspace.tasks.pick_place import PickAndPlace, pick_and_place
from alphaspace.tasks.schema import PICK_AND_PLACE, PlanSchema, StepSpec
from alphaspace.world import CLOSED, OPEN, Action, Plan, get_profile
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
    assert task_kinds() == ("place", "stack", "move", "lift") and get_kind("lift") is lift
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
    assert " | move | lift | " in table.splitlines()[0]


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
    assert hover.violations(scene, task, seven) == [("steps", "7 steps, expected 8 to 9")]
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
    # Read with the step counts the registered kinds allow: seven, eight and nine while hover is one.
    assert tokens.kind_step_counts() == {7, 8, 9}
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
    with pytest.raises(ParseError, match="the answer has 8 steps, expected 7"):
        tokens.parse_answer(answer)


def test_an_unregistered_kind_is_refused():
    assert "lift" not in task_kinds()
    with pytest.raises(TaskError, match="unknown task kind 'lift'"):
        Task("lift", 0, target_cell=(1, 1))
    with pytest.raises(TaskError, match="needs a name and a target"):
        register(type("Nameless", (TaskKind,), {})())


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
