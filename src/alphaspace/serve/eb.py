"""EB-Manipulation's text and the published server's JSON, read into our scenes and written back.

The coordinate transform (EB's 1-cm bins against our grid):

* **x, y.** EB's X and Y bins (0-100 over 1 m; X away from the robot, Y to its right as EB's front
  camera sees it, REFERENCE §3) are our fine cells one for one: x = X, y = Y. The two frames agree on
  every direction word (front = smaller x, left = smaller y), so "the left object" names the same one
  in both. Bin 100, the workspace's far edge, has no cell and is refused.
* **Scale.** One grid unit stands for one EB bin on every axis (x, y and heights alike), so a scene
  keeps its proportions: a 4-cm cube in EB is 4 units tall here. Checked against EB's own worked
  pick and stack examples: planned from their scenes, our grasps land within 3 bins of the
  demonstrated ones in x and y and 0-2 bins lower, a stack's release within 4 and 3
  (tests/test_serve.py); a pick's release is lower than EB's, which drops from above the container.
* **z in.** EB gives an object's z bin at its centre, the table top being bin ``TABLE_BIN`` (15): an
  object at z reads as height ``2 * (z - 15)`` units (z 17 -> 4, z 18 -> 6), at least 1; a z below the
  table, or one giving a height over 30, is refused.
* **Z out.** Our Z is the fingertips' height above the table, so EB's Z bin is ``15 + Z``. Rotations are
  EB's own bins (our convention is EB's: degrees = bin * 3 - 180) and the gripper is 1 open, 0 closed
  (EB: above 0.5 is open), both passed through.

What EB sends (its ``planner/manip_planner.py``, ``read_eb_messages``; tests/fixtures/eb_requests
holds every form as its code builds it): one user message with EB's system prompt, ``n_shots`` worked
examples (each with its own ``Human Instruction`` and ``Input``: never the scene) and then the query,
``Human Instruction: ...``, ``Input: {'object 1': [x, y, z], ...}``, ``Output gripper actions: ``. On
a later turn it rebuilds that message with the new ``Input`` and the executed steps appended as
``[[action], 'feedback'], `` (``chat_history`` off), or adds a user turn with the instruction and the
step history but no coordinates (``chat_history`` on), when the scene is the last turn's that had
them, and the reply says which. Images (``language_only`` off) are not read, and the reply says so.
A request whose scene cannot be read is still answered 200 with EB's JSON, an empty
``executable_plan`` and the reason: EB ends its whole evaluation run on an HTTP error.

**The shape sorter.** EB's sorter reads z ≈ 37, far above its objects (15-20): an entry at
``SORTER_Z`` or above is the sorter, whatever its key says (z alone decides it). It is our sorter
(``world.SORTER``: ``SORTER_HEIGHT`` tall), and EB's z is taken for its lid's top: in EB's own worked
examples the release comes 2-4 bins above it. So every step over the sorter's footprint goes out
raised by the difference between that top and ours (``TABLE_BIN + SORTER_HEIGHT``), and one over our
star hole goes to EB's, at the sorter's centre (``EB_HOLE_OFFSETS``; EB's other holes' places are not
known here, so ours are sent); the other steps go out as they are. EB's text gives no yaw, of the
sorter or of an object: both are taken at yaw 0 and a warning says so (EB's star hole is the
sorter's centre, so its cell holds at any turn of the sorter; the turn the insertion needs does not).

**The wipe.** EB's sponge reads z 18-19 and its areas 15, the table's bin: an entry at
``SPONGE_Z`` or above in a wipe's scene is the sponge, the others areas (z alone decides it). EB's
text gives neither an area's outline nor its yaw: an anonymous area is taken for a rectangle
(``EB_AREA``) at yaw 0, so the sweep runs along x through its centre, and a warning says so; a key
that names its outline (``'red round area'``) is read. The sweep's height is EB's: our grasp Z on a
sponge as tall as EB's z says, 17-18 in EB's bins as its worked plans.

What EB's text lacks: its objects are anonymous (``'object 1'``). Our tokens need a colour and a
shape, and nothing in the coordinates tells a cube from a container. So a key's words are read when
it has them (``'red star'``, ``'red-star'``, ``'object 2 (red star)'``, ``'container'``): a missing
colour gets the first colour no other object of that shape has, a missing shape makes the object a
cube, and every guess is reported as a warning (in ``reasoning_and_reflection`` for EB). Name the
objects in the keys for real use.
"""

