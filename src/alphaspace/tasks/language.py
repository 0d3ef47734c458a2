"""Instructions as language: a compositional generator, its template families, and a reader for them.

An instruction is composed from a *frame* (the sentence: verb, prepositions, word order, e.g.
``stack {target} and {source} in sequence``), a *request form* (``Please ...``, ``Could you ...?``),
the names of the objects (colour + shape, the shape or the colour alone where unique, or a relative
``Reference``), a coordinate format for a move's point (``[x, y]``, ``(x, y)``, ``x=.., y=..``),
final punctuation and letter case.

Its *family* is ``kind/frame/request`` (``/coordinates`` for a move). Some frames, request forms and
coordinate formats are held out (``held_out_parts``: ``HELD_OUT`` and each registered kind's
``held_out_frames``): the dataset generator never uses them, only the held-out suites do, so those
measure wordings a model has never seen. The frames are the registered kinds' own (``kind_frames``).
``is_held_out(family)`` tells them apart; a test checks that no training split holds one.

``with_nonce_verbs`` replaces a frame's verbs by made-up words (``nonce_word``), family ``.../nonce``:
the dataset generator words a share of its samples so (``GenerateConfig.nonce_fraction``), so that a
model learns the roles from the prepositions and word order rather than from the verbs.

``parse_instruction`` reads every instruction this module writes (held-out families too) back into a
``Task``; ``find_point`` finds a point of the table in any of the coordinate formats, in any text.
"""

from __future__ import annotations

import functools
import random
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from alphaspace.errors import TaskError
from alphaspace.tasks.kinds import REGISTRY, get_kind, task_kinds
from alphaspace.tasks.references import (
    EXTREME_RELATIONS,
    PAIR_RELATIONS,
    RELATIONS,
    Reference,
    clear_references_in_group,
    direct_name,
)
from alphaspace.world import (
    AREA_OUTLINES,
    AREAS,
    COLORS,
    CONTAINER,
    FIXTURES,
    GRID_SIZE,
    KNOWN_SHAPES,
    SHAPES,
    SORTER,
    SPONGE,
    UNGRASPABLE,
    WIPE_SHAPES,
    Scene,
)


def kind_frames() -> dict[str, dict[str, str]]:
    """Frames by kind, of every registered kind: {source}, {target}, {point}. Lower case; the
    request form capitalises. Each kind's module holds its own (``TaskKind.frames``; those in
    ``held_out_frames`` are the held-out suites' only)."""
    return {name: dict(get_kind(name).frames) for name in task_kinds()}


REQUESTS: dict[str, str] = {
    "plain": "{Frame}",
    "please": "Please {frame}",
    "please-end": "{Frame}, please",
    "could-you": "Could you {frame}?",
    "can-you": "Can you {frame}?",
    "need": "I need you to {frame}",
    "want": "I want you to {frame}",
    # held out
    "would-you": "Would you {frame}?",
    "like": "I'd like you to {frame}",
    "kindly": "Kindly {frame}",
    "go-ahead": "Go ahead and {frame}",
}
COORDINATES: dict[str, str] = {
    "brackets": "[{x}, {y}]",
    "parentheses": "({x}, {y})",
    "equals": "x={x}, y={y}",
    "words": "x {x} y {y}",
    "tight": "[{x},{y}]",
    # held out
    "colon": "x: {x}, y: {y}",
    "spelled": "x = {x} and y = {y}",
}
# Requests no task kind does (``tasks.refusals``): one object and nothing to do with it, a relation no
# kind places by, nothing at all. {source}, {target}: names of objects in the scene.
UNSUPPORTED_FRAMES: dict[str, str] = {
    "wave-at": "wave at {source}",
    "rotate": "rotate {source}",
    "point-at": "point at {source}",
    "shake": "shake {source}",
    "next-to": "put {source} next to {target}",
    "beside": "place {source} beside {target}",
    "under": "put {source} under {target}",
    "behind": "set {source} behind {target}",
    "goal-next-to": "{source} should be next to {target}",
    "goal-beside": "{source} goes beside {target}",
    "do-nothing": "do nothing",
    "wait": "wait",
    "stop": "stop moving",
    # held out
    "tap": "tap {source}",
    "spin": "spin {source} around",
    "left-of": "put {source} to the left of {target}",
    "near": "move {source} near {target}",
    "below": "place {source} below {target}",
    "goal-near": "{source} belongs near {target}",
    "goal-behind": "{source} ought to sit behind {target}",
    "stay": "stay where you are",
    "never-mind": "never mind",
}
# Two requests in one: until plans hold several tasks, a sequence is refused as unsupported.
SEQUENCE_JOINS: dict[str, str] = {
    "then": "{first}, then {second}",
    "and-then": "{first} and then {second}",
    "after-that": "{first}. After that, {second}",
    # held out
    "next": "{first}. Next, {second}",
    "afterwards": "{first}; afterwards {second}",
}
HELD_OUT = frozenset(
    {
        "tap",
        "spin",
        "left-of",
        "near",
        "below",
        "goal-near",
        "goal-behind",
        "stay",
        "never-mind",
        "next",
        "afterwards",
        "would-you",
        "like",
        "kindly",
        "go-ahead",
        "colon",
        "spelled",
    }
)


def is_natural(family: str) -> bool:
    """Whether an instruction family is one ``tasks.natural_phrase`` writes: a natural frame, or a
    name in another style than ours."""
    parts = family.split("/")
    if any(part == "bare" or part.startswith(("post-", "syn-")) for part in parts[2:]):
        return True
    # the registry itself, not ``task_kinds()`` (which sorts it): the dataset asks this of every row
    frame = parts[1] if len(parts) > 1 else ""
    return parts[0] in REGISTRY and frame in get_kind(parts[0]).natural_frames


def held_out_parts() -> frozenset[str]:
    """Every held-out part of a family: ``HELD_OUT`` (requests, coordinate formats, unsupported
    frames, joins) and each registered kind's ``held_out_frames``."""
    return HELD_OUT | {frame for name in task_kinds() for frame in get_kind(name).held_out_frames}


def is_held_out(family: str) -> bool:
    """Whether an instruction family (``kind/frame/request[/coordinates]``) uses a held-out part."""
    held = held_out_parts()
    return any(part in held or part in HELD_OUT_STYLES for part in family.split("/")[1:])


def _parts(table: dict[str, str], held_out: bool | None, held: frozenset[str] = HELD_OUT) -> list[str]:
    """Names in ``table``: training ones (False), held-out ones (``held``: True) or all (None)."""
    return [name for name in table if held_out is None or (name in held) == held_out]


@dataclass(frozen=True)
class Phrasing:
    text: str
    family: str


