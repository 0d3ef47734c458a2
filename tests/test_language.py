"""The instruction generator: families, the held-out split, coordinate formats and the reader."""

import random
import re

import pytest

from alphaspace import planner, tokens
from alphaspace.evaluation.suites import SUITES, build_suite
from alphaspace.tasks import Impossible, parse_instruction, sample_episode
from alphaspace.tasks.kinds import get_kind
from alphaspace.tasks.language import (
    COORDINATES,
    FRAME_STRUCTURE_WORDS,
    PLACING,
    RELATING,
    REQUESTS,
    SOURCE,
    TARGET,
    Phrasing,
    copied_name,
    find_point,
    held_out_parts,
    is_held_out,
    kind_frames,
    mentioned_objects,
    name_phrases,
    nonce_word,
    phrase_marks,
    phrase_roles,
    placements,
    sequence_roles,
    with_nonce_verbs,
)
from alphaspace.tokens import encode_prompt, named_point_line
from alphaspace.world import Scene, SceneObject, get_profile


@pytest.mark.parametrize(
    "text",
    [
        "Move the red cube to [76, 65]",
        "Move the red cube to (76, 65).",
        "move the red cube to x=76, y=65",
        "Move the red cube to x 76 y 65",
        "Move the red cube to x: 76, y: 65!",
        "Move the red cube to x = 76 and y = 65",
        "Move the red cube to [76,65]",
        "Please slide the red cube over to <76, 65>",
        "Move the red cube to [76, 65, 22]",  # the published generator's moves add a height
    ],
)
def test_points_are_found_in_any_coordinate_format(text):
    assert find_point(text) == (76, 65)
    assert named_point_line(text) == "[76, 65] <|19-16|><|local-0-1|> 0"


def test_no_point_where_none_is_named():
    assert find_point("Stack the red cube on the blue cube") is None
    assert find_point("Move the red cube to [120, 5]") is None  # off the table
    scene = Scene((SceneObject("red", "cube", 10, 10, 5),))
    assert "Target:" not in encode_prompt(scene, "Put the red cube into the box")


def test_every_coordinate_format_round_trips():
    for style, template in COORDINATES.items():
        assert find_point(template.format(x=3, y=98)) == (3, 98), style


def _episodes(rng, count, references):
    """``count`` training episodes, the three kinds in turn."""
    profile = get_profile("default")
    for index in range(count):
        kind = ("place", "stack", "move")[index % 3]
        yield (kind, *sample_episode(rng, kind, profile, references=references))


def test_held_out_families_never_reach_training_episodes():
    rng = random.Random(11)
    profile = get_profile("default")
    for kind, _, task in _episodes(rng, 900, 0.3):
        assert not is_held_out(task.family), task.family
        words = task.instruction.lower()
        assert not any(verb in words.split() for verb in ("grab", "deposit", "pile", "relocate", "kindly"))
        _, held = sample_episode(rng, kind, profile, held_out=True)
        assert is_held_out(held.family) and held.family.split("/")[1] in held_out_parts()


def _what(task):
    """What a task asks, whatever its wording."""
    return task.kind, task.source, task.target, task.target_cell


def test_the_reader_reads_every_family_back():
    rng = random.Random(5)
    profile = get_profile("default")
    for index in range(600):
        kind = ("place", "stack", "move")[index % 3]
        scene, task = sample_episode(rng, kind, profile, references=0.5, held_out=index % 2 == 1)
        parsed = parse_instruction(scene, task.instruction)
        assert _what(parsed) == _what(task), task.instruction
        assert parsed.family.split("/")[:3] == task.family.split("/")[:3]


def test_mentioned_objects():
    scene = Scene(
        (
            SceneObject("red", "cube", 10, 10, 5),
            SceneObject("blue", "cube", 40, 40, 5),
            SceneObject("red", "star", 70, 70, 5),
        )
    )
    assert mentioned_objects(scene, "Throw the blue cube away") == {1}
    assert mentioned_objects(scene, "Grab any cube, then the red one") == {0, 1, 2}
    assert mentioned_objects(scene, "Do a little dance") is None
    # a relative phrase means its candidates, not only the anchor it names
    assert mentioned_objects(scene, "Pick up the object nearest to the blue cube") == {0, 1, 2}
    assert mentioned_objects(scene, "Pick up the star nearest to the blue cube") == {1, 2}