from __future__ import annotations

import ast
import json
import math
import re
from dataclasses import dataclass
from typing import Any

from alphaspace.errors import RequestError
from alphaspace.world import (
    AREA_HEIGHT,
    AREA_OUTLINES,
    AREAS,
    COLORS,
    CONTAINER,
    DEFAULT_ORIENTATION,
    GRID_SIZE,
    MAX_HEIGHT,
    MIN_HEIGHT,
    SHAPE_GEOMETRY,
    SHAPES,
    SORTABLE_SHAPES,
    SORTER,
    SORTER_HEIGHT,
    SPONGE,
    Plan,
    Scene,
    SceneObject,
    sorter_holes,
)

TABLE_BIN = 15  # EB's z bin of the table top
UNKNOWN_SHAPE = "cube"  # what an object whose key names no shape is taken for
# EB's z bin from which an entry is its shape sorter: EB's sorters read about 37, its objects 15-20, and
# the tallest object our heights allow reads 30 (``MAX_HEIGHT`` units, ``height_from_z``).
SORTER_Z = 33
# A wipe scene's entry from this z bin up is its sponge (EB's read 18-19), below it an area (15).
SPONGE_Z = 17
EB_AREA = "rectangle area"  # what an area whose key names no outline is taken for
Z_MODES = ("eb", "grid")  # how the published API's z is read: EB's bins, or our heights (and Z) as they are

# EB's own names, where its ``form_obs_for_input`` keeps them: "first star", "second triangular", ...
_SHAPE_WORDS = sorted(
    [*SHAPES, SORTER, "sorter", "prism", "triangular", "box", "bowl", SPONGE, *AREAS, "area"], key=len, reverse=True
)
_SHAPE_OF = {
    "prism": "triangular prism",
    "triangular": "triangular prism",
    "box": CONTAINER,
    "bowl": CONTAINER,
    "sorter": SORTER,
    "area": EB_AREA,
}
# One entry of EB's object text: 'name': [x, y, z] (quotes either way, numbers possibly decimal).
_ENTRY = re.compile(
    r"""(['"])(?P<name>[^'"]{1,80})\1\s*:\s*\[\s*(?P<x>-?\d+(?:\.\d+)?)\s*,\s*(?P<y>-?\d+(?:\.\d+)?)\s*,"""
    r"""\s*(?P<z>-?\d+(?:\.\d+)?)\s*\]"""
)
# EB's planner (``planner/manip_planner.py``): the query after the worked examples, its executed steps
# appended as ``[[action], 'feedback'], `` (``chat_history`` off), or a follow-up turn without
# coordinates (``chat_history`` on).
_QUERY = "## Now you are supposed to follow"
_HUMAN = re.compile(r"Human Instruction:[ \t]*(?P<instruction>[^\n]*)")
_INPUT = re.compile(r"Input:\s*(?P<objects>\{[^{}]*\})")
_ACTIONS = "Output gripper actions:"
_CHAT = re.compile(r"The human instruction is:[ \t]*(?P<instruction>[^\n]*)")
_CHAT_STEP = re.compile(r"^\s*Step \d+, the output action \*\*.*?\*\*, env feedback: (?P<feedback>.*)$", re.MULTILINE)
_FEEDBACK = re.compile(r"task intended to\s+(?P<instruction>.+?)\s*At this moment", re.IGNORECASE | re.DOTALL)
_LABEL = re.compile(r"^\s*(?:human\s+)?(?:instruction|task)\s*:\s*", re.IGNORECASE)


@dataclass(frozen=True)
class Observation:
    """A scene read from EB's text or the published JSON, with what had to be guessed. ``turn``: the
    user turn (from 1) whose coordinates the scene is, of ``turns``; ``steps``: the steps EB says it
    has executed; ``images``: the images the latest turn carried (this model reads none)."""

    scene: Scene
    instruction: str
    warnings: tuple[str, ...] = ()
    feedback: str = ""  # EB's feedback text of a follow-up turn, if any
    turn: int = 1
    turns: int = 1
    steps: int = 0
    images: int = 0
    # (object index, bins): a fixture whose top EB reads higher than ours (a shape sorter), and by how
    # much the steps over it go out raised (``eb_answer``)
    raised: tuple[tuple[int, int], ...] = ()