def direct_names(scene: Scene, index: int) -> list[str]:
    """Every direct name of an object: colour + shape, and the shape alone or the colour alone
    ("the red one") where that is unique in the scene."""
    obj = scene.objects[index]
    names = [f"the {obj.name}"]
    if [o.shape for o in scene.objects].count(obj.shape) == 1:
        names.append(f"the {obj.shape}")
    if [o.color for o in scene.objects].count(obj.color) == 1:
        names.append(f"the {obj.color} one")
    return names


def name_words(scene: Scene, index: int, rng: random.Random) -> str:
    """A direct name, the shape alone twice as likely as each other form where it is unique."""
    names = direct_names(scene, index)
    shape_alone = f"the {scene.objects[index].shape}"
    if shape_alone in names:
        names.insert(names.index(shape_alone), shape_alone)
    return rng.choice(names)


def format_point(x: int, y: int, style: str) -> str:
    return COORDINATES[style].format(x=x, y=y)


def compose(
    kind: str,
    source: str,
    target: str | None,
    point: tuple[int, int] | None,
    rng: random.Random,
    held_out: bool = False,
    frame: str | None = None,
    request: str | None = None,
    natural: bool = False,
    further: Mapping[str, str] | None = None,
    points: Sequence[tuple[int, int]] = (),
) -> Phrasing:
    """An instruction from its parts. ``held_out``: the frame is always a held-out one, the request
    form and coordinate format any; otherwise every part is a training one. ``frame`` and
    ``request`` fix those parts (then it ends with a full stop, in sentence case). ``natural``: the
    frame is one of the kind's ``natural_frames`` (a whole sentence, with no request form).
    ``further``: the names of a kind's further roles (``{via}``); ``points``: the task's points,
    for a frame's ``{points}`` (all of them, in one coordinate format, joined by "and")."""
    fixed = frame is not None or request is not None
    task_kind = get_kind(kind)
    frames = task_kind.frames
    if frame is None:
        pool = _parts(frames, held_out, HELD_OUT | task_kind.held_out_frames)
        chosen = [name for name in pool if (name in task_kind.natural_frames) == natural]
        frame = rng.choice(chosen or pool)  # a kind without natural frames words it its own way
    # A frame that opens with the target's preposition ("into the box, put ...") only reads well
    # alone; a natural frame is a sentence of its own.
    requests = [
        r
        for r in _parts(REQUESTS, None if held_out else False)
        if (frame not in task_kind.opening_target_frames or r in ("plain", "please-end"))
        and (frame not in task_kind.natural_frames or r == "plain")
    ]
    request = request or rng.choice(requests)
    family = f"{kind}/{frame}/{request}"
    values = {"source": source, "target": target or "", **(further or {})}
    if "{point}" in frames[frame] or "{points}" in frames[frame]:
        assert point is not None or points
        style = rng.choice(_parts(COORDINATES, None if held_out else False))
        if point is not None:
            values["point"] = format_point(*point, style)
        values["points"] = " and ".join(format_point(*p, style) for p in points)
        family += f"/{style}"
    body = frames[frame].format(**values)
    text = REQUESTS[request].format(frame=body, Frame=body[0].upper() + body[1:])
    if fixed:
        return Phrasing(text if text.endswith("?") else text + ".", family)
    if not text.endswith("?"):
        text += rng.choice(("", ".", ".", "!"))
    if rng.random() < 0.1:
        text = text.lower()
    return Phrasing(text, family)


# ---------------------------------------------------------------------------------------------
# Names as people write them: no article, the direction after the noun, other direction words

NAME_STYLES = ("article", "bare", "post", "synonym")


def name_style(reference: Reference | None, rng: random.Random, held_out: bool = False, style: str = "") -> str:
    """A way to write a name (a family part): ``article`` (ours: "the left cube"), ``bare`` ("left
    cube"), ``post-<preposition>`` ("the cube on the left", for left / right / front / rear) or
    ``syn-<word>`` ("the left-hand cube"); ``held_out`` takes the held-out prepositions and
    synonyms. ``style`` asks for one of ``NAME_STYLES`` where the reference allows it."""
    relation = reference.relation if reference is not None else None
    synonyms = RELATION_SYNONYMS.get(relation or "", ((), ()))[held_out]
    allowed = ["article", "bare"]
    if relation in PAIR_RELATIONS:
        allowed.append("post")
    if synonyms:
        allowed.append("synonym")
    chosen = style if style in allowed else rng.choice(allowed)
    if chosen == "post":
        axis = "lr" if relation in ("left", "right") else "fr"
        fitting = [p for p in POST_PREPOSITIONS if (p in HELD_OUT_POST) == held_out and POST_DIRECTIONS[p] == axis]
        return "post-" + rng.choice(fitting)
    if chosen == "synonym":
        return f"syn-{rng.choice(synonyms)}"
    return chosen


def styled_name(words: str, reference: Reference | None, style: str) -> str:
    """A name (``Reference.words`` or a direct name, "the ...") written in ``style`` (``name_style``)."""
    if style == "bare":
        return re.sub(r"\bthe ", "", words)
    if reference is None or style == "article":
        return words
    relation = reference.relation
    if style.startswith("post-"):
        noun = words.removeprefix(f"the {relation} ")
        return f"the {noun} {POST_PREPOSITIONS[style.removeprefix('post-')]} the {relation}"
    if style.startswith("syn-"):
        return words.replace(f"the {relation} ", f"the {style.removeprefix('syn-')} ", 1)
    raise TaskError(f"unknown name style {style!r}; allowed: {', '.join(NAME_STYLES)}")


# ---------------------------------------------------------------------------------------------
# Made-up verbs: training samples whose frame's verbs are words the model has never seen

# A frame's words that say which object goes where (prepositions, "and ... it", "in sequence"): they
# stay; every other word of a frame is a verb ("put", "pick", "stack") and may be replaced.
FRAME_STRUCTURE_WORDS = frozenset(
    {"on", "onto", "top", "of", "into", "in", "inside", "to", "at", "and", "it", "down", "up", "over", "sequence"}
)
_ONSETS = (
    "b",
    "d",
    "f",
    "g",
    "k",
    "l",
    "m",
    "n",
    "p",
    "r",
    "s",
    "t",
    "v",
    "z",
    "bl",
    "br",
    "dr",
    "fl",
    "gl",
    "gr",
    "kr",
    "pl",
    "sk",
    "sl",
    "sn",
    "sp",
    "tr",
    "zw",
)
_VOWELS = ("a", "e", "i", "o", "u", "ai", "ee", "oo", "ou")
_CODAS = ("", "", "n", "m", "r", "l", "k", "t", "sk", "nd", "mp", "rt")


