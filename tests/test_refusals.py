"""Requests that cannot be done: the generator, the oracle's refusals, the grammar that keeps a model
honest about them, and the words the servers give them."""

import random

import pytest

from alphaspace import planner, tokens
from alphaspace.decoding import AnswerGrammar
from alphaspace.evaluation.suites import load_suite
from alphaspace.policies import OraclePolicy
from alphaspace.tasks import Impossible, parse_instruction
from alphaspace.tasks.language import is_held_out
from alphaspace.tasks.refusals import refusal_message, sample_impossible
from alphaspace.world import REFUSAL_REASONS, Plan, Refusal, Scene, SceneObject, get_profile
from test_policies import _walk

SCENE = Scene(
    (
        SceneObject("red", "cube", 10, 10, 8),
        SceneObject("green", "cube", 30, 30, 10),
        SceneObject("blue", "container", 60, 60, 6),
        SceneObject("yellow", "star", 80, 20, 12),
        SceneObject("gray", "cylinder", 20, 80, 14),
    )
)
RED, GREEN, BLUE = 0, 1, 2
# The requests that became motions before refusals, each with the refusal it must get.
TABLE = [
    ("Do nothing", "unsupported", {}),
    ("Wave at the red cube", "unsupported", {"source": RED, "source_phrase": "the red cube"}),
    (
        "Move the red cube to [160, 10]",
        "off-table",
        {"kind": "move", "role": "target", "source": RED, "source_phrase": "the red cube", "point": (160, 10)},
    ),
    ("put the purple cube in the bowl", "absent", {"kind": "place", "role": "source", "phrase": "the purple cube"}),
    ("put the cube in the container", "ambiguous", {"kind": "place", "role": "source", "phrase": "the cube"}),
    (
        "Put the container on the red cube",
        "not-graspable",
        {"kind": "stack", "role": "source", "phrase": "the container"},
    ),
    (
        "Put the green cube next to the blue container",
        "unsupported",
        {"source": GREEN, "source_phrase": "the green cube"},
    ),
    (
        "Stack the red cube on the green cube, then put the star in the container",
        "unsupported",
        {"source": RED, "source_phrase": "the red cube"},
    ),
    (
        "Move the red cube to [60, 61]",
        "unreachable",
        {"kind": "move", "role": "target", "source": RED, "source_phrase": "the red cube", "point": (60, 61)},
    ),
]


def _grounded(grammar, scene, instruction):
    lines = [tokens.compact_line(scene.objects[k]) for k in tokens.compact_order(scene)]
    return grammar.grounded(lines, tokens.named_point_line(instruction), instruction)


_takes = _walk  # the state after ``text``, None where the grammar refuses one of its tokens


def _line(index):
    return tokens.compact_line(SCENE.objects[index])


TALLEST = f"<think>\nTallest: {tokens.compact_line(SCENE.objects[tokens.compact_order(SCENE)[0]])}\n"


@pytest.fixture(scope="module")
def free_grammar(tokenizer):
    """The grammar that also lets a model refuse as unsupported a request it could plan."""
    return AnswerGrammar(tokenizer, reasoning_budget=4000, free_unsupported=True)


@pytest.mark.parametrize(("instruction", "reason", "parts"), TABLE, ids=[row[0] for row in TABLE])
def test_each_request_that_cannot_be_done_is_refused_for_its_reason(
    grammar, free_grammar, tokenizer, instruction, reason, parts
):
    request = Impossible(parts.get("kind", ""), reason, instruction, **{k: v for k, v in parts.items() if k != "kind"})
    refusal = planner.refuse(SCENE, request)
    assert refusal.reason == reason
    answer = tokens.encode_answer(refusal)
    assert tokens.parse_reply(answer) == refusal
    state = _takes(_grounded(free_grammar, SCENE, instruction), tokenizer, answer)
    assert state is not None and _grounded(free_grammar, SCENE, instruction).is_final(state)  # a model may say it
    # By default too: "next to the blue container" names no target, and two places named are two
    # requests, so nothing is left to quote there but the refusal.
    assert _takes(_grounded(grammar, SCENE, instruction), tokenizer, answer) is not None
    message = refusal_message(refusal, instruction)
    assert message and (reason != "ambiguous" or ("red cube at [10, 10]" in message and "green cube" in message))
    # A second request is said as one; "next to" is a relation, not a second request.
    assert ("more than one task" in message) == ("then" in instruction)