def read_name(key: str) -> tuple[str | None, str | None]:
    """(colour, shape) named by an object key: ``red-cube``, ``red cube``, ``object 1 (red cube)``,
    ``triangular_prism``, ``container``; None for what the key does not say."""
    words = (" " + re.sub(r"[-_()/:,]", " ", key.lower()) + " ").replace(" grey ", " gray ")  # EB writes both
    color = next((c for c in COLORS if f" {c} " in words), None)
    shape = next((s for s in _SHAPE_WORDS if f" {s} " in words), None)
    return color, _SHAPE_OF.get(shape, shape) if shape else None


def height_from_z(z: float, name: str) -> int:
    """Our height for an object whose centre is at EB's z bin (``2 * (z - TABLE_BIN)``, at least 1)."""
    if z < TABLE_BIN:
        raise RequestError(400, f"{name}: z {z:g} is below EB's table top (bin {TABLE_BIN})")
    height = max(MIN_HEIGHT, round(2 * (z - TABLE_BIN)))
    if height > MAX_HEIGHT:
        raise RequestError(400, f"{name}: z {z:g} makes it {height} units tall, over {MAX_HEIGHT}")
    return height


def _cell(value: float, axis: str, name: str) -> int:
    cell = round(value)
    if not 0 <= cell < GRID_SIZE:
        raise RequestError(400, f"{name}: {axis} {value:g} is outside the bins 0-{GRID_SIZE - 1}")
    return cell


def build_scene(
    entries: list[tuple[str, float, float, float]], z_mode: str = "eb"
) -> tuple[Scene, list[str], tuple[tuple[int, int], ...]]:
    """A scene from ``(key, x, y, z)`` entries (``z_mode``: ``eb`` bins or our ``grid`` heights), the
    warnings for what the keys did not say, and the fixtures EB reads taller than ours
    (``Observation.raised``). Two objects may share a coarse cell (each keeps its own fine cell); two
    with the same colour and shape are refused. In EB's bins an entry at ``SORTER_Z`` or above is a
    shape sorter, whatever its key says."""
    if z_mode not in Z_MODES:
        raise RequestError(400, f"z must be one of {', '.join(Z_MODES)}, got {z_mode!r}")
    if not entries:
        raise RequestError(400, "no objects: expected at least one 'name': [x, y, z]")
    named = [(key, *read_name(key), x, y, z) for key, x, y, z in entries]
    if z_mode == "eb":
        named = [(key, color, SORTER if z >= SORTER_Z else shape, x, y, z) for key, color, shape, x, y, z in named]
    taken = {(color, shape) for _, color, shape, *_ in named if color and shape}
    objects, warnings, raised = [], [], []
    for key, color, shape, x, y, z in named:
        if shape == SORTER and z_mode == "eb":
            raised.append((len(objects), max(0, round(z) - TABLE_BIN - SORTER_HEIGHT)))
            warnings.append(
                f"'{key}' at z {z:g} is the shape sorter: its lid's top taken at bin {z:g}, and its yaw, which "
                "EB's text does not give, at 0"
            )
        if shape is None:
            shape = UNKNOWN_SHAPE
            warnings.append(f"'{key}' names no shape: taken for a {UNKNOWN_SHAPE}")
        if color is None:
            color = next((c for c in COLORS if (c, shape) not in taken), None)
            if color is None:
                raise RequestError(400, f"'{key}': every colour of a {shape} is taken ({len(COLORS)} colours)")
            warnings.append(f"'{key}' names no colour: taken for {color}")
        if (color, shape) in {(o.color, o.shape) for o in objects}:
            raise RequestError(400, f"two objects are both the {color} {shape} ('{key}' is the second)")
        taken.add((color, shape))
        if shape == EB_AREA and not any(outline in key.lower() for outline in AREA_OUTLINES):
            warnings.append(
                f"'{key}' is an area whose outline and yaw EB's text does not give: taken for a rectangle at yaw 0"
            )
        if shape == SORTER and z_mode == "eb":
            height = SORTER_HEIGHT
        elif shape in AREAS:
            height = AREA_HEIGHT  # flush with the table, whatever z says
        else:
            height = round(z) if z_mode == "grid" else height_from_z(z, f"'{key}'")
        try:
            objects.append(SceneObject(color, shape, _cell(x, "x", f"'{key}'"), _cell(y, "y", f"'{key}'"), height))
        except ValueError as error:
            raise RequestError(400, f"'{key}': {error}") from None
    if raised and any(o.shape in SORTABLE_SHAPES for o in objects):
        warnings.append("EB's text gives no object's yaw: each is taken at yaw 0, and its grasp turned for that")
    return Scene(tuple(objects)), warnings, tuple(raised)