def known_words() -> frozenset[str]:
    """Every word our generator can write (held-out parts included; every registered kind's frames)
    and every word the phrase reader knows: a made-up verb must be none of them."""
    return _known_words(task_kinds())


@functools.cache
def _known_words(kinds: tuple[str, ...]) -> frozenset[str]:
    frames = [t for name in kinds for t in get_kind(name).frames.values()]
    texts = [*frames, *REQUESTS.values(), *COORDINATES.values()]
    words = {w.lower() for text in texts for w in _WORD.findall(text)}
    words |= {w for name in (*COLORS, *SHAPES, *FIXTURES, *WIPE_SHAPES) for w in name.split()}
    words |= (
        set(SHAPE_WORDS) | GRASPABLE_WORDS | AREA_WORDS | set(OUTLINE_WORDS) | _STOP_WORDS | {"the", "one", "nearest"}
    )
    words |= {part for word in (*RELATION_WORDS, *COLOR_WORDS) for part in word.split("-")}
    words |= {part for preposition in POST_PREPOSITIONS.values() for part in preposition.split()} | _DETERMINERS
    return frozenset(words)


def nonce_word(rng: random.Random) -> str:
    """A pronounceable made-up word (one or two syllables) that is no word ``known_words`` holds."""
    known = known_words()
    while True:
        word = "".join(rng.choice(_ONSETS) + rng.choice(_VOWELS) + rng.choice(_CODAS) for _ in range(rng.randint(1, 2)))
        if word not in known and len(word) > 2:
            return word


def with_nonce_verbs(phrasing: Phrasing, rng: random.Random) -> Phrasing:
    """``phrasing`` with every verb of its frame (each word not in ``FRAME_STRUCTURE_WORDS``)
    replaced by a made-up word, the same verb by the same word, letter case kept; the family gains
    ``/nonce``. A model trained on some of these learns to tell the roles apart by the frame's
    structure (prepositions, word order), not by verbs, so an unseen verb does not flip them."""
    parts = phrasing.family.split("/")
    template = get_kind(parts[0]).frames.get(parts[1], "") if len(parts) > 1 else ""
    if not template:
        raise TaskError(f"no frame to find the verbs of in the family {phrasing.family!r}")
    verbs = {w for w in _WORD.findall(template) if w not in FRAME_STRUCTURE_WORDS}
    made = {verb: nonce_word(rng) for verb in sorted(verbs)}

    def replace(match: re.Match[str]) -> str:
        word = match[0]
        new = made.get(word.lower())
        if new is None:
            return word
        return new.upper() if word.isupper() and len(word) > 1 else new.capitalize() if word[0].isupper() else new

    text = re.sub(r"[A-Za-z]+", replace, phrasing.text) if made else phrasing.text
    return Phrasing(text, f"{phrasing.family}/nonce")


# ---------------------------------------------------------------------------------------------
# Reading instructions back


_NUMBER = r"(\d{1,3})"
_POINT_PATTERNS = (
    # x=76, y=65 / x 76 y 65 / x: 76, y: 65 / x = 76 and y = 65
    re.compile(rf"\bx\s*[=:]?\s*{_NUMBER}\s*(?:,|and)?\s*\by\s*[=:]?\s*{_NUMBER}\b", re.IGNORECASE),
    # [76, 65] / (76, 65) / <76, 65> / [76, 65, 22] (the published moves add the target's height)
    re.compile(rf"[\[(<]\s*{_NUMBER}\s*,\s*{_NUMBER}\s*(?:,\s*\d{{1,3}}\s*)?[\])>]"),
)


def named_point(text: str) -> tuple[int, int] | None:
    """The first point ``text`` names, in any of ``COORDINATES``' formats (and ``[x, y, z]``), on
    the table or not; None without one."""
    found = [m for pattern in _POINT_PATTERNS for m in [pattern.search(text)] if m is not None]
    if not found:
        return None
    match = min(found, key=lambda m: m.start())
    return int(match[1]), int(match[2])


def named_points(text: str) -> list[tuple[int, int]]:
    """Every point ``text`` names, in the order it names them (``named_point``'s formats)."""
    found = {m.start(): m for pattern in _POINT_PATTERNS for m in pattern.finditer(text)}
    return [(int(found[start][1]), int(found[start][2])) for start in sorted(found)]


def find_point(text: str) -> tuple[int, int] | None:
    """The first point of the table ``text`` names (``named_point``); None without one or when it
    is off the table."""
    point = named_point(text)
    return point if point is not None and not off_table(point) else None


def off_table(point: tuple[int, int]) -> bool:
    return not all(0 <= v < GRID_SIZE for v in point)


_COLOR = "|".join(COLORS)
_SHAPE = "|".join(sorted((*SHAPES, *FIXTURES, *WIPE_SHAPES), key=len, reverse=True))
_GROUP = rf"object|area|{_SHAPE}"
_DIRECT = re.compile(rf"the (?:(?P<color>{_COLOR}) )?(?P<shape>{_SHAPE})|the (?P<alone>{_COLOR}) (?:one|object)")
_RELATIVE = re.compile(rf"the (?P<relation>{'|'.join(r for r in RELATIONS if r != 'nearest')}) (?P<group>{_GROUP})")
_NEAREST = re.compile(rf"the (?P<group>{_GROUP}) nearest to (?P<anchor>.+)")


def read_direct(scene: Scene, words: str) -> int:
    """The object a direct name ("the red cube", "the cube", "the red one") names."""
    match = _DIRECT.fullmatch(words)
    if match is None:
        raise TaskError(f"{words!r} is not a name of an object")
    if match["alone"]:
        found = [i for i, o in enumerate(scene.objects) if o.color == match["alone"]]
    else:
        found = [
            i for i, o in enumerate(scene.objects) if o.shape == match["shape"] and match["color"] in (None, o.color)
        ]
    if len(found) != 1:
        what = "no object" if not found else f"{len(found)} objects"
        raise TaskError(f"{what} in the scene match {words!r}")
    return found[0]


def read_name(scene: Scene, words: str, exclude: int | None = None) -> tuple[int, Reference | None]:
    """(index, reference) of the object ``words`` names: directly, or by a relative reference
    (resolved among the candidates, ``exclude`` left out); ``TaskError`` saying what failed."""
    words = " ".join(words.lower().split())
    relative = _RELATIVE.fullmatch(words)
    nearest = _NEAREST.fullmatch(words)
    if relative is None and nearest is None:
        return read_direct(scene, words), None
    if nearest is not None:
        reference = Reference("nearest", nearest["group"], read_direct(scene, nearest["anchor"]))
    else:
        assert relative is not None
        reference = Reference(relative["relation"], relative["group"])
    return reference.resolve(scene, exclude), reference