def test_describe_reads_what_a_phrase_says_in_any_wording():
    from alphaspace.tasks.language import Description, describe

    assert describe("the red cube") == Description("red", "cube", read_whole=True)
    assert describe("The purple one") == Description("purple", read_whole=True)
    assert describe("the left object") == Description(graspable=True, relation="left", read_whole=True)
    assert describe("the rear container").relation == "rear"
    assert describe("the back box") == Description(shape="container", relation="rear", read_whole=True)  # a user's
    assert describe("the red cueb") == Description("red")  # a word it does not know: not read whole
    nearest = describe("the star closest to the blue triangular prism")
    assert nearest.shape == "star" and nearest.relation == "nearest"
    assert nearest.anchor == Description("blue", "triangular prism", read_whole=True)
    assert not describe("the gizmo over there").says_something and describe("the thing").graspable
    assert describe("the left object").fits("cube", "red") and not describe("the left object").fits("container", "red")
    assert describe("the red one").fits("container", "red") and not describe("the red one").fits("cube", "blue")


def test_nonce_words_are_never_words_we_write():
    written = {w.strip(",.?!{}").lower() for t in [*REQUESTS.values()] for w in t.split()}
    written |= {w.strip(",{}") for kind in kind_frames().values() for t in kind.values() for w in t.split()}
    rng = random.Random(3)
    made = {nonce_word(rng) for _ in range(3000)}
    assert len(made) > 1000 and not made & written
    assert {"take", "grab", "pile", "balance", "deposit", "get", "relocate", "shift"} <= written  # held-out verbs


def test_nonce_verbs_replace_the_frames_verbs_and_nothing_else():
    rng = random.Random(8)
    for kind, scene, task in _episodes(rng, 300, 0.4):
        made = with_nonce_verbs(Phrasing(task.instruction, task.family), rng)
        assert made.family == task.family + "/nonce" and not is_held_out(made.family)
        verbs = {
            w for w in kind_frames()[kind][task.family.split("/")[1]].split() if w.isalpha()
        } - FRAME_STRUCTURE_WORDS
        before, after = task.instruction.split(), made.text.split()
        assert len(before) == len(after) and verbs
        for old, new in zip(before, after, strict=True):
            bare = old.strip(",.?!").lower()
            assert (old != new) == (bare in verbs), (task.instruction, made.text)
            if old != new and old[0].isupper():
                assert new[0].isupper()
        # The names are untouched, so the reasoning copies the same phrases and plans the same.
        assert name_phrases(made.text) == name_phrases(task.instruction)
        assert planner.plan(scene, task.with_instruction(made)) == planner.plan(scene, task)


# ---------------------------------------------------------------------------------------------
# Names and sentences as people write them


@pytest.mark.parametrize(
    ("text", "phrases"),
    [
        ("place olive moon into white container", ["olive moon", "white container"]),  # no article
        ("The navy star should be in the box.", ["The navy star", "the box"]),  # a goal: the head ends it
        ("Lift the silver cube. Set it down in the bin", ["the silver cube", "the bin"]),
        ("drop the moon over on the left-hand side in the container at the back", None),
        ("put the cylinder nearest to gray star on top of cube", ["the cylinder nearest to gray star", "cube"]),
        ("stack the star on the left star", ["the star", "the left star"]),  # a noun after "the left": its own
        ("put a star in this bowl", ["a star", "this bowl"]),
        ("take a look, then stack the star on it", ["the star"]),  # "a look" describes nothing
    ],
)
def test_noun_phrases_need_no_article_and_keep_a_direction_after_the_noun(text, phrases):
    expected = phrases or ["the moon over on the left-hand side", "the container at the back"]
    assert name_phrases(text) == expected