def _query(text: str) -> tuple[str, str, list[Any]] | None:
    """(instruction, objects text, executed steps) of the query EB's planner writes after its worked
    examples (the last one in ``text``: never an example's), or None where ``text`` holds none."""
    at = text.rfind(_QUERY)
    human = _HUMAN.search(text, at) if at >= 0 else None
    given = _INPUT.search(text, at) if at >= 0 else None
    if human is None or given is None:
        return None
    tail = text[given.end() :].split(_ACTIONS, 1)[-1].strip() if _ACTIONS in text[given.end() :] else ""
    try:
        steps = ast.literal_eval(f"[{tail.rstrip(', ')}]") if tail else []
    except (ValueError, SyntaxError):
        steps = []
    steps = [step for step in steps if isinstance(step, list) and len(step) == 2]
    return human["instruction"].strip().rstrip("."), given["objects"], steps


def _entries(text: str) -> list[tuple[str, float, float, float]]:
    return [(m["name"].strip(), float(m["x"]), float(m["y"]), float(m["z"])) for m in _ENTRY.finditer(text)]


# EB's spatial templates (REFERENCE §3), and which of a pair each direction word names: front =
# smaller x, rear = larger x, left = smaller y, right = larger y, where that axis dominates the
# offset between the two (EB's 45-degree sectors).
_SHAPE_NAMES = "|".join(sorted(SHAPES, key=len, reverse=True))
_PICK = re.compile(
    rf"pick up the (?P<a_rel>left|right|front|rear) (?P<a>object|{_SHAPE_NAMES}) and place it into the "
    r"(?P<b_rel>left|right|front|rear) container\.?",
    re.IGNORECASE,
)
_STACK = re.compile(
    rf"stack the (?P<b_rel>left|right|front|rear) (?P<b>{_SHAPE_NAMES}) and the (?P<a_rel>left|right|front|rear) "
    rf"(?P<a>{_SHAPE_NAMES}) in sequence\.?",
    re.IGNORECASE,
)
_SORT = re.compile(
    rf"put the (?P<a_rel>left|right|front|rear) (?P<a>{'|'.join(sorted(SORTABLE_SHAPES, key=len, reverse=True))}) "
    r"into the shape sorter\.?",
    re.IGNORECASE,
)
_WIPE = re.compile(r"wipe the (?P<a_rel>left|right|front|rear) area\.?", re.IGNORECASE)
_AXIS = {"front": (0, min), "rear": (0, max), "left": (1, min), "right": (1, max)}


def _named(relation: str, pair: tuple[int, int], entries: list[tuple[str, float, float, float]]) -> int | None:
    """Which of ``pair`` the direction word names, by EB's rule (None where its axis does not
    dominate the offset between them)."""
    axis, pick = _AXIS[relation]
    a, b = (entries[k][1:3] for k in pair)
    if abs(a[axis] - b[axis]) <= abs(a[1 - axis] - b[1 - axis]):
        return None
    return pick(pair, key=lambda k: entries[k][1 + axis])