_DIRECT_NAME = rf"the (?:(?:{_COLOR}) )?(?:{_SHAPE})|the (?:{_COLOR}) (?:one|object)"
_ANY_NAME = (
    rf"{_DIRECT_NAME}|the (?:{'|'.join(r for r in RELATIONS if r != 'nearest')}) (?:{_GROUP})"
    rf"|the (?:{_GROUP}) nearest to (?:the (?:(?:{_COLOR}) )?(?:{_SHAPE}))"
)


def _pattern(template: str) -> re.Pattern[str]:
    text = re.escape(template)
    for slot in ("source", "target"):
        text = text.replace(re.escape("{" + slot + "}"), f"(?P<{slot}>{_ANY_NAME})")
    return re.compile(text.replace(re.escape("{point}"), "(?P<point>.+)"), re.IGNORECASE)


_REQUEST_PATTERNS = [
    (
        name,
        re.compile(
            re.escape(template.rstrip("?"))
            .replace(re.escape("{Frame}"), "(?P<frame>.+)")
            .replace(re.escape("{frame}"), "(?P<frame>.+)"),
            re.IGNORECASE,
        ),
    )
    for name, template in sorted(REQUESTS.items(), key=lambda item: item[0] == "plain")  # plain last
]


def _frame_patterns() -> list[tuple[str, str, re.Pattern[str]]]:
    """(kind, frame, pattern) of every registered kind's frames, compiled once per registry state."""
    signature = tuple((name, tuple(REGISTRY[name].frames.items())) for name in task_kinds())
    return _compiled_frames(signature)


@functools.lru_cache(maxsize=8)
def _compiled_frames(signature: tuple[tuple[str, tuple[tuple[str, str], ...]], ...]) -> list:
    return [(kind, name, _pattern(template)) for kind, frames in signature for name, template in frames]


def parse_instruction(scene: Scene, instruction: str) -> tuple[str, int, int | None, tuple[int, int] | None, str]:
    """(kind, source, target, point, family) of an instruction this module writes; ``TaskError``
    saying which part could not be read."""
    text = _in_our_words(" ".join(instruction.split()).lower().rstrip(".!? "))
    bodies = []
    for request, pattern in _REQUEST_PATTERNS:
        match = pattern.fullmatch(text)
        if match is not None:
            bodies.append((request, match["frame"].rstrip(".!? ")))
    problems: list[str] = []
    for request, body in bodies:
        for kind, frame, pattern in _frame_patterns():
            match = pattern.fullmatch(body)
            if match is None:
                continue
            try:
                if "source" in pattern.groupindex:
                    source, _ = read_name(scene, match["source"])
                else:  # a frame that names no source: the kind's tool ("wipe the left area": the sponge)
                    source = tool_of(scene, kind)
                if get_kind(kind).target == "point":
                    point = find_point(match["point"])
                    if point is None:
                        raise TaskError(f"{match['point']!r} is not a point [x, y] on the table")
                    style = next((s for s in COORDINATES if format_point(*point, s) == match["point"]), "other")
                    return kind, source, None, point, f"{kind}/{frame}/{request}/{style}"
                try:
                    target, _ = read_name(scene, match["target"], exclude=source)
                except TaskError:
                    # "the right cube" of two cubes, the other being the source: compare all of them
                    target, _ = read_name(scene, match["target"])
                    if target == source:
                        raise
                if not get_kind(kind).takes(scene.objects[target]):  # "put ... into" a box or a sorter
                    raise TaskError(f"a {kind} does not go to the {scene.objects[target].name}")
                return kind, source, target, None, f"{kind}/{frame}/{request}"
            except TaskError as error:
                problems.append(f"as {kind}/{frame}: {error}")
    if not problems:
        raise TaskError(f"instruction not understood: {instruction!r} matches none of our phrasings")
    raise TaskError(f"instruction not understood: {instruction!r}; " + "; ".join(dict.fromkeys(problems)))


def tool_of(scene: Scene, kind: str) -> int:
    """The object a kind's frames that name no source take as the source: the scene's one object
    of the kind's ``tool`` shape (a wipe's sponge); ``TaskError`` where there is none or several."""
    tool = get_kind(kind).tool
    found = [k for k, obj in enumerate(scene.objects) if obj.shape == tool]
    if tool is None or len(found) != 1:
        what = "no" if not found else f"{len(found)}"
        raise TaskError(f"a {kind} needs one {tool or 'source'} in the scene, it has {what}")
    return found[0]


def _in_our_words(text: str) -> str:
    """``text`` with each noun phrase in our generator's words (``canonical_name``): "put green star
    into the container on the left" reads as "put the green star into the left container"."""
    pieces, position = [], 0
    for phrase in name_phrases(text):
        at = text.find(phrase, position)
        if at < 0:
            continue
        pieces += [text[position:at], canonical_name(phrase)]
        position = at + len(phrase)
    return "".join([*pieces, text[position:]])


def mentioned_objects(scene: Scene, text: str) -> set[int] | None:
    """Every object some name in ``text`` could mean: what its noun phrases describe (``describe``:
    a relative phrase's candidates), and any colour + shape, shape or colour it mentions elsewhere
    ("any cube"); None when the text names no colour or shape at all."""
    lowered = " ".join(text.lower().split())
    found: set[int] = set()
    named = False
    for phrase in name_phrases(text):  # "the object nearest to the cube" may mean any graspable one
        said = describe(phrase)
        if said.color or said.shape or said.graspable or said.area:
            named = True
            found |= {i for i, o in enumerate(scene.objects) if said.fits(o.shape, o.color)}
    for match in re.finditer(rf"\b(?:({_COLOR}) )?({_SHAPE}|object|one)\b", lowered):
        color, noun = match[1], match[2]
        if noun in ("object", "one") and color is None:
            continue
        named = True
        for i, o in enumerate(scene.objects):
            if (noun in ("object", "one") or o.shape == noun) and color in (None, o.color):
                found.add(i)
    return found if named else None


def plan_warnings(scene: Scene, instruction: str, source: int | None) -> list[str]:
    """What to tell a user about a plan for a free-form instruction: that it is not one of our
    phrasings (why), and that the object the plan picks up (``source``; None: at no object) is not
    one the instruction names, where that can be told."""
    warnings = []
    try:
        parse_instruction(scene, instruction)
    except TaskError as error:
        warnings.append(f"not read as one of our phrasings ({error}); the model answered it anyway")
    named = mentioned_objects(scene, instruction)
    picked = "no object" if source is None else f"the {scene.objects[source].name}"
    if named is not None and source not in named:
        names = ", ".join(f"the {scene.objects[i].name}" for i in sorted(named)) or "no object in the scene"
        warnings.append(f"the plan picks up {picked}, which the instruction does not name (it names {names})")
    return warnings


