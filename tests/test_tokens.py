import dataclasses
import json
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from alphaspace import tokens
from alphaspace.errors import ParseError, SceneError
from alphaspace.planner import plan
from alphaspace.tasks import sample_episode
from alphaspace.world import COLORS, SHAPES, Action, Plan, Scene, SceneObject, canonical_yaw, get_profile

actions = st.builds(
    Action,
    st.integers(0, 99),
    st.integers(0, 99),
    st.integers(0, 100),
    st.integers(0, 120),
    st.integers(0, 120),
    st.integers(0, 120),
    st.integers(0, 1),
)
reasoning = st.text(
    st.characters(blacklist_categories=("Cs",), blacklist_characters="<>\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"),
    max_size=80,
)


@given(st.lists(actions, min_size=7, max_size=7), reasoning)
def test_plan_text_plan(steps, thought):
    original = Plan(tuple(steps), thought.strip("\n"))
    assert tokens.parse_answer(tokens.encode_answer(original)) == original


@st.composite
def scenes(draw):
    count = draw(st.integers(1, 10))
    keys = draw(
        st.lists(
            st.tuples(st.sampled_from(list(COLORS)), st.sampled_from(SHAPES)),
            min_size=count,
            max_size=count,
            unique=True,
        )
    )
    objects = tuple(
        SceneObject(
            color,
            shape,
            draw(st.integers(0, 99)),
            draw(st.integers(0, 99)),
            draw(st.integers(1, 30)),
            canonical_yaw(shape, draw(st.sampled_from([0, 0, 1, 45, 119]))),
        )
        for color, shape in keys
    )
    return Scene(objects, draw(st.sampled_from(["paper", "default"])))


@given(scenes(), st.sampled_from(["Stack the red cube on top of the blue star", "Move the moon to [3, 4]"]))
def test_scene_compact_prompt_scene(scene, instruction):
    decoded, text = tokens.decode_compact(tokens.encode_compact(scene, instruction), scene.profile)
    assert text == instruction and decoded.profile == scene.profile
    # the prompt lists the objects tallest first
    assert decoded.objects == tuple(scene.objects[i] for i in tokens.compact_order(scene))
    assert [o.height for o in decoded.objects] == sorted((o.height for o in scene.objects), reverse=True)


@settings(max_examples=30)
@given(scenes())
def test_scene_desk_prompt_scene(scene):
    decoded, _ = tokens.decode_desk(tokens.encode_desk(scene, "x"), scene.profile)
    assert sorted(decoded.objects, key=repr) == sorted(scene.objects, key=repr)


def test_desk_is_the_published_layout():
    scene = Scene((SceneObject("silver", "cube", 49, 13, 3), SceneObject("red", "triangular prism", 0, 99, 7)))
    prompt = tokens.encode_desk(scene, "Stack the silver cube on top of the red triangular prism")
    assert 'Object heights: {"<|silver|><|cube|>": 3, "<|red|><|triangular prism|>": 7}' in prompt
    desk = prompt[prompt.index("<desk>\n") + 7 : prompt.index("\n</desk>")].split("\n")
    assert len(desk) == 25
    assert all(line.count("<|") - line.count("<|local") - line.count("<|empty") >= 25 for line in desk)
    assert desk[0].endswith("<|0-24|><|local-0-3|><|red|><|triangular prism|>")
    assert "<|12-3|><|local-1-1|><|silver|><|cube|><|12-4|><|empty|>" in desk[12]
    assert desk[1] == "".join(f"<|1-{c}|><|empty|>" for c in range(25))


def test_compact_is_short(episodes):
    for scene, task in episodes:
        desk = tokens.encode_desk(scene, task.instruction)
        compact = tokens.encode_compact(scene, task.instruction)
        assert sorted(tokens.decode_compact(compact, scene.profile)[0].objects, key=repr) == sorted(
            scene.objects, key=repr
        )
        # one token per semantic token, word or mark: compact stays under 15% of the desk
        from alphaspace.dataset import rough_token_count

        assert rough_token_count(compact) <= 0.15 * rough_token_count(desk)


def test_answer_format():
    rng = random.Random(0)
    scene, task = sample_episode(rng, "place", get_profile("default"))
    text = tokens.encode_answer(plan(scene, task))
    assert text.startswith("<think>\n") and '\n</think>\n\nStep 1: ["<|' in text
    assert text.count("\nStep ") == 7


PUBLISHED = """<think>
Locate the cube.
</think>

Step 1: ["<|12-3|>", "<|local-1-1|>", 25, 0, 60, 90, 1]
Step 2:["<|12-3|>","<|local-1-1|>",0,0,60,90,1]
  Step 3 : [ '<|12-3|>' , '<|local-1-1|>' , 0 , 0 , 60 , 90 , 0 ]
Step 4: ["<|12-3|>", "<|local-1-1|>", 25, 0, 60, 90, 0]
Step 5: ["<|2-20|>", "<|local-3-0|>", 25, 0, 60, 90, 0]
Step 6: ["<|2-20|>", "<|local-3-0|>", 8, 0, 60, 90, 0]
Step 7: ["<|2-20|>", "<|local-3-0|>", 8, 0, 60, 90, 1]
"""