def infer_roles(instruction: str, entries: list[tuple[str, float, float, float]]) -> tuple[list[str], str]:
    """Names for EB's anonymous objects (``'object N'``) from its spatial episodes' fixed structure
    (REFERENCE §3), and what was inferred; ``([], why)`` where it cannot be decided.

    * pick ("Pick up the left object and place it into the rear container."): two objects of one
      shape and two containers. Every split of the four into two objects and two containers where
      both direction words hold (EB's dominant-axis rule) is tried; the roles are decided when every
      such split names the same object and the same container. The objects' shape, unsaid by
      "object", is taken for a cube.
    * stack ("Stack the front cube and the right star in sequence."): two objects of each of the
      two shapes; every split into two pairs is tried the same way. (Two pairs of one shape, as
      "the front cube and the right cube", tell nothing apart: the words decide alone.)
    * shape sorter ("Put the left star into the shape sorter."): the sorter and two objects of the
      named shape. z alone decides the sorter (the one entry at ``SORTER_Z`` or above); of the rest,
      every pair where the direction word holds is tried, as above, and every other object is taken
      for one of the named shape.
    * wipe ("Wipe the left area."): the sponge and two areas. z alone decides the sponge (the one
      entry at ``SPONGE_Z`` or above); the direction word names one of the areas by EB's rule.

    Apart from the sorter and the sponge nothing here reads z: in EB's scenes objects and containers both stand at
    z 17-19."""
    keys = [key for key, *_ in entries]
    wipe = _WIPE.fullmatch(instruction.strip())
    if wipe is not None:
        return _wipe_roles(wipe, entries)
    sort = _SORT.fullmatch(instruction.strip())
    if sort is not None:
        return _sorter_roles(sort, entries)
    found = _PICK.fullmatch(instruction.strip()) or _STACK.fullmatch(instruction.strip())
    if found is None or len(entries) != 4:
        return [], (
            f"the objects are anonymous and the instruction is not one of EB's spatial sentences over its four "
            f"objects ({len(entries)} given): their shapes and roles cannot be told"
        )
    pick = found.re is _PICK
    shape_a = "cube" if pick and found["a"].lower() == "object" else found["a"].lower()
    shape_b = CONTAINER if pick else found["b"].lower()
    decided: set[tuple[int, int]] = set()
    splits = []
    for first in range(4):
        for second in range(first + 1, 4):
            group_a = (first, second)
            group_b = tuple(k for k in range(4) if k not in group_a)
            source = _named(found["a_rel"].lower(), group_a, entries)
            target = _named(found["b_rel"].lower(), group_b, entries)  # type: ignore[arg-type]
            if source is not None and target is not None:
                decided.add((source, target))
                splits.append(group_a)
    if len(decided) != 1:
        said = "no split" if not decided else f"{len(decided)} different choices"
        return [], f"the objects are anonymous: {said} of the four into EB's roles fits the direction words"
    (source, target), group_a = decided.pop(), splits[0]
    # A split that fits (every one names the same two): the source's pair of one shape, the rest the other.
    names = [f"{color} {shape_a if k in group_a else shape_b}" for k, color in enumerate(list(COLORS)[:4])]
    structure = "two objects and two containers" if pick else "two pairs of shapes"
    what = "objects" if pick else f"{shape_a}s"
    target_word = "container" if pick else shape_b
    note = (
        f"the objects are anonymous: from EB's {'pick' if pick else 'stack'} scene ({structure}), {keys[source]} "
        f"is the {found['a_rel'].lower()} of the {what} and {keys[target]} the {found['b_rel'].lower()} "
        f"{target_word}, the only choice the direction words leave ({len(splits)} split(s) fit)"
    )
    return names, note


def _sorter_roles(found: re.Match[str], entries: list[tuple[str, float, float, float]]) -> tuple[list[str], str]:
    """``infer_roles`` for EB's shape-sorter sentence: the sorter by z, the source by the word."""
    keys = [key for key, *_ in entries]
    sorters = [k for k, (_, _, _, z) in enumerate(entries) if z >= SORTER_Z]
    if len(sorters) != 1:
        return [], (
            f"the objects are anonymous: EB's shape-sorter scene has one entry at z {SORTER_Z} or above (the "
            f"sorter), this one {len(sorters)}"
        )
    relation, shape = found["a_rel"].lower(), found["a"].lower()
    others = [k for k in range(len(entries)) if k != sorters[0]]
    named = {
        source
        for first, second in ((a, b) for i, a in enumerate(others) for b in others[i + 1 :])
        if (source := _named(relation, (first, second), entries)) is not None
    }
    if len(named) != 1:
        said = "no pair" if not named else f"{len(named)} different objects"
        return [], f"the objects are anonymous: {said} of the {len(others)} beside the sorter fit the direction word"
    (source,) = named
    colors = iter(COLORS)
    names = [f"{next(colors)} {SORTER if k == sorters[0] else shape}" for k in range(len(entries))]
    note = (
        f"the objects are anonymous: from EB's shape-sorter scene, {keys[sorters[0]]} is the sorter (the one entry "
        f"at z {SORTER_Z} or above: z alone decides it), {keys[source]} the {relation} {shape}, the only choice "
        f"the direction word leaves, and the other{'s' if len(others) > 2 else ''} taken for {shape}s too"
    )
    return names, note