# ---------------------------------------------------------------------------------------------
# Noun phrases in any wording: which runs of an instruction name an object, and what each one says


# Words that end a noun phrase: prepositions, conjunctions and the like ("the red cube into ...").
_STOP_WORDS = frozenset(
    [
        "and",
        "or",
        "but",
        "in",
        "into",
        "inside",
        "on",
        "onto",
        "to",
        "at",
        "down",
        "over",
        "up",
        "from",
        "with",
        "then",
        "please",
        "it",
        "them",
        "of",
        "for",
        "by",
        "near",
        "next",
        "beside",
        "atop",
        "under",
        "below",
        "above",
        "so",
        "that",
        "which",
        "who",
        "is",
        "are",
        "was",
        "be",
        # the verbs of a sentence that states the goal ("the red cube should be in ...")
        "should",
        "must",
        "goes",
        "go",
        "belongs",
        "needs",
        "has",
        "have",
        "will",
        "can",
        "ends",
        "sits",
        "sitting",
        "ought",
    ]
)
_CHAIN_WORDS = frozenset({"nearest", "closest"})  # "the cube nearest to the star": "to" continues it
_WORD = re.compile(r"[A-Za-z']+")
PHRASE_WORDS = 10
PHRASE_CHARACTERS = 64

_NAMED_SHAPES = frozenset(KNOWN_SHAPES)  # what a phrase may name (not a sorter's hole line)

# What the words of a phrase say, beyond our generator's own vocabulary (so that a user's "block" or
# "back" reads too). The shape and colour words are those of the scene's semantic tokens.
SHAPE_WORDS: dict[str, str] = {
    **{shape.split()[-1]: shape for shape in SHAPES},  # "prism": the triangular prism
    "block": "cube",
    "crescent": "moon",
    "box": CONTAINER,
    "bowl": CONTAINER,
    "bin": CONTAINER,
    "basket": CONTAINER,
    "sorter": SORTER,  # "the shape sorter", "the sorter"
    "sponge": SPONGE,
}
GRASPABLE_WORDS = frozenset({"object", "item", "thing", "piece"})  # "the left object": not a container
# The words that name one of the wipe's areas ("the left area", "the round patch"), and the outline
# words that may come before one (``describe``: "the star area" is an area, not a star).
AREA_WORDS = frozenset({"area", "patch", "region", "zone"})
OUTLINE_WORDS: dict[str, str] = {
    **{outline: outline for outline in AREA_OUTLINES},
    "rectangular": "rectangle",
    "circular": "round",
    "circle": "round",
    "triangular": "triangle",
    "starry": "star",
}
COLOR_WORDS: dict[str, str] = {**{color: color for color in COLORS}, "grey": "gray", "pink": "rose"}
# Direction and size words, ours and their synonyms (a hyphenated word is one word here); each says
# the relation it means.
RELATION_WORDS: dict[str, str] = {
    **{relation: relation for relation in RELATIONS},
    "back": "rear",
    "backmost": "rearmost",
    "hindmost": "rearmost",
    "foremost": "frontmost",
    "left-hand": "left",
    "right-hand": "right",
    "left-side": "left",
    "right-side": "right",
    "front-side": "front",
    "rear-side": "rear",
    "back-side": "rear",
    "far-left": "leftmost",
    "far-right": "rightmost",
    "left-most": "leftmost",
    "right-most": "rightmost",
    "closest": "nearest",
    "highest": "tallest",
    "lowest": "shortest",
}
# The synonyms the generator writes for a relation: (in training data, held out for evaluation).
RELATION_SYNONYMS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "rear": (("back",), ("rear-side",)),
    "front": ((), ("front-side",)),
    "left": (("left-hand",), ("left-side",)),
    "right": (("right-hand",), ("right-side",)),
    "rearmost": (("backmost",), ("hindmost",)),
    "frontmost": ((), ("foremost",)),
    "leftmost": ((), ("far-left",)),
    "rightmost": ((), ("far-right",)),
    "tallest": (("highest",), ()),
    "shortest": (("lowest",), ()),
}
# A direction said after its noun ("the cube on the left"): the words before "the <direction>", by
# the directions they go with; the last two of each are held out for evaluation.
POST_PREPOSITIONS: dict[str, str] = {
    "on": "on",
    "to": "to",
    "at": "at",
    "in": "in",
    # held out
    "over-on": "over on",
    "off-to": "off to",
    "over-at": "over at",
    "toward": "toward",
}
POST_DIRECTIONS = {"on": "lr", "to": "lr", "at": "fr", "in": "fr", "over-on": "lr", "off-to": "lr"}
POST_DIRECTIONS |= {"over-at": "fr", "toward": "fr"}
HELD_OUT_POST = frozenset({"over-on", "off-to", "over-at", "toward"})
# The name styles (family parts) only the natural suite uses: the held-out prepositions and synonyms.
HELD_OUT_STYLES = frozenset(
    {f"post-{name}" for name in HELD_OUT_POST} | {f"syn-{w}" for _, held in RELATION_SYNONYMS.values() for w in held}
)
_DETERMINERS = frozenset({"the", "a", "an", "this", "that"})
_SHAPE_SYNONYMS = {word: shape for word, shape in SHAPE_WORDS.items() if word not in SHAPES and word != "prism"}
# The words that open a shape of two words ("shape" of "shape sorter"): the word after one is that
# shape's own, not a synonym.
_SHAPE_PREFIXES = frozenset(shape.split()[0] for shape in (*SHAPES, *FIXTURES) if " " in shape)
# Words that end a noun phrase's head: a shape, "object", "one" ("the red one").
_HEAD_WORDS = frozenset(w for w in SHAPE_WORDS) | GRASPABLE_WORDS | AREA_WORDS | {"one"}
# Words a noun phrase without a determiner may open with ("place green star into yellow container").
_OPENING_WORDS = (
    frozenset(COLOR_WORDS)
    | _HEAD_WORDS
    | {"triangular"}
    | set(OUTLINE_WORDS)
    | (frozenset(RELATION_WORDS) - {"nearest", "closest"})
)
_COMPOUND = re.compile(r"[A-Za-z']+(?:-[A-Za-z']+)*")
_POST_DIRECTION = re.compile(
    r"(?: (?:over|off|way|out))? (?:on|in|at|to|towards|toward) the "
    r"(left|right|front|rear|back)(?:-hand|-side)?\b(?: (?:side|end|edge)\b)?",
    re.IGNORECASE,
)


def name_phrases(instruction: str) -> list[str]:
    """The noun phrases of ``instruction`` that may name an object, as written, each once
    (``phrase_spans``)."""
    return list(dict.fromkeys(phrase for phrase, _ in phrase_spans(instruction)))


