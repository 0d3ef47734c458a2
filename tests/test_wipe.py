"""The wipe kind: its scenes as EB draws them, the areas' ends and dirt, the oracle's sweep, the
words that name an area, and the grounded grammar's tool source, end lines and sweep yaw."""

from __future__ import annotations

import random

import pytest

from alphaspace import planner, tokens
from alphaspace.decoding import AnswerGrammar
from alphaspace.errors import SceneError, TaskError
from alphaspace.lines import end_line, scene_lines
from alphaspace.shapes import area_polygon, dirt_spots, wiped
from alphaspace.tasks import Task, kind_named_by, parse_instruction, sample_episode, sample_spatial_episode
from alphaspace.tasks.kinds import get_kind
from alphaspace.tasks.language import describe, name_phrases
from alphaspace.tasks.wipe import WIPE_SCHEMA, sweep_blocked
from alphaspace.world import (
    AREAS,
    DIRT_SPOTS,
    SPONGE,
    YAW_PERIODS,
    Scene,
    SceneObject,
    area_ends,
    get_profile,
)
from test_policies import _walk

PROFILE = get_profile("default")


def _scene(area_yaw: int = 0, shape: str = "rectangle area") -> Scene:
    return Scene(
        (
            SceneObject("red", SPONGE, 20, 20, 4),
            SceneObject("blue", shape, 60, 60, 1, area_yaw),
            SceneObject("green", "cube", 85, 15, 6),
        )
    )


