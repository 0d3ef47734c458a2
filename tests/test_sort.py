"""The sort kind: the sorter's holes in the world and the prompt, yaws below each shape's symmetry
period, the oracle's plan and its yaw arithmetic, the instruction reader, and the grounded grammar
and its Lark export, which let a plan quote only the source's own hole and the yaws it computes."""

import dataclasses
import math
import random

import pytest

from alphaspace import planner, tokens
from alphaspace.decoding import AnswerGrammar
from alphaspace.errors import SceneError, TaskError
from alphaspace.lines import hole_line, scene_lines
from alphaspace.tasks import Task, kind_named_by, parse_instruction, sample_episode, sample_spatial_episode
from alphaspace.tasks.kinds import get_kind
from alphaspace.tasks.sort import GRASP_BASE, SORT_SCHEMA, hand_strikes
from alphaspace.world import (
    CLOSED,
    OPEN,
    SORTABLE_SHAPES,
    SORTER,
    SORTER_HEIGHT,
    YAW_PERIODS,
    Scene,
    SceneObject,
    canonical_pose,
    canonical_yaw,
    get_profile,
    grasp_height,
    hole_for,
    sorter_holes,
)
from test_policies import _walk

PROFILE = get_profile("default")


def _scene(cube_yaw=7, sorter_yaw=20):
    return Scene(
        (
            SceneObject("red", "cube", 30, 30, 6, yaw=cube_yaw),
            SceneObject("blue", SORTER, 60, 60, SORTER_HEIGHT, yaw=sorter_yaw),
            SceneObject("green", "star", 25, 70, 5, yaw=3),
        )
    )


@pytest.mark.parametrize(("shape", "period"), [("cube", 30), ("triangular prism", 40), ("star", 24), ("cylinder", 1)])
def test_yaws_stay_within_half_the_shapes_symmetry_period(shape, period):
    assert YAW_PERIODS[shape] == period
    half = period // 2
    for yaw in {0, max(0, half - 1), (120 - half) % 120}:
        assert canonical_yaw(shape, yaw) == yaw
        SceneObject("red", shape, 10, 10, 5, yaw=yaw)
    assert canonical_yaw(shape, period + 3) == canonical_yaw(shape, 3)
    with pytest.raises(SceneError, match=rf"yaw of the red {shape} must be .*got {half or 1}"):
        SceneObject("red", shape, 10, 10, 5, yaw=half or 1)


def test_a_pose_beyond_the_period_is_written_as_its_equal_below_it():
    # a cube turned 135 degrees is the cube turned 45; a cylinder has no yaw
    assert canonical_pose("cube", 10.0, 20.0, 135.0) == (10.0, 20.0, 105)  # -45 degrees
    assert canonical_pose("cylinder", 10.0, 20.0, 77.0)[2] == 0
    # a prism's grasp point is off its centroid: turned a whole period on, the centroid stays put
    x, y, yaw = canonical_pose("triangular prism", 50.0, 50.0, 130 * 3)  # 130 bins = 40 * 3 + 10
    assert yaw == 10
    offset = -6.1 / math.sqrt(3) / 4
    before = (50 + offset * math.cos(math.radians(390)), 50 + offset * math.sin(math.radians(390)))
    after = (x + offset * math.cos(math.radians(30)), y + offset * math.sin(math.radians(30)))
    assert before == pytest.approx(after)


def test_a_sorter_has_one_hole_per_shape_turned_with_it():
    scene = _scene()
    sorter = scene.objects[1]
    holes = sorter_holes(sorter)
    assert [h.shape for h in holes] == list(SORTABLE_SHAPES)
    assert all(canonical_yaw(h.shape, h.yaw) == h.yaw for h in holes)
    assert all(5 < math.hypot(h.x - sorter.x, h.y - sorter.y) < 12 for h in holes)
    turned = sorter_holes(dataclasses.replace(sorter, yaw=50))
    assert [(h.x, h.y) for h in turned] != [(h.x, h.y) for h in holes]
    assert hole_for(sorter, "cube").yaw == 115  # 20 + 5 bins, a cube's 25, is -5
    with pytest.raises(SceneError, match="has no hole for a moon"):
        hole_for(sorter, "moon")
    with pytest.raises(SceneError, match="is no shape sorter"):
        sorter_holes(scene.objects[0])


def test_the_compact_prompt_lists_the_holes_after_their_sorter():
    scene = _scene()
    prompt = tokens.encode_compact(scene, "Put the red cube into the shape sorter.")
    body = prompt.split("<scene>\n")[1].split("\n</scene>")[0].splitlines()
    sorter = scene.objects[1]
    assert body[0] == tokens.compact_line(sorter)  # the tallest
    assert body[1:5] == [hole_line(sorter, hole) for hole in sorter_holes(sorter)]
    assert body[1].startswith("<|cube hole|><|blue|><|yaw-115|>") and body[1].endswith(f" {SORTER_HEIGHT}")
    assert all(token in tokens.SEMANTIC_TOKENS for token in ("<|shape sorter|>", "<|triangular prism hole|>"))
    listed = tuple(scene.objects[k] for k in tokens.compact_order(scene))
    assert tokens.decode_compact(prompt)[0].objects == listed  # the hole lines follow from the sorter's
    assert scene_lines(scene)[:3] == [tokens.compact_line(o) for o in scene.objects]
    with pytest.raises(SceneError, match=r"desk prompt .* cannot write the blue shape sorter \(a sorter's holes"):
        tokens.encode_desk(scene, "x")