def phrase_spans(instruction: str) -> list[tuple[str, int]]:
    """The noun phrases of ``instruction`` that may name an object, as written.

    A phrase opens with a determiner ("the", "a", "this", ...) or, where there is none, with a word
    that describes an object ("green star" of "place green star into ..."); it ends at its head noun
    (a shape, "object", "one"), or before the next stop word or punctuation where the head is not a
    word we know ("the red cueb"). A "nearest to" / "closest to" runs on into its anchor ("the cube
    nearest to the red star", whose anchor is not a phrase of its own there), and a direction after
    the head belongs to the phrase ("the container in the rear", "the cube over on the left-hand
    side"). At most ``PHRASE_WORDS`` words and ``PHRASE_CHARACTERS`` characters. Found in any
    wording, not from our templates; only whole phrases, so a copy cannot stop half-way. A phrase
    without "the" that describes nothing, or only a direction, is left out, as is one that names
    the table ("the table", "the tabletop": ``SURFACE_WORDS``). Each with where it starts, in order."""
    return list(_phrase_spans(instruction))


# An instruction's phrases are read several times per sample (each role's reasoning line, the
# grounded header, the refusal checks): read once per text, kept for the last few.
@functools.lru_cache(maxsize=256)
def _phrase_spans(instruction: str) -> tuple[tuple[str, int], ...]:
    phrases: list[tuple[str, int]] = []
    covered = 0
    for start in _COMPOUND.finditer(instruction):
        if start.start() < covered:
            continue  # inside an earlier phrase (a "nearest to" phrase's anchor, a direction after it)
        first = start[0].lower()
        if first not in _DETERMINERS and first not in _OPENING_WORDS:
            continue
        end = _phrase_end(instruction, start)
        if end is None:
            continue
        post = _POST_DIRECTION.match(instruction, end)
        fits = post is not None and post.end() - start.start() <= PHRASE_CHARACTERS
        if post is not None and fits and _ends_phrase(instruction, post.end()):
            end = post.end()
        phrase = instruction[start.start() : end]
        covered = end
        # Without "the", a phrase names an object only where it says a colour, a shape or "object"
        # ("green star"), not a direction alone ("front" of "in front of"); the table is no object
        # ("on the table at [30, 40]": the point is where).
        if _names_surface(phrase):
            continue
        if first == "the" or (describe(phrase).says_something and not _bare_direction(phrase)):
            phrases.append((phrase, start.start()))
    return tuple(phrases)


# What the preposition before a noun phrase says of its role. A placing one names where the object
# goes ("into the box", "on top of the star"): that phrase is not the thing to move. A relating one
# relates the object to another without placing it there ("next to the box", "behind the star",
# "at the cube"): no kind places by it, so that phrase is not where the object goes. English
# prepositions, not our frames' (a test checks that every kind's frame agrees); the longest that
# ends right before the phrase counts ("in front of" relates, "in" places).
PLACING_PREPOSITIONS = frozenset(
    {"in", "into", "inside", "inside of", "within", "on", "onto", "on to", "upon", "atop", "on top of", "through"}
)
RELATING_PREPOSITIONS = frozenset(
    {
        *("next to", "close to", "adjacent to", "near to", "in front of", "left of", "right of", "away from"),
        *("near", "nearby", "beside", "besides", "by", "under", "underneath", "below", "beneath", "behind"),
        *("above", "around", "between", "against", "alongside", "along", "across", "from", "with", "at"),
        *("of", "off", "past", "beyond", "outside", "outside of", "toward", "towards", "among", "opposite"),
    }
)
_PREPOSITION_WORDS = max(len(p.split()) for p in PLACING_PREPOSITIONS | RELATING_PREPOSITIONS)
PLACING, RELATING = "placing", "relating"


def preposition_mark(instruction: str, start: int) -> str | None:
    """``PLACING``, ``RELATING`` or None: what the preposition that ends right before ``start`` (where
    a noun phrase opens) says of the phrase's role (None: no preposition we know, or another word)."""
    before = _WORD.findall(instruction[:start].lower())[-_PREPOSITION_WORDS:]
    for size in range(len(before), 0, -1):
        words = " ".join(before[-size:])
        if words in PLACING_PREPOSITIONS:
            return PLACING
        if words in RELATING_PREPOSITIONS:
            return RELATING
    return None


_JOINED = re.compile(r"\s*,?\s*(?:and|or)\s+$", re.IGNORECASE)


def marked_spans(instruction: str) -> list[tuple[str, int, str | None]]:
    """Each noun phrase as written (``phrase_spans``), where it starts, and what the preposition
    before it says (``preposition_mark``). A phrase joined by "and" / "or" to the one before shares
    that one's preposition: "between the box and the star" relates both."""
    return list(_marked_spans(instruction))


@functools.lru_cache(maxsize=256)  # as ``_phrase_spans``
def _marked_spans(instruction: str) -> tuple[tuple[str, int, str | None], ...]:
    spans: list[tuple[str, int, str | None]] = []
    for phrase, start in _phrase_spans(instruction):
        mark = preposition_mark(instruction, start)
        if spans and mark is None:
            before, at, before_mark = spans[-1]
            if _JOINED.fullmatch(instruction[at + len(before) : start]):
                mark = before_mark
        spans.append((phrase, start, mark))
    return tuple(spans)


def phrase_marks(instruction: str) -> dict[str, str | None]:
    """Each noun phrase of ``instruction`` (``name_phrases``) with what the prepositions before it say
    of its role (``marked_spans``): ``PLACING`` or ``RELATING`` where every time it is written
    it follows one of that kind, else None."""
    return _marks_of(marked_spans(instruction))


def _marks_of(spans: Sequence[tuple[str, int, str | None]]) -> dict[str, str | None]:
    marks: dict[str, set[str | None]] = {}
    for phrase, _, mark in spans:
        marks.setdefault(phrase, set()).add(mark)
    return {phrase: next(iter(found)) if len(found) == 1 else None for phrase, found in marks.items()}


SOURCE, TARGET = "source", "target"
BOTH_ROLES = frozenset({SOURCE, TARGET})


def phrase_roles(instruction: str) -> dict[str, frozenset[str]]:
    """Each noun phrase of ``instruction`` with the roles its preposition leaves it
    (``phrase_marks``): after a placing one it may be the target only ("into the box"); after a
    relating one never the target, and the source only where no phrase without a preposition could
    be ("wave at the cube", "look at the star. Drop it in ..."; not "the cylinder" of "move the moon
    near the cylinder"); without one, either, but for the two of "A and B in sequence"
    (``sequence_roles``)."""
    return dict(_phrase_roles(instruction))  # the caller's own copy of the cached reading