@pytest.mark.parametrize(
    ("text", "marks", "places"),
    [
        ("Set the olive block atop the cylinder", {"the olive block": None, "the cylinder": PLACING}, 1),
        ("Leave the red cube beside the bowl.", {"the red cube": None, "the bowl": RELATING}, 0),
        ("The star ought to end up within the basket", {"The star": None, "the basket": PLACING}, 1),
        # "in front of" relates ("front" alone is no phrase); "in" alone places
        ("push the moon in front of the box", {"the moon": None, "the box": RELATING}, 0),
        ("hold the prism away from the star", {"the prism": None, "the star": RELATING}, 0),
        ("Onto blue cylinder, lower green moon", {"blue cylinder": PLACING, "green moon": None}, 1),
        # a direction after the noun stays in its phrase and places nothing
        ("Drop the star on the left into the bin", {"the star on the left": None, "the bin": PLACING}, 1),
        ("Leave the moon at x 4 y 9", {"the moon": None}, 1),
        # two places: two requests in one
        ("drop the cube in the bowl and set the star on the cylinder", None, 2),
        ("Shift the moon to (3, 4); then the star to [5, 6]", None, 2),
        ("Take the cube to [3, 4] and put it in the bin", None, 2),
        # joined by "and", a phrase shares the preposition before the first
        (
            "Wedge the cube between the star and the moon",
            {"the cube": None, "the star": RELATING, "the moon": RELATING},
            0,
        ),
        ("put the cube in the bowl or the bin", None, 2),
        ("Stack the red star and the olive star in sequence", {"the red star": None, "the olive star": None}, 0),
        # the table is no object: on it, the point says where
        ("Place the red cube on the table at [30, 40]", {"the red cube": None}, 1),
        ("Put the cube down on the tabletop", {"the cube": None}, 0),
        # written twice, after different words: nothing said of its role
        ("Look at the cube, then put the cube in the box", {"the cube": None, "the box": PLACING}, 1),
    ],
)
def test_the_preposition_before_a_phrase_says_whether_it_places(text, marks, places):
    assert marks is None or phrase_marks(text) == marks
    assert placements(text) == places


def test_a_phrase_after_a_relating_preposition_is_the_source_only_where_nothing_else_may_be():
    assert phrase_roles("Shift the moon close to the cylinder") == {
        "the moon": {SOURCE, TARGET},
        "the cylinder": set(),
    }
    assert phrase_roles("Point at the cube") == {"the cube": {SOURCE}}
    assert phrase_roles("Glance at the star, then set it atop the cube") == {
        "the star": {SOURCE},
        "the cube": {TARGET},
    }


@pytest.mark.parametrize(
    "text, roles",
    [
        ("Stack the red cube and the blue cube in sequence.", {"the red cube": {TARGET}, "the blue cube": {SOURCE}}),
        ("Stack olive cube and the magenta one in order", {"olive cube": {TARGET}, "the magenta one": {SOURCE}}),
        ("Glorp the left star and the front moon in sequence", {"the left star": {TARGET}, "the front moon": {SOURCE}}),
        ("Stack the red cube, the blue cube and the star in sequence.", {}),  # three objects: more than one task
        ("Stack the red cube on the blue cube in sequence.", {}),
        ("Stack the red cube and the blue cube.", {}),
    ],
)
def test_a_and_b_in_sequence_put_b_on_a(text, roles):
    """ "A and B in sequence": A, the first to go, is the base (the target) and B goes on it (the
    source), as EB-Manipulation's and the published generator's stack sentence say it; where the
    words are not two joined phrases right before "in sequence", nothing is said."""
    assert sequence_roles(text) == roles
    for phrase, role in roles.items():
        assert phrase_roles(text)[phrase] == role


def test_every_frame_places_its_source_once_and_never_after_a_preposition_that_bars_its_role():
    for kind, frames in kind_frames().items():
        for name, frame in frames.items():
            text = frame.format(source="the red cube", target="the blue container", point="[40, 40]")
            roles = phrase_roles(text)
            if "{source}" not in frame:  # a kind whose tool is its source ("wipe {target}": the sponge)
                assert get_kind(kind).tool is not None and "the red cube" not in roles, (kind, name)
                continue
            assert SOURCE in roles["the red cube"], (kind, name)
            assert "the blue container" not in roles or TARGET in roles["the blue container"], (kind, name)
            assert placements(text) <= 1, (kind, name)  # "stack A and B in sequence": none said


@pytest.mark.parametrize("name", list(SUITES))
def test_no_oracle_role_copies_a_phrase_its_preposition_bars(name):
    """Every possible request of every suite: each role copies a phrase its preposition leaves it
    (``phrase_roles``), and the instruction names one place at most (what the grounded
    grammar requires of a plan; the test's text-level check mirrors ``grounding.role_names``)."""
    for episode in build_suite(name):
        if isinstance(episode.task, Impossible):
            continue
        roles = {copied_name(p): fills for p, fills in phrase_roles(episode.task.instruction).items()}
        answer = tokens.encode_answer(planner.plan(episode.scene, episode.task))
        for role in (SOURCE, TARGET):
            copied = re.search(rf"^{role.capitalize()}, (.+?)(?::|, by )", answer, re.MULTILINE)
            assert copied is None or role in roles[copied[1]], (role, episode.task.instruction)
        assert placements(episode.task.instruction) <= 1, episode.task.instruction