def _wipe_roles(found: re.Match[str], entries: list[tuple[str, float, float, float]]) -> tuple[list[str], str]:
    """``infer_roles`` for EB's wipe sentence: the sponge by z, the area by the word."""
    keys = [key for key, *_ in entries]
    sponges = [k for k, (_, _, _, z) in enumerate(entries) if z >= SPONGE_Z]
    areas = [k for k in range(len(entries)) if k not in sponges]
    if len(sponges) != 1 or len(areas) != 2:
        return [], (
            f"the objects are anonymous: EB's wipe scene has one entry at z {SPONGE_Z} or above (the sponge) and "
            f"two below it (the areas), this one {len(sponges)} and {len(areas)}"
        )
    relation = found["a_rel"].lower()
    target = _named(relation, (areas[0], areas[1]), entries)
    if target is None:
        return [], f"the objects are anonymous: the direction word '{relation}' does not hold between the two areas"
    colors = iter(COLORS)
    names = [f"{next(colors)} {SPONGE if k == sponges[0] else EB_AREA}" for k in range(len(entries))]
    note = (
        f"the objects are anonymous: from EB's wipe scene, {keys[sponges[0]]} is the sponge (the one entry at z "
        f"{SPONGE_Z} or above: z alone decides it) and {keys[target]} the {relation} area, the only choice the "
        "direction word leaves"
    )
    return names, note


@dataclass(frozen=True)
class EBRequest:
    """What an EB-Manipulation conversation asks, before it is read into a scene: the instruction,
    the objects' ``(key, x, y, z)`` entries, and as in ``Observation``."""

    instruction: str
    entries: tuple[tuple[str, float, float, float], ...]
    warnings: tuple[str, ...] = ()
    feedback: str = ""
    turn: int = 1
    turns: int = 1
    steps: int = 0
    images: int = 0


def read_eb_messages(messages: list[dict[str, Any]]) -> Observation | None:
    """The observation in an EB-Manipulation conversation (``read_eb_request``, then ``observe``), or
    None when no user message holds objects."""
    request = read_eb_request(messages)
    return None if request is None else observe(request)


def read_eb_request(messages: list[dict[str, Any]]) -> EBRequest | None:
    """The request in an EB-Manipulation conversation, or None when no user message holds objects
    (``{'object 1': [x, y, z], ...}``). Read in the latest user message:

    * EB's planner's request: the query after the worked examples (its ``Human Instruction`` and
      ``Input``; the examples' objects are never the scene), and the steps it appends as executed
      (``chat_history`` off), the last one's feedback;
    * a follow-up turn with ``chat_history`` on: its instruction and step history; it gives no
      coordinates, so the scene is the latest earlier turn's that did, and a warning says which;
    * else the latest user message with objects, its instruction (from a follow-up's feedback text,
      else the text before the objects: its ``Instruction:`` line, else its first line).

    ``images`` in a message (its count of image parts, as the server reads it) are not read."""
    users = [m for m in messages if m.get("role") == "user"]
    texts = [str(m.get("content") or "") for m in users]
    if not texts or not any(_ENTRY.search(text) for text in texts):
        return None
    latest, images = texts[-1], int(users[-1].get("images") or 0)
    warnings = (
        [f"{images} image{'s' if images > 1 else ''} not read: this model reads the text alone"] if images else []
    )
    query, chat = _query(latest), _CHAT.search(latest)
    turn, feedback, steps = len(texts), "", 0
    if query is not None:
        instruction, objects, executed = query
        entries = _entries(objects)
        steps, feedback = len(executed), str(executed[-1][1]) if executed else ""
    elif chat is not None and not _ENTRY.search(latest):
        instruction = chat["instruction"].strip().rstrip(".")
        said = _CHAT_STEP.findall(latest)
        steps, feedback = len(said), said[-1].strip() if said else ""
        turn = next(k for k in range(len(texts) - 1, 0, -1) if _ENTRY.search(texts[k - 1]))
        earlier = _query(texts[turn - 1])
        entries = _entries(earlier[1] if earlier is not None else texts[turn - 1])
        warnings.append(f"turn {len(texts)} gives no coordinates: the scene is the one turn {turn} gave")
    else:
        turn = max(k for k in range(1, len(texts) + 1) if _ENTRY.search(texts[k - 1]))
        entries = _entries(texts[turn - 1])
        feedback = next((u for u in reversed(texts) if _FEEDBACK.search(u)), "")
        instruction = _instruction(texts, texts[turn - 1])
    if not instruction:
        raise RequestError(400, "no instruction: expected it before the objects, or EB's feedback text")
    return EBRequest(instruction, tuple(entries), tuple(warnings), feedback, turn, len(texts), steps, images)