@functools.lru_cache(maxsize=256)  # as ``_phrase_spans``: each role's reasoning line asks
def _phrase_roles(instruction: str) -> dict[str, frozenset[str]]:
    spans = _marked_spans(instruction)
    marks = _marks_of(spans)
    free = any(mark is None for mark in marks.values())
    roles = {}
    for phrase, mark in marks.items():
        if mark == PLACING:
            roles[phrase] = frozenset({TARGET})
        elif mark == RELATING:
            roles[phrase] = frozenset() if free else frozenset({SOURCE})
        else:
            roles[phrase] = BOTH_ROLES
    return roles | sequence_roles(instruction, spans)


_IN_SEQUENCE = re.compile(r"\s+in\s+(?:sequence|order)\b", re.IGNORECASE)


def sequence_roles(
    instruction: str, spans: Sequence[tuple[str, int, str | None]] | None = None
) -> dict[str, frozenset[str]]:
    """The roles "A and B in sequence" (or "in order") gives its two phrases, the objects in the
    order they go: A first, the base (the target), then B on it (the source). EB-Manipulation's stack
    sentence and the published generator's say it so ("Stack the red cube and the blue cube in
    sequence": the blue cube goes on the red one). The two phrases come right before the words,
    joined by "and", neither after a preposition, and say different things, and no third one is
    listed before them ("A, B and C in sequence"); else nothing."""
    found = _IN_SEQUENCE.search(instruction)
    if found is None:
        return {}
    spans = _marked_spans(instruction) if spans is None else spans  # ``phrase_roles`` passes its own
    before = [(phrase, start) for phrase, start, mark in spans if start + len(phrase) <= found.start()]
    if len(before) < 2:
        return {}
    (first, first_at), (second, second_at) = before[-2:]
    if len(before) > 2 and instruction[before[-3][1] + len(before[-3][0]) : first_at].strip() == ",":
        return {}  # "A, B and C in sequence": three objects, more than one task
    marks = {phrase: mark for phrase, _, mark in spans}
    joined = instruction[first_at + len(first) : second_at].strip().lower() == "and"
    closing = instruction[second_at + len(second) : found.start()].strip() == ""
    if not (joined and closing) or first == second or marks[first] is not None or marks[second] is not None:
        return {}
    return {first: frozenset({TARGET}), second: frozenset({SOURCE})}


@functools.lru_cache(maxsize=4096)  # as ``describe``: asked of every phrase ``phrase_spans`` finds
def _bare_direction(phrase: str) -> bool:
    """A direction with no noun ("the front" of "the cube in the front" where it did not join its
    noun): it names no object, so no place."""
    said = describe(phrase)
    head = _WORD.findall(phrase.lower())[-1:]
    return said.relation is not None and not (
        said.color or said.shape or said.graspable or said.area or head == ["one"]
    )


def placements(instruction: str) -> int:
    """How many places ``instruction`` says to put something: its noun phrases after a placing
    preposition that describe an object, and its points. One task places once; two or more are two
    requests in one ("stack A on B, then put C in D")."""
    placed = sum(1 for phrase, _, mark in marked_spans(instruction) if mark == PLACING and not _bare_direction(phrase))
    points = {m.start() for pattern in _POINT_PATTERNS for m in pattern.finditer(instruction)}
    return placed + len(points)


SURFACE_WORDS = frozenset({"table", "tabletop", "desk", "surface", "floor", "ground", "workspace"})


@functools.lru_cache(maxsize=4096)  # as ``_bare_direction``
def _names_surface(phrase: str) -> bool:
    """Whether ``phrase`` names the surface the objects stand on ("the table"), not an object."""
    head = _WORD.findall(phrase.lower())[-1:]
    return bool(head) and head[0] in SURFACE_WORDS and not describe(phrase).shape


def _ends_phrase(text: str, position: int) -> bool:
    """Whether a phrase may end at ``position``: the text ends, punctuation follows, or a word that
    is not a noun phrase's own ("the cube on the left into ...", not "on the left container")."""
    if position >= len(text) or text[position] != " ":
        return True
    word = _COMPOUND.match(text, position + 1)
    return word is None or word[0].lower() not in _OPENING_WORDS


def _phrase_end(text: str, start: re.Match[str]) -> int | None:
    """Where the phrase that opens with ``start`` ends (None: it has no word after a determiner)."""
    first = start[0].lower()
    end = None if first in _DETERMINERS else start.end()
    position, count, previous, chaining = start.end(), 1, first, False
    if first in _HEAD_WORDS and not _head_continues(text, position):
        return end
    while count < PHRASE_WORDS and text[position : position + 1] == " ":
        word = _COMPOUND.match(text, position + 1)
        if word is None or word.end() - start.start() > PHRASE_CHARACTERS:
            break
        lowered = word[0].lower()
        chained = (lowered == "to" and previous in _CHAIN_WORDS) or (lowered in _DETERMINERS and chaining)
        if (lowered in _STOP_WORDS or lowered in _DETERMINERS) and not chained:
            break
        count, previous, position = count + 1, lowered, word.end()
        chaining = lowered == "to" or (chaining and lowered in _DETERMINERS)
        if not chained:
            end = position
        if text[position : position + 1] != " ":
            break  # punctuation ends it
        if lowered in _HEAD_WORDS and not _head_continues(text, position):
            break  # the head noun ends it
    return end


def _head_continues(text: str, position: int) -> bool:
    """Whether the phrase runs on past a head word: into a "nearest to", or from an outline word
    that is a shape too into an area word ("the star area")."""
    word = _COMPOUND.match(text, position + 1) if text[position : position + 1] == " " else None
    return word is not None and (word[0].lower() in _CHAIN_WORDS or word[0].lower() in AREA_WORDS)


def _chain_follows(text: str, position: int) -> bool:
    word = _COMPOUND.match(text, position + 1) if text[position : position + 1] == " " else None
    return word is not None and word[0].lower() in _CHAIN_WORDS


def copied_name(phrase: str) -> str:
    """A noun phrase of the instruction as the reasoning copies it: in lower case, and opening with
    "the" where it opens with no determiner ("The red cube", "green star" -> "the red cube", "the
    green star"), its words otherwise as written. Every copy then opens as our own names do, so
    the choice between two phrases is made at their first word that differs, not at how a sentence
    happens to begin."""
    lowered = phrase.lower()
    first = _COMPOUND.match(lowered)
    return lowered if first is not None and first[0] in _DETERMINERS else f"the {lowered}"