@pytest.mark.parametrize(
    ("instruction", "heads"),
    [
        # nothing is purple, and a bowl cannot be grasped: the source has no line to quote
        ("put the purple cube in the bowl", ["Source, the purple cube: ", "Source, the bowl: ", "Source: "]),
        ("Put the container on the red cube", ["Source, the container: "]),  # a container is not grasped
        # "the cube" among two cubes names neither (every word read, no relation)
        ("put the cube in the container", ["Source, the cube: ", "Source, the container: "]),
        ("Do nothing", ["Source: ", "Source, nothing: "]),  # no object named at all
        # the point is taken: no plan sets the red cube on the blue container
        (
            "Move the red cube to [60, 61]",
            [f"Source, the red cube: {_line(RED)}\nTarget: [60, 61] <|15-15|><|local-0-1|> 0\n"],
        ),
        # the phrase after "on" is where the source goes, not the source
        ("Put the container on the red cube", [f"Source, the red cube: {_line(RED)}\n"]),
        # nor one after "inside": that box is no source to refuse as not graspable
        (
            "Grab yellow star and set it down inside blue box.",
            ["Source, the blue box: ", "Source, the blue box: not-graspable\n"],
        ),
        # "next to" relates without placing; two places named are two requests: no target to quote
        # "near" relates: the cylinder is neither the target nor, with the moon free, the source
        ("Shift the yellow star close to the gray cylinder", ["Source, the gray cylinder: "]),
        (
            "Put the green cube next to the blue container",
            [f"Source, the green cube: {_line(GREEN)}\nTarget{j}" for j in (": ", ", the blue container: ")],
        ),
        (
            "Stack the red cube on the green cube, then put the star in the container",
            [
                f"Source, {source}: {_line(k)}\nTarget{j}"
                for source, k in (("the red cube", RED), ("the star", 3))
                for j in (": ", ", the green cube: ", ", the container: ", ", the star: ", ", the red cube: ")
            ],
        ),
        # a point off the table is off-table, not a request no kind does
        ("Move the red cube to [160, 10]", [f"Source, the red cube: {_line(RED)}\nRequest: unsupported\n"]),
        # no point on the table and no other phrase: the target has no line to quote
        (
            "Move the red cube to [160, 10]",
            [f"Source, the red cube: {_line(RED)}\nTarget{j}" for j in (": ", ", the red cube: ")],
        ),
    ],
)
def test_where_no_line_fits_a_phrase_only_a_refusal_remains(grammar, tokenizer, instruction, heads):
    grounded = _grounded(grammar, SCENE, instruction)
    for head in heads:
        if head.endswith("\n"):  # a whole line
            assert _takes(grounded, tokenizer, TALLEST + head) is None, head
            continue
        for k in range(len(SCENE.objects)):
            assert _takes(grounded, tokenizer, TALLEST + head + _line(k) + "\n") is None, head + _line(k)


def test_a_place_said_without_articles_plans_from_the_phrase_that_may_be_the_source(grammar, tokenizer):
    instruction = "Grab yellow star and set it down inside blue box."
    head = TALLEST + f"Source, the yellow star: {_line(3)}\nTarget, the blue box: {_line(BLUE)}\n"
    assert _takes(_grounded(grammar, SCENE, instruction), tokenizer, head) is not None


def test_typos_and_synonyms_still_plan_and_a_phrase_never_quotes_what_it_contradicts(grammar, tokenizer):
    instruction = "put the red cueb on the grey cylinder"  # a typo; "grey" for gray
    grounded = _grounded(grammar, SCENE, instruction)
    head = TALLEST + f"Source, the red cueb: {_line(RED)}\nTarget, the grey cylinder: {_line(4)}\n"
    assert _takes(grounded, tokenizer, head) is not None
    assert _takes(grounded, tokenizer, TALLEST + f"Source, the red cueb: {_line(GREEN)}\n") is None  # not red
    assert (
        _takes(
            grounded,
            tokenizer,
            TALLEST + f"Source, the red cueb: {_line(RED)}\nTarget, the grey cylinder: {_line(GREEN)}\n",
        )
        is None
    )
    box = _grounded(grammar, SCENE, "put the green cube in the box")  # "box" for a container
    assert _takes(box, tokenizer, TALLEST + f"Source, the green cube: {_line(GREEN)}\nTarget, the box: {_line(BLUE)}\n")
    assert (
        _takes(box, tokenizer, TALLEST + f"Source, the green cube: {_line(GREEN)}\nTarget, the box: {_line(3)}\n")
        is None
    )
    task = parse_instruction(SCENE, "Put the green cube into the blue container.")
    assert planner.plan(SCENE, task).actions  # the oracle plans what can be done


@pytest.mark.parametrize("reason", REFUSAL_REASONS)
def test_the_generator_words_each_reason_from_training_or_held_out_families_only(reason):
    for held_out in (False, True):
        rng = random.Random(7)
        for _ in range(12):
            scene, request = sample_impossible(rng, get_profile("default"), reason, held_out)
            assert is_held_out(request.family) == held_out, request.family
            refusal = planner.refuse(scene, request)
            assert refusal.reason == reason and (reason != "ambiguous" or len(refusal.candidates) >= 2)


def test_refuse_300_is_held_out_and_refused_by_the_oracle_alone():
    episodes = load_suite("refuse-300").episodes
    assert len(episodes) == 300 and all(is_held_out(e.task.family) for e in episodes)
    oracle = OraclePolicy()  # the policy, not the planner: it must tell the two kinds of request apart
    replies = oracle.plan_batch(episodes)
    assert all(isinstance(r, Refusal) and r.reason == e.task.reason for r, e in zip(replies, episodes, strict=True))
    for name in ("standard-900", "spatial-600", "natural-900"):  # and it refuses nothing that can be done
        assert all(isinstance(reply, Plan) for reply in oracle.plan_batch(load_suite(name).episodes))


def test_a_refusal_that_does_not_parse_says_why():
    from alphaspace.errors import ParseError

    with pytest.raises(ParseError, match="unknown refusal reason"):
        tokens.parse_reply("<think>\nx\n</think>\n\nRefuse: tired")
    with pytest.raises(ParseError, match="Candidate"):
        tokens.parse_reply("<think>\nx\n</think>\n\nRefuse: ambiguous\nthe red one")
    with pytest.raises(ParseError, match="is a refusal"):
        tokens.parse_answer("<think>\nx\n</think>\n\nRefuse: absent")