def observe(request: EBRequest) -> Observation:
    """``request``'s scene: its objects as their keys name them, EB's anonymous ones (``'object N'``)
    named from its spatial scenes' structure (``infer_roles``); ``RequestError`` with the reason where
    they cannot be."""
    entries = list(request.entries)
    warnings = list(request.warnings)
    if all(read_name(key) == (None, None) for key, *_ in entries):  # EB's own: 'object 1', ...
        names, note = infer_roles(request.instruction, entries)
        if not names:
            raise RequestError(400, note)
        entries = [(name, *values) for name, (_, *values) in zip(names, entries, strict=True)]
        warnings.append(note)
    scene, guessed, raised = build_scene(entries)
    fields = (request.feedback, request.turn, request.turns, request.steps, request.images, raised)
    return Observation(scene, request.instruction, (*warnings, *guessed), *fields)


def _instruction(users: list[str], text: str) -> str:
    for message in users:  # EB's feedback repeats the instruction: "...task intended to <instruction> At this moment"
        found = _FEEDBACK.search(message)
        if found:
            return found["instruction"].strip()
    before = text[: _ENTRY.search(text).start()]  # type: ignore[union-attr]
    before = before[: before.rfind("{")] if "{" in before else before
    lines = [line.strip() for line in before.splitlines() if line.strip()]
    labelled = [_LABEL.sub("", line) for line in lines if _LABEL.match(line)]
    return (labelled or lines or [""])[0]


def read_published(body: Any) -> Observation:
    """The published server's request: ``{"instruction": str, "objects": [{"<color>-<shape>": [x, y, z]},
    ...]}``, with our optional ``"z": "eb" | "grid"`` (default ``eb``: the published client sends EB's
    table-top values, about 17-18)."""
    if not isinstance(body, dict):
        raise RequestError(400, "the body must be a JSON object with 'instruction' and 'objects'")
    instruction, objects = body.get("instruction"), body.get("objects")
    if not isinstance(instruction, str) or not instruction.strip():
        raise RequestError(400, "'instruction' must be a non-empty string")
    if not isinstance(objects, list):
        raise RequestError(400, "'objects' must be a list of {\"<color>-<shape>\": [x, y, z]}")
    entries = []
    for index, item in enumerate(objects):
        if not isinstance(item, dict) or not item:
            raise RequestError(400, f'objects[{index}] must be a mapping {{"<color>-<shape>": [x, y, z]}}')
        for key, value in item.items():  # every key: two objects in one mapping are two objects
            if not (isinstance(value, list) and len(value) == 3 and all(_is_number(v) for v in value)):
                raise RequestError(400, f"objects[{index}]['{key}'] must be [x, y, z], got {value!r}")
            entries.append((str(key), float(value[0]), float(value[1]), float(value[2])))
    scene, warnings, raised = build_scene(entries, str(body.get("z", "eb")))
    return Observation(scene, instruction.strip(), tuple(warnings), raised=raised)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def to_eb_action(values: list[int], z_mode: str = "eb", raised: int = 0) -> list[int]:
    """One action ``[x, y, z, roll, pitch, yaw, gripper]`` in EB's bins (``grid``: as it is), its Z
    ``raised`` bins higher (a step over a fixture EB reads taller than ours, ``eb_step``)."""
    x, y, z, *rest = values
    return [x, y, TABLE_BIN + z + raised if z_mode == "eb" else z, *rest]


# Where EB's sorter has a hole, from its centre in its own frame, where its worked examples show it
# ("the star hole is at the center of the shape sorter"); its other holes' places are not known here.
EB_HOLE_OFFSETS = {"star": (0.0, 0.0)}