@pytest.mark.parametrize(
    ("phrase", "ours"),
    [
        ("olive moon", "the olive moon"),
        ("the cube off to the right", "the right cube"),
        ("the container toward the rear", "the rear container"),
        ("The back cylinder", "the rear cylinder"),
        ("the left-hand star", "the left star"),
        ("the far-left object", "the leftmost object"),
        ("the hindmost cube", "the rearmost cube"),
        ("cube closest to grey star", "the cube nearest to the gray star"),
        ("the bowl", "the container"),
    ],
)
def test_canonical_names_are_our_generators_words(phrase, ours):
    from alphaspace.tasks.language import canonical_name, describe

    assert canonical_name(phrase) == ours
    assert describe(phrase) == describe(ours)


def test_natural_phrasings_name_the_same_objects_and_the_planner_copies_them():
    from alphaspace.tasks import natural_phrase, sample_spatial_episode
    from alphaspace.tasks.language import NAME_STYLES, copied_name, is_natural

    rng = random.Random(4)
    profile = get_profile("default")
    seen = set()
    for index in range(300):
        kind = ("place", "stack", "move")[index % 3]
        sample = sample_spatial_episode if index % 2 else sample_episode
        scene, task = sample(rng, kind, profile)
        held_out = index % 4 == 3
        style = NAME_STYLES[(index // 2) % len(NAME_STYLES)]
        phrasing = natural_phrase(scene, task, rng, held_out=held_out, style=style)
        worded = task.with_instruction(phrasing)
        assert is_natural(phrasing.family) and is_held_out(phrasing.family) == held_out, phrasing
        seen |= {part.split("-")[0] for part in phrasing.family.split("/")[2:]}
        # The reader reads it back as the same task ...
        assert _what(parse_instruction(scene, worded.instruction)) == _what(task), phrasing.text
        # ... and the oracle's reasoning copies the instruction's own phrase for every named role
        # (as ``copied_name`` writes it: lower case, opening with "the").
        heads = [line for line in planner.plan(scene, worded).reasoning.splitlines() if line.startswith("Source, ")]
        copies = {copied_name(p) for p in name_phrases(phrasing.text)}
        assert heads and heads[0].split(", ", 1)[1].split(":")[0].split(", by")[0] in copies
    assert {"bare", "post", "syn"} <= seen


def test_held_out_names_and_natural_frames_never_reach_training_wordings():
    from alphaspace.tasks import natural_phrase, sample_spatial_episode
    from alphaspace.tasks.language import HELD_OUT_POST, POST_PREPOSITIONS, RELATION_SYNONYMS

    held_words = {w for _, held in RELATION_SYNONYMS.values() for w in held}
    held_words |= {POST_PREPOSITIONS[p] for p in HELD_OUT_POST}
    rng = random.Random(8)
    for index in range(600):
        kind = ("place", "stack", "move")[index % 3]
        scene, task = sample_spatial_episode(rng, kind, get_profile("default"))
        phrasing = natural_phrase(scene, task, rng)
        assert not is_held_out(phrasing.family), phrasing
        text = f" {phrasing.text.lower()} "
        assert not [w for w in held_words if f" {w} " in text or f" {w}-" in text], phrasing.text


def test_eb_manipulations_own_instructions_leave_each_phrase_its_role():
    """The sentences EmbodiedBench's EB-Manipulation writes (tests/fixtures, copied from its code):
    the object named first may be the source, what follows "into" only the target, and none of them
    reads as two requests; but a stack of two "in sequence" names its base (the target) first and
    then the source, and one of three leaves each phrase either role."""
    from pathlib import Path

    path = Path(__file__).parent / "fixtures" / "eb_manipulation_instructions.txt"
    lines = [line for line in path.read_text().splitlines() if line and not line.startswith("#")]
    assert len(lines) >= 15
    for line in lines:
        roles = phrase_roles(line)
        phrases = list(roles)
        if line.startswith("Stack") and len(phrases) == 2:
            assert [roles[p] for p in phrases] == [{TARGET}, {SOURCE}], line
            continue
        assert phrases and SOURCE in roles[phrases[0]], line
        assert placements(line) == (0 if line.startswith(("Stack", "Wipe")) else 1), line
        for phrase in phrases:
            after_into = f"into {phrase}" in line
            assert roles[phrase] == ({TARGET} if after_into else {SOURCE, TARGET}), (line, phrase)