def test_the_oracle_grasps_at_the_objects_yaw_and_inserts_at_the_holes():
    scene = _scene()
    task = Task("sort", 0, 1, instruction="Put the red cube into the shape sorter.")
    task.check(scene)
    plan = planner.plan(scene, task)
    hole = hole_for(scene.objects[1], "cube")
    assert len(plan.actions) == SORT_SCHEMA.count == 7
    assert [a.gripper for a in plan.actions] == [OPEN, OPEN, CLOSED, CLOSED, CLOSED, CLOSED, OPEN]
    assert {a.yaw for a in plan.actions[:4]} == {GRASP_BASE + 7} and {a.yaw for a in plan.actions[4:]} == {85}
    assert all((a.x, a.y) == (hole.x, hole.y) for a in plan.actions[4:])
    assert plan.actions[5].z == SORTER_HEIGHT + grasp_height(6) + 1
    # the hole's yaw, -5 bins (115), turns the gripper 5 bins the other way from 90
    assert "Grasp yaw = 90 + 7 = 97" in plan.reasoning and "Insert yaw = 90 + 115 - 120 = 85" in plan.reasoning
    assert f"Hole: {hole_line(scene.objects[1], hole)}" in plan.reasoning
    assert "Release Z = lid 12 + 1 + 1 = 14" in plan.reasoning
    assert get_kind("sort").violations(scene, task, plan) == []
    assert tokens.parse_answer(tokens.encode_answer(plan)) == plan


def test_bad_sort_tasks_say_what_is_wrong():
    scene = _scene()
    moon = Scene((SceneObject("red", "moon", 30, 30, 6), scene.objects[1]))
    with pytest.raises(TaskError, match="has no hole for a moon"):
        Task("sort", 0, 1).check(moon)
    with pytest.raises(TaskError, match="a sort target must be a shape sorter, got the green star"):
        Task("sort", 0, 2).check(scene)
    with pytest.raises(TaskError, match="must be graspable, got the blue shape sorter"):
        Task("place", 1, 0).check(scene)


def test_episodes_are_sampled_as_eb_draws_them_and_read_back():
    for seed in range(20):
        scene, task = sample_spatial_episode(random.Random(seed), "sort", PROFILE, eb_wording=True)
        shapes = sorted(o.shape for o in scene.objects)
        assert len(scene.objects) == 3 and shapes.count(SORTER) == 1 and len(set(shapes) - {SORTER}) == 1
        assert task.instruction.startswith("Put the ") and task.instruction.endswith(" into the shape sorter.")
        assert task.source_ref is not None
        read = parse_instruction(scene, task.instruction)
        assert (read.kind, read.source, read.target) == ("sort", task.source, task.target)
    for seed in range(40):
        scene, task = sample_episode(random.Random(seed), "sort", PROFILE)
        assert scene.objects[task.source].shape in SORTABLE_SHAPES and PROFILE.violations(scene) == []
        assert not hand_strikes(scene.objects[task.source], scene.objects[task.target])
        if not task.family.endswith("/nonce"):
            read = parse_instruction(scene, task.instruction)
            assert (read.kind, read.source, read.target) == ("sort", task.source, task.target), task.instruction
    # "put ... into" reads as a place into a container and as a sort into a sorter
    assert kind_named_by("Put the left star into the shape sorter.") == "sort"
    assert kind_named_by("put the star in the box") is None


def test_the_grounded_grammar_quotes_the_sources_own_hole_and_computes_both_yaws(tokenizer):
    scene, task = sample_spatial_episode(random.Random(3), "sort", PROFILE, eb_wording=True)
    plan = planner.plan(scene, task)
    answer = tokens.encode_answer(plan)
    grammar = AnswerGrammar(tokenizer, reasoning_budget=4000, schema=SORT_SCHEMA)
    grounded = grammar.grounded(scene_lines(scene), None, task.instruction)
    state = _walk(grounded, tokenizer, answer)
    assert state is not None and grounded.is_final(state)
    sorter = scene.objects[task.target]
    own = hole_for(sorter, scene.objects[task.source].shape)
    others = [h for h in sorter_holes(sorter) if h.shape != own.shape]
    grasp = next(line for line in plan.reasoning.splitlines() if line.startswith("Grasp yaw"))
    insert = next(line for line in plan.reasoning.splitlines() if line.startswith("Insert yaw"))
    wrongs = [
        answer.replace(hole_line(sorter, own), hole_line(sorter, others[0])),  # another shape's hole
        answer.replace(grasp, grasp.rsplit(" ", 1)[0] + f" {int(grasp.rsplit(' ', 1)[1]) + 1}"),  # a wrong sum
        answer.replace(insert, insert.replace("= 90 +", "= 91 +")),
        answer.replace(f", 60, {plan.actions[4].yaw}, 0]", f", 60, {plan.actions[0].yaw}, 0]", 1),  # not turned
    ]
    for wrong in wrongs:
        assert wrong != answer and _walk(grounded, tokenizer, wrong) is None
    # The Lark export, read by llguidance, takes the answer and not one through another hole.
    import llguidance.hf

    from alphaspace.decoding.lark import grounded_lark
    from test_lark_export import _accepts

    lark = grounded_lark(tokenizer, scene_lines(scene), None, task.instruction, 7, SORT_SCHEMA)
    lltokenizer = llguidance.hf.from_tokenizer(tokenizer)
    assert _accepts(lltokenizer, tokenizer, lark, answer)
    assert not _accepts(lltokenizer, tokenizer, lark, wrongs[0])