def eb_step(scene: Scene, raised: tuple[tuple[int, int], ...], values: list[int]) -> list[int]:
    """One action of our plan in EB's bins (``to_eb_action``). A step over the footprint of a fixture
    EB reads taller than ours (``raised``: a shape sorter) goes out that many bins higher and, where
    it is over our hole of a shape whose hole EB's sorter has elsewhere (``EB_HOLE_OFFSETS``: the
    star's, at its centre), moved by the difference of the two holes' places."""
    x, y = values[0], values[1]
    for index, bins in raised:
        fixture = scene.objects[index]
        angle = math.radians(fixture.degrees)
        dx, dy = x - fixture.x, y - fixture.y
        u, v = dx * math.cos(angle) + dy * math.sin(angle), -dx * math.sin(angle) + dy * math.cos(angle)
        if max(abs(u), abs(v)) > SHAPE_GEOMETRY[fixture.shape].width / 2:
            continue
        hole = min(sorter_holes(fixture), key=lambda h: math.hypot(h.x - x, h.y - y))
        if hole.shape in EB_HOLE_OFFSETS and math.hypot(hole.x - x, hole.y - y) <= 2:
            ox, oy = EB_HOLE_OFFSETS[hole.shape]
            x = round(fixture.x + ox * math.cos(angle) - oy * math.sin(angle)) + x - hole.x
            y = round(fixture.y + ox * math.sin(angle) + oy * math.cos(angle)) + y - hole.y
        return to_eb_action([x, y, *values[2:]], raised=bins)
    return to_eb_action(values)


def step_words(plan: Plan) -> list[str]:
    """Each step of ``plan`` in words, from what it changes (the plan of any kind, whatever its
    schema): the gripper closing or opening, a lift or a descent over the same cell, or a move to
    another cell (turned, where the yaw changes)."""
    words = []
    previous = None
    for action in plan.actions:
        if previous is not None and (action.x, action.y, action.z) == (previous.x, previous.y, previous.z):
            said = "close the gripper" if action.gripper < previous.gripper else "open the gripper"
            said = said if action.gripper != previous.gripper else "hold still"
        elif previous is not None and (action.x, action.y) == (previous.x, previous.y):
            said = f"{'lift' if action.z > previous.z else 'lower'} to Z {action.z}"
        else:
            said = f"move above [{action.x}, {action.y}] at Z {action.z}"
        if action.yaw != (previous.yaw if previous is not None else DEFAULT_ORIENTATION[2]):
            said += f", turned to yaw {action.yaw}"
        words.append(said)
        previous = action
    return words


def eb_answer(observation: Observation | None, plan: Plan | None, error: str = "", refusal: str = "") -> str:
    """EB-Manipulation's answer JSON for ``plan`` (None: no plan, with ``error``, or the model's
    ``refusal`` in words): the reasoning, a language plan of one line per step and the executable
    plan in EB's bins. Without a plan the executable plan is empty, which ends only that episode;
    without an ``observation`` (EB's text could not be read into a scene) ``error`` says why."""
    if observation is None:
        reason = f"No plan: EB's request could not be read into a scene: {error}"
        empty = {"visual_state_description": "", "reasoning_and_reflection": reason, "language_plan": ""}
        return json.dumps(empty | {"executable_plan": []})
    objects = "; ".join(f"the {o.name} at [{o.x}, {o.y}], {o.height} tall" for o in observation.scene.objects)
    notes = [f"Warning: {w}." for w in observation.warnings]
    if observation.feedback or observation.steps:
        done = (
            f" after {observation.steps} executed step{'s' if observation.steps != 1 else ''}"
            if observation.steps
            else ""
        )
        notes.append(f"Replanned{done} from the coordinates of turn {observation.turn} of {observation.turns}.")
    if plan is None:
        answer = {
            "visual_state_description": objects,
            "reasoning_and_reflection": " ".join([*notes, refusal or f"No plan: {error}"]),
            "language_plan": "",
            "executable_plan": [],
        }
    else:
        steps = [f"{n}. {words}" for n, words in enumerate(step_words(plan), 1)]
        answer = {
            "visual_state_description": objects,
            "reasoning_and_reflection": " ".join([*notes, plan.reasoning]).strip(),
            "language_plan": "\n".join(steps),
            "executable_plan": [eb_step(observation.scene, observation.raised, a.to_list()) for a in plan.actions],
        }
    return json.dumps(answer)