@functools.lru_cache(maxsize=4096)  # asked of every phrase of every instruction; phrases repeat
def canonical_name(phrase: str) -> str:
    """A noun phrase in our generator's own words: "the", colour, relation, shape, so that "green
    star", "the cube on the left", "the back container" and "the left-hand cube" read as "the green
    star", "the left cube", "the rear container" and "the left cube"."""
    words = [w.lower() for w in _COMPOUND.findall(phrase)]
    if words[:1] and words[0] in _DETERMINERS:
        words = words[1:]
    for k, word in enumerate(words):
        if RELATION_WORDS.get(word) == "nearest":
            anchor = canonical_name(" ".join(words[k + 2 :] if words[k + 1 : k + 2] == ["to"] else words[k + 1 :]))
            return f"{canonical_name(' '.join(words[:k]))} nearest to {anchor}"
    joined = " " + " ".join(words)
    post = _POST_DIRECTION.search(joined)
    if post is not None:
        words = [post[1].lower(), *joined[: post.start()].split()]
    # a synonym's word after the first word of a two-word shape is that shape's ("shape sorter")
    words = [
        COLOR_WORDS.get(
            w, RELATION_WORDS.get(w, w if k and words[k - 1] in _SHAPE_PREFIXES else _SHAPE_SYNONYMS.get(w, w))
        )
        for k, w in enumerate(words)
    ]
    words = [w for w in words if w not in ("side", "end", "edge")]
    return " ".join(["the", *words])


@dataclass(frozen=True)
class Description:
    """What a noun phrase says of the object it names: a colour, a shape, that it is graspable
    ("object") or one of the wipe's areas ("area", ``AREA_WORDS``), a relation ("left",
    "tallest", "nearest") and for "nearest to" the anchor's own description. Words it does not
    know say nothing; ``read_whole``: it holds no such word (so what it says is all it says)."""

    color: str | None = None
    shape: str | None = None
    graspable: bool = False
    relation: str | None = None
    anchor: Description | None = None
    read_whole: bool = False
    area: bool = False

    @property
    def says_something(self) -> bool:
        named = self.color is not None or self.shape is not None or self.graspable or self.area
        return named or self.relation is not None

    def fits(self, shape: str, color: str) -> bool:
        """Whether an object of ``shape`` and ``color`` is one the phrase may name (for a relative
        phrase: one of its candidates)."""
        if shape not in _NAMED_SHAPES:
            return False  # a line no phrase names: a sorter's hole (``lines.hole_line``)
        if self.color is not None and color != self.color:
            return False
        if self.shape is not None and shape != self.shape:
            return False
        if self.area and shape not in AREAS:
            return False
        return not (self.graspable and shape in UNGRASPABLE)


@functools.lru_cache(maxsize=4096)  # as ``canonical_name``; a ``Description`` is frozen
def describe(phrase: str) -> Description:
    """Read a noun phrase ("the left cube", "the red one", "the star closest to the blue box")."""
    words = _WORD.findall(phrase.lower())
    for k, word in enumerate(words):
        if RELATION_WORDS.get(word) == "nearest":
            rest = words[k + 1 :]
            anchor = describe(" ".join(rest[1:] if rest[:1] == ["to"] else rest)) if rest else None
            head = describe(" ".join(words[:k]))
            return Description(head.color, head.shape, head.graspable, "nearest", anchor, False, head.area)
    color = next((COLOR_WORDS[w] for w in words if w in COLOR_WORDS), None)
    area = next((k for k, w in enumerate(words) if w in AREA_WORDS), None)
    if area is not None:  # "the star area": an area of the star outline; "the left area": any area
        outline = OUTLINE_WORDS.get(words[area - 1]) if area else None
        shape = f"{outline} area" if outline else None
    else:
        shape = next((SHAPE_WORDS[w] for w in words if w in SHAPE_WORDS), None)
    compounds = _COMPOUND.findall(phrase.lower())
    relation = next((RELATION_WORDS[w] for w in compounds if w in RELATION_WORDS), None)
    if relation is None:
        relation = next((RELATION_WORDS[w] for w in words if w in RELATION_WORDS), None)
    whole = all(w in _READ_WORDS for w in words)
    graspable = area is None and any(w in GRASPABLE_WORDS for w in words)
    return Description(color, shape, graspable, relation, None, whole, area is not None)


# The words a phrase may hold that ``describe`` reads (the rest of a direction said after the noun too).
_READ_WORDS = frozenset(
    {*_DETERMINERS, *COLOR_WORDS, *SHAPE_WORDS, *GRASPABLE_WORDS, *RELATION_WORDS, "one", "triangular"}
    | AREA_WORDS
    | set(OUTLINE_WORDS)
    | {"side", "end", "edge", "hand", "most", "far"}
    | {"on", "in", "at", "to", "towards", "toward", "over", "off", "way", "out"}
)


# ---------------------------------------------------------------------------------------------
# Choosing references


def clear_references(scene: Scene, index: int, group: str | None = None, exclude: int | None = None) -> list[Reference]:
    """Every relative reference that names object ``index`` with the generator's margin; ``group``
    limits them to one group (default: ``object`` or ``container``, and the object's shape)."""
    obj = scene.objects[index]
    if obj.shape in FIXTURES or obj.shape == SPONGE:
        return []  # a scene's one sorter, or its one sponge, is named by its shape
    if group:
        groups = [group]
    elif obj.shape in AREAS:
        groups = ["area", obj.shape]
    else:
        groups = [CONTAINER] if obj.is_container else ["object", obj.shape]
    found = []
    for name in dict.fromkeys(groups):
        found += clear_references_in_group(scene, index, name, exclude)
    return found


def pick_reference(rng: random.Random, references: list[Reference]) -> Reference | None:
    """One reference, its kind (EB's pair words, -most, height, nearest) drawn evenly first."""
    if not references:
        return None
    kinds: dict[str, list[Reference]] = {}
    for reference in references:
        kind = (
            "pair"
            if reference.relation in PAIR_RELATIONS
            else "extreme"
            if reference.relation in EXTREME_RELATIONS
            else reference.measure
        )
        kinds.setdefault(kind, []).append(reference)
    return rng.choice(kinds[rng.choice(sorted(kinds))])


def reference_words(scene: Scene, index: int, reference: Reference | None, rng: random.Random) -> str:
    return reference.words(scene) if reference is not None else name_words(scene, index, rng)


__all__ = [
    "COORDINATES",
    "HELD_OUT",
    "PLACING",
    "PLACING_PREPOSITIONS",
    "RELATING",
    "RELATING_PREPOSITIONS",
    "REQUESTS",
    "Description",
    "Phrasing",
    "clear_references",
    "compose",
    "describe",
    "direct_name",
    "find_point",
    "held_out_parts",
    "is_held_out",
    "kind_frames",
    "known_words",
    "marked_spans",
    "mentioned_objects",
    "name_phrases",
    "nonce_word",
    "parse_instruction",
    "phrase_marks",
    "phrase_roles",
    "phrase_spans",
    "pick_reference",
    "placements",
    "preposition_mark",
    "read_name",
    "with_nonce_verbs",
]