def test_parser_accepts_published_spacing():
    parsed = tokens.parse_answer(PUBLISHED)
    assert parsed.reasoning == "Locate the cube."
    assert parsed.actions[0].to_list() == [49, 13, 25, 0, 60, 90, 1]
    assert parsed.actions[4].to_list() == [11, 80, 25, 0, 60, 90, 0]
    assert tokens.parse_answer(PUBLISHED.split("</think>")[1]).actions == parsed.actions


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (PUBLISHED.replace("<|12-3|>", "<|25-3|>", 1), r"line 5: coarse row 25 out of range \[0, 24\]"),
        (PUBLISHED.replace("<|local-1-1|>", "<|local-1-4|>", 1), r"line 5: local column 4 out of range \[0, 3\]"),
        (PUBLISHED.replace("25, 0, 60, 90, 1]", "101, 0, 60, 90, 1]", 1), r"Z 101 out of range \[0, 100\]"),
        (PUBLISHED.replace("25, 0, 60, 90, 1]", "25, 0, 60, 121, 1]", 1), r"Yaw 121 out of range \[0, 120\]"),
        (PUBLISHED.replace("90, 1]", "90, 2]", 1), r"Gripper 2 out of range \[0, 1\]"),
        (PUBLISHED.replace("25, 0, 60", "2.5, 0, 60", 1), "Z must be an integer"),
        (PUBLISHED.replace("Step 2:", "Step 3:"), "line 6: expected step 2, got step 3"),
        (PUBLISHED.replace(", 60, 90, 1]\nStep 2", ", 60, 1]\nStep 2", 1), "a step has 7 fields"),
        (PUBLISHED.replace("Step 7", "Stop 7"), "line 11: expected a line 'Step k: \\[...\\]'"),
        (PUBLISHED.replace("</think>", ""), "<think> is never closed"),
        ("\n".join(PUBLISHED.splitlines()[:-1]), "the answer has 6 steps, expected one of 4, 7"),
        ("<think>\nhmm\n</think>", "the answer has no steps"),
        (PUBLISHED.replace('"<|12-3|>"', '"red cube"', 1), "field 1 must be a coarse cell token"),
    ],
)
def test_parser_errors_say_what_and_where(text, message):
    with pytest.raises(ParseError, match=message):
        tokens.parse_answer(text)


def test_parser_step_count_can_be_relaxed():
    text = "\n".join(PUBLISHED.splitlines()[:-2])
    assert len(tokens.parse_answer(text, steps=None).actions) == 5


def test_vocabulary():
    assert (
        len(tokens.SEMANTIC_TOKENS)
        == len(set(tokens.SEMANTIC_TOKENS))
        == 625 + 16 + 19 + 6 + 1 + 6 + 119 + 1 + 4 + 6 + 1
    )
    assert tokens.SEMANTIC_TOKENS[-1] == tokens.HELD_TOKEN  # the newest last: older ids unchanged
    assert "<|triangular prism|>" in tokens.SEMANTIC_TOKENS and "<|24-24|>" in tokens.SEMANTIC_TOKENS


@pytest.mark.parametrize("encoding", ["compact", "desk"])
def test_the_object_in_the_gripper_is_marked_and_read_back(encoding):
    scene = Scene((SceneObject("red", "cube", 10, 10, 5), SceneObject("blue", "container", 50, 50, 8)), "default", 0)
    prompt = tokens.encode_prompt(scene, "Put the red cube into the blue container.", encoding)
    decoded, _ = (tokens.decode_compact if encoding == "compact" else tokens.decode_desk)(prompt, "default")
    assert decoded.objects[decoded.held] == scene.objects[0]
    free = dataclasses.replace(scene, held=None)
    assert tokens.HELD_TOKEN not in tokens.encode_prompt(free, "x", encoding) and "Held:" not in tokens.encode_prompt(
        free, "x", encoding
    )
    if encoding == "compact":  # the mark is a line of its own, after the object's line
        assert f"{tokens.compact_line(scene.objects[0])}\n{tokens.HELD_TOKEN}\n" in prompt
    assert Scene.from_dict(scene.to_dict()) == scene and "held" not in free.to_dict()


def test_a_held_mark_that_names_no_object_is_refused():
    line = "<|cube|><|red|><|1-1|><|local-0-0|> 3"
    with pytest.raises(ParseError, match="must follow the one object held"):
        tokens.decode_compact(f"<scene>\n{tokens.HELD_TOKEN}\n{line}\n</scene>")
    with pytest.raises(ParseError, match="must follow the one object held"):
        tokens.decode_compact(f"<scene>\n{line}\n{tokens.HELD_TOKEN}\n{tokens.HELD_TOKEN}\n</scene>")
    with pytest.raises(SceneError, match="held must be an object's index"):
        Scene((SceneObject("red", "cube", 1, 1, 1),), held=1)