def test_words_alone_that_name_the_sorter_are_decoded_as_a_sort():
    """A served request carries words only: one that names the shape sorter is decoded with the
    sort's plan schema (its hole line and yaws), any other with the pick and place's."""
    from alphaspace.policies.model import schema_for
    from alphaspace.tasks.schema import PICK_AND_PLACE

    assert schema_for("Put the left star into the shape sorter.") is SORT_SCHEMA
    assert schema_for("drop the cube through its hole in the sorter") is SORT_SCHEMA
    assert schema_for("Put the left star into the container.") is PICK_AND_PLACE
    _, task = sample_spatial_episode(random.Random(4), "sort", PROFILE, eb_wording=True)
    assert schema_for(task) is SORT_SCHEMA


def test_the_gymnasium_env_samples_and_judges_a_sort():
    import gymnasium
    import numpy as np

    import alphaspace.sim  # noqa: F401  (registers the env)

    env = gymnasium.make("alphaspace/Manipulation-v0", kind="sort")
    observation, info = env.reset(seed=3)
    assert "<|shape sorter|>" in observation["prompt"] and "hole|>" in observation["prompt"]
    scene = Scene.from_dict(info["scene"])
    task = Task.from_dict(
        {"kind": "sort", "source": int(observation["task"][1]), "target": int(observation["task"][2])}
    )
    task = dataclasses.replace(task, instruction=info["instruction"])
    rewards = [env.step(np.array(action.to_list()))[1] for action in planner.plan(scene, task).actions]
    assert rewards[-1] == 1.0 and rewards[:-1] == [0.0] * 6


def test_a_phrase_never_names_a_hole_and_through_places(tokenizer):
    """The sorter named by its colour alone ("the blue one") names the sorter, not its four holes
    (their lines carry its colour), and "through the shape sorter" says where the object goes: both
    were refusals of the demo's model on held-out words before (ambiguous, not-graspable)."""
    from alphaspace.tasks.language import SOURCE, TARGET, phrase_roles

    assert phrase_roles("push the red cube through the shape sorter")["the shape sorter"] == frozenset({TARGET})
    assert SOURCE in phrase_roles("push the red cube through the shape sorter")["the red cube"]
    scene = _scene()
    grammar = AnswerGrammar(tokenizer, reasoning_budget=4000, schema=SORT_SCHEMA)
    for instruction in ("Pop the red cube into the blue one.", "Push the red cube through the shape sorter."):
        task = Task("sort", 0, 1, instruction=instruction)
        answer = tokens.encode_answer(planner.plan(scene, task))
        assert "ambiguous" not in answer and "Target, the " in answer
        grounded = grammar.grounded(scene_lines(scene), None, instruction)
        state = _walk(grounded, tokenizer, answer)
        assert state is not None and grounded.is_final(state), instruction


def test_eb_manipulations_own_sorter_requests_read_as_sorts():
    """The shape-sorter requests EmbodiedBench's own planner builds (the fixture its prompt code
    wrote, ``tests/fixtures/eb_requests``): the query's instruction, without its final period, asks
    for a sort, and in an EB-like scene of two stars it names the left one."""
    import json
    from pathlib import Path

    from alphaspace.serve.app import read_messages
    from alphaspace.serve.eb import read_eb_request

    fixture = Path(__file__).parent / "fixtures" / "eb_requests" / "requests.json"
    requests = [r for r in json.loads(fixture.read_text()) if "shape sorter" in r["expect"]["instruction"]]
    assert requests
    scene = Scene(
        (
            SceneObject("red", "star", 40, 20, 5),
            SceneObject("blue", "star", 45, 70, 5),
            SceneObject("green", SORTER, 70, 45, SORTER_HEIGHT),
        )
    )
    for request in requests:
        read = read_eb_request(read_messages(request["messages"]))
        assert read is not None and read.instruction == request["expect"]["instruction"]
        assert kind_named_by(read.instruction) == "sort"
        task = parse_instruction(scene, read.instruction)
        assert (task.kind, task.target) == ("sort", 2)
        assert task.source == 0  # "the left star": the smaller y