@pytest.mark.parametrize("shape", AREAS)
def test_every_outlines_spots_lie_inside_it_and_one_sweep_through_the_centre_takes_more_than_half(shape):
    from alphaspace.shapes import _inside

    for yaw in (0, YAW_PERIODS[shape] // 3):
        area = SceneObject("blue", shape, 50, 50, 1, yaw)
        spots = dirt_spots(area)
        assert len(spots) == DIRT_SPOTS and spots == dirt_spots(area)  # the same area, the same spots
        assert all(_inside(spot, area_polygon(area)) for spot in spots)
        (x0, y0), (x1, y1) = area_ends(area)
        gone: set[int] = set()
        for k in range(101):
            t = k / 100
            gone |= wiped(spots, x0 + (x1 - x0) * t, y0 + (y1 - y0) * t, area.degrees, 0.0)
        assert len(gone) >= 36, (shape, yaw, len(gone))  # at most 14 left; success is at most 25
        held = set().union(
            *(wiped(spots, x0 + (x1 - x0) * k / 100, y0 + (y1 - y0) * k / 100, 0, 1.5) for k in range(101))
        )
        assert not held  # held above contact, nothing is wiped


def test_an_areas_ends_lie_on_its_axis_and_follow_its_yaw():
    assert area_ends(SceneObject("blue", "rectangle area", 50, 50, 1)) == ((65, 50), (35, 50))
    assert area_ends(SceneObject("blue", "rectangle area", 50, 50, 1, 90)) == ((50, 35), (50, 65))  # -90 degrees
    assert area_ends(SceneObject("blue", "triangle area", 50, 50, 1)) == ((62, 50), (44, 50))
    with pytest.raises(SceneError, match="no area"):
        area_ends(SceneObject("blue", "cube", 50, 50, 4))
    with pytest.raises(SceneError, match="within half its"):
        SceneObject("blue", "rectangle area", 50, 50, 1, 40)  # a rectangle repeats every 60 bins


def test_the_compact_prompt_writes_an_areas_ends_after_it_and_reads_back():
    scene = _scene(area_yaw=7)
    prompt = tokens.encode_prompt(scene, "Wipe the blue rectangle area.")
    area = scene.objects[1]
    lines = prompt.splitlines()
    at = lines.index(next(line for line in lines if line.startswith("<|rectangle area|>")))
    assert lines[at + 1 : at + 3] == [end_line(area, end) for end in area_ends(area)]
    assert "<|yaw-7|>" in lines[at + 1]
    read, instruction = tokens.decode_compact(prompt)
    assert instruction == "Wipe the blue rectangle area."
    assert sorted(o.name for o in read.objects) == sorted(o.name for o in scene.objects)
    with pytest.raises(ValueError, match="desk prompt"):
        tokens.encode_desk(scene, "wipe it")


def test_the_oracle_grasps_the_sponge_and_drags_it_end_to_end_at_contact():
    scene = _scene(area_yaw=5)
    task = Task("wipe", 0, 1, instruction="Wipe the blue rectangle area.")
    plan = planner.plan(scene, task)
    sponge, area = scene.objects[0], scene.objects[1]
    start, end = area_ends(area)
    steps = plan.to_lists()
    assert len(steps) == 7 and [s[6] for s in steps] == [1, 1, 0, 0, 0, 0, 0]  # never reopens
    assert steps[1][:3] == [sponge.x, sponge.y, 1] and steps[0][5] == 90
    assert steps[5][:3] == [*start, 1] and steps[6][:3] == [*end, 1]
    assert steps[4][5] == steps[6][5] == 95  # 90 + the area's yaw
    assert "Sweep yaw = 90 + 5 = 95" in plan.reasoning and "Source: <|sponge|>" in plan.reasoning
    # a turned sponge is grasped across its short side, and swept at the same yaw as ever
    turned = Scene((SceneObject("red", SPONGE, 20, 20, 4, 110), *scene.objects[1:]))
    plan = planner.plan(turned, task)
    assert [a.yaw for a in plan.actions] == [80] * 4 + [95] * 3
    assert "Grasp yaw = 90 + 110 - 120 = 80" in plan.reasoning
    assert get_kind("wipe").violations(turned, task, plan) == []
    unturned = planner.plan(scene, task)  # the plan for the sponge at yaw 0: its grasp misses a turned one
    assert "grasp-yaw" in {kind for kind, _ in get_kind("wipe").violations(turned, task, unturned)}


def test_bad_wipe_tasks_say_what_is_wrong():
    scene = _scene()
    with pytest.raises(TaskError, match="must be an area"):
        Task("wipe", 0, 2).check(scene)
    with pytest.raises(TaskError, match="wipes with the sponge"):
        Task("wipe", 2, 1).check(scene)
    no_sponge = Scene(scene.objects[1:])
    with pytest.raises(TaskError, match="needs one sponge"):
        parse_instruction(no_sponge, "Wipe the blue rectangle area.")
    off = Scene((scene.objects[0], SceneObject("blue", "round area", 2, 50, 1)))
    assert PROFILE.violations(off)  # an area's outline off the table breaks the profile
    with pytest.raises(TaskError, match="reaches off the table: its outline spans x -7 to 11"):
        Task("wipe", 0, 1).check(off)


def test_episodes_are_sampled_as_eb_draws_them_and_read_back():
    for seed in range(20):
        scene, task = sample_spatial_episode(random.Random(seed), "wipe", PROFILE, eb_wording=True)
        shapes = [o.shape for o in scene.objects]
        assert len(shapes) == 3 and shapes.count(SPONGE) == 1 and len({s for s in shapes if s != SPONGE}) == 1
        assert task.instruction.startswith("Wipe the ") and task.instruction.endswith(" area.")
        assert task.target_ref is not None and task.target_ref.dominates(scene, task.source)
        read = parse_instruction(scene, task.instruction)
        assert (read.kind, read.source, read.target) == ("wipe", task.source, task.target)
        assert sweep_blocked(scene, task.source, task.target) is None
    for seed in range(40):
        scene, task = sample_episode(random.Random(seed), "wipe", PROFILE, references=0.5)
        assert PROFILE.violations(scene) == [] and scene.objects[task.source].shape == SPONGE
        assert sweep_blocked(scene, task.source, task.target) is None
        if not task.family.endswith("/nonce"):
            read = parse_instruction(scene, task.instruction)
            assert (read.kind, read.source, read.target) == ("wipe", task.source, task.target), task.instruction


def test_a_tall_object_beside_the_sweep_blocks_it():
    scene = Scene(
        (
            SceneObject("red", SPONGE, 20, 20, 4),
            SceneObject("blue", "rectangle area", 50, 50, 1),
            SceneObject("green", "cube", 80, 50, 25),  # 15 beyond an end, under the hand, taller than it
        )
    )
    assert sweep_blocked(scene, 0, 1) == scene.objects[2]
    short = Scene((*scene.objects[:2], SceneObject("green", "cube", 80, 50, 5)))  # clear of the fingers
    assert sweep_blocked(short, 0, 1) is None
    beside = Scene((*scene.objects[:2], SceneObject("green", "cube", 50, 70, 25)))  # 20 across: clear
    assert sweep_blocked(beside, 0, 1) is None


def test_words_that_name_an_area():
    assert name_phrases("Could you wipe the magenta star area clean?") == ["the magenta star area"]
    said = describe("the magenta star area")
    assert (said.color, said.shape, said.area) == ("magenta", "star area", True)
    assert describe("the left area").area and describe("the left area").shape is None
    assert describe("the circular patch").shape == "round area"
    assert not describe("the left area").fits("star", "red") and describe("the left area").fits("star area", "red")
    assert kind_named_by("Wipe the left area.") == "wipe" and kind_named_by("put the star in the box") is None
    from alphaspace.policies.model import schema_for

    assert schema_for("Wipe the left area.") is WIPE_SCHEMA


def test_the_grounded_grammar_quotes_the_sponge_the_areas_own_ends_and_the_sweep_yaw(tokenizer):
    grammar = AnswerGrammar(tokenizer, reasoning_budget=4000, schema=WIPE_SCHEMA)
    for seed in range(12):
        rng = random.Random(seed)
        if seed % 2:
            scene, task = sample_spatial_episode(rng, "wipe", PROFILE, eb_wording=True)
        else:
            scene, task = sample_episode(rng, "wipe", PROFILE, references=0.5)
        plan = planner.plan(scene, task)
        answer = tokens.encode_answer(plan)
        grounded = grammar.grounded(scene_lines(scene), None, task.instruction)
        state = _walk(grounded, tokenizer, answer)
        assert state is not None and grounded.is_final(state), task.instruction
    # one EB episode: the wrong area's end, a wrong sweep sum, an unturned sweep are refused
    scene, task = sample_spatial_episode(random.Random(5), "wipe", PROFILE, eb_wording=True)
    plan = planner.plan(scene, task)
    answer = tokens.encode_answer(plan)
    grounded = grammar.grounded(scene_lines(scene), None, task.instruction)
    other = next(k for k, o in enumerate(scene.objects) if o.shape in AREAS and k != task.target)
    area, twin = scene.objects[task.target], scene.objects[other]
    sweep = next(line for line in plan.reasoning.splitlines() if line.startswith("Sweep yaw"))
    wrongs = [
        answer.replace(end_line(area, area_ends(area)[1]), end_line(twin, area_ends(twin)[1])),
        answer.replace(sweep, sweep.rsplit(" ", 1)[0] + f" {int(sweep.rsplit(' ', 1)[1]) + 1}"),
        answer.replace("Source: <|sponge|>", "Source, the sponge: <|sponge|>"),
    ]
    for wrong in wrongs:
        assert wrong != answer and _walk(grounded, tokenizer, wrong) is None
    if plan.actions[6].yaw != 90:
        unturned = answer.replace(f", 60, {plan.actions[6].yaw}, 0]", ", 60, 90, 0]")
        assert _walk(grounded, tokenizer, unturned) is None
    # without a sponge, the header may only refuse
    no_sponge = Scene(tuple(o for o in scene.objects if o.shape != SPONGE))
    lonely = grammar.grounded(scene_lines(no_sponge), None, task.instruction)
    tallest = max(no_sponge.objects, key=lambda o: o.height)
    from alphaspace.lines import compact_line

    head = f"<think>\nTallest: {compact_line(tallest)}\nRequest: unsupported\n</think>\n\nRefuse: unsupported"
    state = _walk(lonely, tokenizer, head)
    assert state is not None and lonely.is_final(state)


def test_the_lark_export_takes_the_wipe_and_not_another_areas_end(tokenizer):
    import llguidance.hf

    from alphaspace.decoding.lark import grounded_lark
    from test_lark_export import _accepts

    scene, task = sample_spatial_episode(random.Random(5), "wipe", PROFILE, eb_wording=True)
    answer = tokens.encode_answer(planner.plan(scene, task))
    lark = grounded_lark(tokenizer, scene_lines(scene), None, task.instruction, 7, WIPE_SCHEMA)
    lltokenizer = llguidance.hf.from_tokenizer(tokenizer)
    assert _accepts(lltokenizer, tokenizer, lark, answer)
    other = next(k for k, o in enumerate(scene.objects) if o.shape in AREAS and k != task.target)
    area, twin = scene.objects[task.target], scene.objects[other]
    wrong = answer.replace(end_line(area, area_ends(area)[0]), end_line(twin, area_ends(twin)[0]))
    assert not _accepts(lltokenizer, tokenizer, lark, wrong)


def test_the_wipe_kind_is_registered_with_its_schema():
    kind = get_kind("wipe")
    assert kind.schema is WIPE_SCHEMA and kind.tool == SPONGE and WIPE_SCHEMA.count == 7
    assert WIPE_SCHEMA.features == ("start", "end") and WIPE_SCHEMA.grounds


def test_the_gymnasium_env_samples_and_rewards_a_wipe():
    import dataclasses

    import gymnasium
    import numpy as np

    import alphaspace.sim  # noqa: F401  (registers the env)

    env = gymnasium.make("alphaspace/Manipulation-v0", kind="wipe")
    observation, info = env.reset(seed=3)
    assert "<|sponge|>" in observation["prompt"] and "<|area end|>" in observation["prompt"]
    scene = Scene.from_dict(info["scene"])
    task = Task.from_dict(
        {"kind": "wipe", "source": int(observation["task"][1]), "target": int(observation["task"][2])}
    )
    task = dataclasses.replace(task, instruction=info["instruction"])
    rewards = []
    for action in planner.plan(scene, task).actions:
        _, reward, terminated, _, _ = env.step(np.array(action.to_list()))
        rewards.append(reward)
        if terminated:
            break
    assert rewards[-1] == 1.0 and sum(rewards) == 1.0 and len(rewards) >= 6


def test_held_out_wipe_and_sort_wordings_never_reach_a_dataset(tmp_path):
    """wipe-300's and sort-300's held-out frames (two thirds of each suite) are never drawn for a
    dataset of those kinds, and the suites' held-out episodes really are held out."""
    import pyarrow.parquet as pq

    from alphaspace.dataset import GenerateConfig, generate
    from alphaspace.evaluation.suites import load_suite
    from alphaspace.tasks.language import is_held_out

    config = GenerateConfig(samples=600, encoding="compact", shard_size=600, mix={"sort": 1, "wipe": 1}, seed=5)
    generate(config, tmp_path / "data", workers=1, progress=False)
    rows = [r for f in sorted((tmp_path / "data" / "data").glob("*.parquet")) for r in pq.read_table(f).to_pylist()]
    assert {r["task_kind"] for r in rows} >= {"sort", "wipe"}
    assert not any(is_held_out(r["family"]) for r in rows)
    for name in ("wipe-300", "sort-300"):
        families = [e.task.family for e in load_suite(name).episodes]
        assert sum(is_held_out(f) for f in families) == 200, name  # forms 1 and 2 of each three