def test_bad_prompts():
    with pytest.raises(ParseError, match="lacks a <scene>"):
        tokens.decode_compact("Task: hi")
    with pytest.raises(ParseError, match="line 1: malformed scene line"):
        tokens.decode_compact("<scene>\n<|cube|><|pink|><|1-1|><|local-0-0|> 3\n</scene>")
    with pytest.raises(ParseError, match="height"):
        tokens.decode_compact("<scene>\n<|cube|><|red|><|1-1|><|local-0-0|> 31\n</scene>")
    with pytest.raises(ValueError, match="unknown encoding"):
        tokens.encode_prompt(Scene((SceneObject("red", "cube", 1, 1, 1),)), "x", "json")


def test_a_named_point_is_also_written_as_cells():
    scene = Scene((SceneObject("red", "cube", 20, 20, 8),))
    prompt = tokens.encode_compact(scene, "Move the red cube to [76, 65]")
    assert prompt.endswith("\nTask: Move the red cube to [76, 65]\nTarget: [76, 65] <|19-16|><|local-0-1|> 0")
    assert tokens.decode_compact(prompt) == (scene, "Move the red cube to [76, 65]")
    assert "Target:" not in tokens.encode_compact(scene, "Stack the red cube on top of the blue star")
    assert tokens.target_line("Move the red cube to [100, 3]") is None  # off the table: no cells


def test_the_object_picked_up_is_the_one_the_reasoning_names_as_the_source():
    rng = random.Random(11)
    for kind in ("place", "stack", "move"):
        scene, task = sample_episode(rng, kind, get_profile("default"), references=1.0)
        made = plan(scene, task)
        assert tokens.picked_object(scene, made) == task.source
        # Without a reasoning: the object at the cell of the schema's first step at the source.
        assert tokens.picked_object(scene, Plan(made.actions, "")) == task.source
        # A reasoning's Source line wins over where the steps go.
        other = next(k for k in range(len(scene.objects)) if k != task.source)
        named = f"Source: {tokens.compact_line(scene.objects[other])}"
        assert tokens.picked_object(scene, Plan(made.actions, named)) == other


def test_a_turned_object_carries_its_yaw_and_an_unturned_one_none():
    """Yaw tokens appear only for turned objects: an unrotated scene's prompts are format 5's, byte
    for byte (the desk prompt the published one), and both prompts and a candidate line read back
    the yaw."""
    turned = SceneObject("red", "moon", 21, 38, 9, yaw=30)
    plain = SceneObject("blue", "star", 60, 12, 6)
    scene = Scene((turned, plain))
    compact = tokens.encode_compact(scene, "Put the red cube down")
    assert "<|moon|><|red|><|yaw-30|><|5-9|><|local-1-2|> 9" in compact
    assert "<|star|><|blue|><|15-3|><|local-0-0|> 6" in compact
    desk = tokens.encode_desk(scene, "x")
    assert "<|local-1-2|><|red|><|moon|><|yaw-30|>" in desk and "<|yaw-" not in desk.replace("<|yaw-30|>", "")
    assert tokens.decode_compact(compact)[0].objects == (turned, plain)
    assert tokens.decode_desk(desk)[0].objects == (turned, plain)
    unturned = Scene((SceneObject("red", "cube", 21, 38, 9), plain))
    assert "yaw" not in tokens.encode_desk(unturned, "x") and "<|yaw-" not in tokens.encode_compact(unturned, "x")
    refusal = tokens.parse_reply(f"<think>\n</think>\n\nRefuse: ambiguous\nCandidate: {tokens.compact_line(turned)}")
    assert refusal.candidates == (turned,)
    assert Scene.from_dict(scene.to_dict()) == scene and "yaw" not in json.dumps(unturned.to_dict())
    with pytest.raises(ParseError, match=r"yaw of the red moon \(bins of 3 degrees\) must be in \[0, 119\], got 120"):
        tokens.decode_compact("<scene>\n<|moon|><|red|><|yaw-120|><|1-1|><|local-0-0|> 3\n</scene>")
    with pytest.raises(
        ParseError,
        match=r"yaw of the red cube must be within half its 90-degree period of 0 \(bins 0-14 or 105-119\), got 30",
    ):
        tokens.decode_compact("<scene>\n<|cube|><|red|><|yaw-30|><|1-1|><|local-0-0|> 3\n</scene>")
    with pytest.raises(SceneError, match="yaw of the red cube"):
        Scene.from_dict({"objects": [{"color": "red", "shape": "cube", "x": 1, "y": 1, "height": 3, "yaw": -3}]})
