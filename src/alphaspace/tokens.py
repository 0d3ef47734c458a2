"""Semantic tokens: the vocabulary, the two prompt encoders, the answer encoder and its strict parser.

* ``desk``: the published format token for token: a description of the grid, the objects' heights
  as a JSON map, the task, then ``<desk>``, 25 lines of 25 coarse cells, ``</desk>``. A cell is
  ``<|r-c|><|empty|>`` or ``<|r-c|>`` followed by ``<|local-i-j|><|color|><|shape|>`` per object in it
  (and ``<|yaw-k|>`` after the shape of a turned object: a scene without rotation is the published
  format byte for byte).
* ``compact``: one line per object, tallest first: ``<|shape|><|color|><|r-c|><|local-i-j|> height``,
  with ``<|yaw-k|>`` after the colour where the object is turned, then the task. The object's name
  comes first so that a model finds an object named in the task by the tokens that name it and reads
  its cell and height right after (the reasoning repeats the line).
  The shape leads because a task always names the shape and names the colour only when the shape is
  not unique: the model writes the shape from the task, then copies what follows it in the scene.
  (Colour first, a shape-only task made the model recall the token *before* the shape, and it chose
  the wrong object for ~70% of such tasks.) The tallest object, which sets the safe height, is the
  first line.

An object's yaw (``world.SceneObject.yaw``) is one token ``<|yaw-k|>``, k in 1-119 bins of 3 degrees
counter-clockwise seen from above (a corner 2 cm from the centre moves 1 mm a bin). An object at its
shape's reference pose (yaw 0, as every object of place, stack and move stands) has none, so that
unrotated scenes read as before and a kind that never turns its objects pays no tokens for it.

An answer is ``<think>`` reasoning ``</think>``, a blank line, then one line per step:
``Step k: ["<|r-c|>", "<|local-i-j|>", Z, Roll, Pitch, Yaw, Gripper]``.
"""

from __future__ import annotations

import json
import re

from alphaspace.errors import ParseError, SceneError
from alphaspace.lines import (  # noqa: F401  (scene lines are part of the prompt format's interface)
    CELL_PREFIX,
    COARSE_OF,
    LOCAL_OF,
    cell_tokens,
    compact_line,
    compact_order,
    feature_lines,
    point_line,
    scene_lines,
    yaw_token,
)
from alphaspace.tasks.kinds import get_kind, step_counts, task_kinds
from alphaspace.tasks.language import find_point
from alphaspace.tasks.schema import PICK_AND_PLACE, PlanSchema
from alphaspace.world import (
    AREA_END,
    COARSE_SIZE,
    COLORS,
    FIXTURES,
    LOCAL_SIZE,
    MAX_ROTATION,
    MAX_Z,
    REFUSAL_REASONS,
    SHAPES,
    SORTABLE_SHAPES,
    WIPE_SHAPES,
    YAW_BINS,
    Action,
    Cell,
    Plan,
    Refusal,
    Scene,
    SceneObject,
)

ENCODINGS = ("desk", "compact")
# Version of the prompt and answer text, recorded in datasets and checkpoints. 9: an object the gripper
# holds (a scene observed mid-episode) is marked (``HELD_TOKEN``; scenes without one read as in 8),
# and a plan from such a scene goes on from the grasp; 8: the wipe's sponge
# and areas, and the lines of an area's two ends (new tokens; scenes without them read as in 7);
# 7: shape sorters and
# the lines of their holes (new tokens; scenes without one read as in 6); 6: a turned object
# carries a yaw token, and the compact prompt's first line names no step count (a kind's plan has
# its own, ``tasks.schema``); 5: "Stack the A and
# the B in sequence" puts B on A (4: A on B), instructions from many families, relative references
# resolved in the reasoning, a named point found in any coordinate format; 4: the reasoning starts
# with the tallest object, source included (3: "Tallest other" after the target); 3: a point the task
# names (a move's target) is in the compact prompt as cell tokens too (2: coordinates only); 2:
# compact lines put the shape before the colour (1: colour first). A model only plans well with the
# version it learned.
FORMAT_VERSION = 9


def format_mismatch(recorded: object) -> str | None:
    """Why text of prompt format ``recorded`` (a dataset's or checkpoint's) cannot be used, or None.
    A missing record counts as the current format."""
    if recorded is None or recorded == FORMAT_VERSION:
        return None
    return (
        f"prompt format {recorded}; this version writes format {FORMAT_VERSION} "
        "(the object in the gripper marked, sponges, areas and their ends, shape sorters and their holes, "
        "yaw tokens and no fixed step count in the compact prompt, "
        "stacks 'in sequence' base first, relative references resolved in the reasoning, "
        "reasoning from the tallest object, move targets "
        "as cells, scene lines shape first)"
    )


STEP_COUNT = PICK_AND_PLACE.count  # the pick and place's steps: where no kind's schema is given

COARSE_TOKENS = [f"<|{r}-{c}|>" for r in range(COARSE_SIZE) for c in range(COARSE_SIZE)]
LOCAL_TOKENS = [f"<|local-{i}-{j}|>" for i in range(LOCAL_SIZE) for j in range(LOCAL_SIZE)]
COLOR_TOKENS = [f"<|{color}|>" for color in COLORS]
SHAPE_TOKENS = [f"<|{shape}|>" for shape in SHAPES]
YAW_TOKENS = [f"<|yaw-{k}|>" for k in range(1, YAW_BINS)]
FIXTURE_TOKENS = [f"<|{shape}|>" for shape in FIXTURES] + [f"<|{shape} hole|>" for shape in SORTABLE_SHAPES]
WIPE_TOKENS = [f"<|{shape}|>" for shape in (*WIPE_SHAPES, AREA_END)]
EMPTY_TOKEN = "<|empty|>"
# The object between the closed fingers, in a scene observed mid-episode: the compact prompt writes
# this token as a line of its own after the object's line; the desk prompt names the object after it
# on a ``Held:`` line.
HELD_TOKEN = "<|held|>"
MARKUP_TOKENS = ["<desk>", "</desk>", "<scene>", "</scene>", "<think>", "</think>"]
# The whole semantic vocabulary, in a fixed order (tokenizers add these as normal tokens; the newest
# last, so that older tokens keep their ids).
SEMANTIC_TOKENS = [
    *COARSE_TOKENS,
    *LOCAL_TOKENS,
    *COLOR_TOKENS,
    *SHAPE_TOKENS,
    EMPTY_TOKEN,
    *MARKUP_TOKENS,
    *YAW_TOKENS,
    *FIXTURE_TOKENS,
    *WIPE_TOKENS,
    HELD_TOKEN,
]

DESK_SYSTEM = (
    "You control a robot arm above a table seen as a 100x100 grid. The grid is written as a 25x25 "
    "desk of coarse cells <|row-col|>; each coarse cell holds a 4x4 block of local cells "
    "<|local-row-col|>, so fine x = 4*row + local row and fine y = 4*col + local col. An empty cell "
    "is <|empty|>; an occupied one names its local cell, colour and shape. Heights are in grid units. "
    "Answer with your reasoning in <think></think>, then seven steps, each "
    '["<|row-col|>", "<|local-row-col|>", Z, Roll, Pitch, Yaw, Gripper] with Z the gripper-tip '
    "height, rotations in 0-120 (3 degrees each) and gripper 1 open, 0 closed."
)
COMPACT_SYSTEM = (
    "Objects, tallest first, as shape, colour, yaw where turned, cell, local cell, height. "
    "Answer with <think></think> and the plan's steps."
)


# Lookup tables by fine coordinate: encoding a desk is the generator's hot loop.
_EMPTY_CELLS = [[f"{prefix}{EMPTY_TOKEN}" for prefix in row] for row in CELL_PREFIX]
_EMPTY_ROWS = ["".join(row) for row in _EMPTY_CELLS]


def _object_tokens(obj: SceneObject) -> str:
    return f"{LOCAL_OF[obj.x][obj.y]}<|{obj.color}|><|{obj.shape}|>{yaw_token(obj.yaw)}"


def encode_desk(scene: Scene, instruction: str) -> str:
    if any(obj.shape in (*FIXTURES, *WIPE_SHAPES) for obj in scene.objects):
        fixture = next(obj for obj in scene.objects if obj.shape in (*FIXTURES, *WIPE_SHAPES))
        raise SceneError(
            f"the desk prompt (the published format) cannot write the {fixture.name} "
            "(a sorter's holes, a sponge, an area and its ends); "
            "use the compact prompt for this scene"
        )
    occupied: dict[int, list[str]] = {}
    for obj in scene.objects:
        r, c = obj.x // LOCAL_SIZE, obj.y // LOCAL_SIZE
        cells = occupied.setdefault(r, list(_EMPTY_CELLS[r]))
        cells[c] = (cells[c] if cells[c] != _EMPTY_CELLS[r][c] else CELL_PREFIX[r][c]) + _object_tokens(obj)
    rows = list(_EMPTY_ROWS)
    for r, cells in occupied.items():
        rows[r] = "".join(cells)
    heights = json.dumps({f"<|{o.color}|><|{o.shape}|>": o.height for o in scene.objects})
    grasped = None if scene.held is None else scene.objects[scene.held]
    held = "" if grasped is None else f"\nHeld: <|{grasped.color}|><|{grasped.shape}|>"
    return (
        f"{DESK_SYSTEM}\nObject heights: {heights}{held}\nTask: {instruction}\n<desk>\n" + "\n".join(rows) + "\n</desk>"
    )


def picked_object(scene: Scene, plan: Plan, schema: PlanSchema = PICK_AND_PLACE) -> int | None:
    """The object ``plan`` picks up: the one its reasoning's ``Source`` line quotes (the last such
    line, after any resolution), else the one at the cell of the first step that ``schema`` puts at
    the source; None where neither is an object of ``scene``."""
    lines = {compact_line(obj): k for k, obj in enumerate(scene.objects)}
    quoted = [line.split(": ", 1)[1].strip() for line in plan.reasoning.splitlines() if _SOURCE_LINE.match(line)]
    if quoted and quoted[-1] in lines:
        return lines[quoted[-1]]
    first = next((k for k, spec in enumerate(schema.steps) if spec.at == "source"), None)
    if first is None or first >= len(plan.actions):
        return None
    at = plan.actions[first]
    return next((k for k, o in enumerate(scene.objects) if (o.x, o.y) == (at.x, at.y)), None)


_SOURCE_LINE = re.compile(r"^Source(?:, [^:]*)?: <\|")


def named_point_line(instruction: str) -> str | None:
    """The :func:`point_line` of the location the instruction names, in any coordinate format
    (``[76, 65]``, ``(76, 65)``, ``x=76, y=65``, ...; ``tasks.language.find_point``); None without
    one (or off the table)."""
    point = find_point(instruction)
    return None if point is None else point_line(*point)


def target_line(instruction: str) -> str | None:
    """The compact prompt's ``Target:`` line for the location the instruction names, or None."""
    point = named_point_line(instruction)
    return None if point is None else f"Target: {point}"


def encode_compact(scene: Scene, instruction: str) -> str:
    """The compact prompt: one line per object (tallest first), the task, and for a task that names a
    point of the table, that point as its cell tokens (so a model copies the cell like an object's);
    the object in the gripper (``Scene.held``) has a ``HELD_TOKEN`` line after its own."""
    lines = [
        line
        for i in compact_order(scene)
        for line in (
            compact_line(scene.objects[i]),
            *feature_lines(scene.objects[i]),
            *((HELD_TOKEN,) if i == scene.held else ()),
        )
    ]
    prompt = f"{COMPACT_SYSTEM}\n<scene>\n" + "\n".join(lines) + f"\n</scene>\nTask: {instruction}"
    target = target_line(instruction)
    return prompt if target is None else f"{prompt}\n{target}"


def encode_prompt(scene: Scene, instruction: str, encoding: str = "compact") -> str:
    if encoding == "desk":
        return encode_desk(scene, instruction)
    if encoding == "compact":
        return encode_compact(scene, instruction)
    raise ValueError(f"unknown encoding {encoding!r}; allowed: {', '.join(ENCODINGS)}")


_COLOR_ALT = "|".join(COLORS)
_SHAPE_ALT = "|".join(sorted((*SHAPES, *FIXTURES, *WIPE_SHAPES), key=len, reverse=True))
_YAW = r"(?:<\|yaw-(\d+)\|>)?"
_OBJECT_RE = re.compile(rf"<\|local-(\d+)-(\d+)\|><\|({_COLOR_ALT})\|><\|({_SHAPE_ALT})\|>{_YAW}")
_COMPACT_LINE_RE = re.compile(
    rf"<\|({_SHAPE_ALT})\|><\|({_COLOR_ALT})\|>{_YAW}<\|(\d+)-(\d+)\|><\|local-(\d+)-(\d+)\|>\s+(\d+)"
)
_FEATURE_SHAPE = rf"(?:(?:{'|'.join(SORTABLE_SHAPES)}) hole|{AREA_END})"  # a sorter's hole, an area's end
_HOLE_LINE_RE = re.compile(rf"<\|{_FEATURE_SHAPE}\|><\|({_COLOR_ALT})\|>{_YAW}<\|\d+-\d+\|><\|local-\d+-\d+\|>\s+\d+")
_DESK_CELL_RE = re.compile(r"<\|(\d+)-(\d+)\|>((?:(?!<\|\d+-\d+\|>).)*)")


def _section(text: str, start: str, end: str) -> tuple[str, str]:
    """(the text between ``start`` and ``end``, the instruction after ``Task:``)."""
    begin, finish = text.find(start), text.find(end)
    if begin < 0 or finish < begin:
        raise ParseError(f"prompt lacks a {start} ... {end} block")
    task = re.search(r"^Task: (.*)$", text, re.MULTILINE)
    return text[begin + len(start) : finish], task.group(1) if task else ""


def decode_compact(prompt: str, profile: str = "default") -> tuple[Scene, str]:
    """(scene, instruction) from a compact prompt; the objects come in the prompt's order (tallest first)."""
    body, instruction = _section(prompt, "<scene>", "</scene>")
    objects: list[SceneObject] = []
    held = None
    for number, line in enumerate(body.strip().splitlines(), 1):
        match = _COMPACT_LINE_RE.fullmatch(line.strip())
        if match is None:
            if _HOLE_LINE_RE.fullmatch(line.strip()):
                continue  # a sorter's hole or an area's end: its object's line says where it is
            if line.strip() == HELD_TOKEN:
                if held is not None or not objects:
                    raise ParseError(f"a {HELD_TOKEN} line must follow the one object held", number, line)
                held = len(objects) - 1
                continue
            raise ParseError("malformed scene line", number, line)
        objects.append(_line_object(match, number))
    return _scene(objects, profile, held), instruction


def decode_desk(prompt: str, profile: str = "paper") -> tuple[Scene, str]:
    """(scene, instruction) from a desk prompt; heights come from its JSON map."""
    body, instruction = _section(prompt, "<desk>", "</desk>")
    heights_line = re.search(r"^Object heights: (\{.*\})$", prompt, re.MULTILINE)
    if heights_line is None:
        raise ParseError("prompt lacks the 'Object heights:' line")
    try:
        heights = json.loads(heights_line.group(1))
    except json.JSONDecodeError as error:
        raise ParseError(f"object heights are not JSON: {error}") from None
    objects = []
    for number, line in enumerate(body.strip().splitlines(), 1):
        for cell in _DESK_CELL_RE.finditer(line):
            content = cell.group(3)
            if content == EMPTY_TOKEN:
                continue
            found = list(_OBJECT_RE.finditer(content))
            if not found or "".join(m.group(0) for m in found) != content:
                raise ParseError("malformed desk cell", number, cell.group(0))
            for m in found:
                x, y = _cell_to_fine(int(cell[1]), int(cell[2]), int(m[1]), int(m[2]), number)
                key = f"<|{m[3]}|><|{m[4]}|>"
                if key not in heights:
                    raise ParseError(f"no height given for {key}", number)
                objects.append(_make_object(m[3], m[4], x, y, heights[key], number, m[5]))
    held = None
    held_line = re.search(r"^Held: <\|([a-z]+)\|><\|([a-z ]+)\|>$", prompt, re.MULTILINE)
    if held_line is not None:
        names = [(o.color, o.shape) for o in objects]
        if held_line.group(1, 2) not in names:
            raise ParseError(f"the object held, {held_line.group(0)[6:]}, is not on the desk")
        held = names.index(held_line.group(1, 2))
    return _scene(objects, profile, held), instruction


def _scene(objects: list[SceneObject], profile: str, held: int | None) -> Scene:
    try:
        return Scene(tuple(objects), profile, held)
    except SceneError as error:
        raise ParseError(str(error)) from None


def _cell_to_fine(r: int, c: int, i: int, j: int, line: int) -> tuple[int, int]:
    try:
        return Cell(r, c, i, j).fine
    except SceneError as error:
        raise ParseError(str(error), line) from None


def _make_object(
    color: str, shape: str, x: int, y: int, height: object, line: int, yaw: str | None = None
) -> SceneObject:
    try:
        return SceneObject(color, shape, x, y, height, int(yaw or 0))  # type: ignore[arg-type]
    except SceneError as error:
        raise ParseError(str(error), line) from None


def _line_object(match: re.Match[str], line: int) -> SceneObject:
    """The object of a matched compact line (``_COMPACT_LINE_RE``)."""
    x, y = _cell_to_fine(*(int(v) for v in match.group(4, 5, 6, 7)), line)
    return _make_object(match[2], match[1], x, y, int(match[8]), line, match[3])


# ---------------------------------------------------------------------------------------------
# Answers


def encode_step(action: Action) -> str:
    x, y = action.x, action.y
    return (
        f'["{COARSE_OF[x][y]}", "{LOCAL_OF[x][y]}", '
        f"{action.z}, {action.roll}, {action.pitch}, {action.yaw}, {action.gripper}]"
    )


REFUSE = "Refuse: "
CANDIDATE = "Candidate: "


def encode_answer(answer: Plan | Refusal) -> str:
    """A plan's answer (its reasoning, then its steps), or a refusal's: its reasoning, then
    ``Refuse: <reason>`` and one ``Candidate: <compact line>`` per object that fits."""
    if isinstance(answer, Refusal):
        tail = "".join(f"\n{CANDIDATE}{compact_line(o)}" for o in answer.candidates)
        return f"<think>\n{answer.reasoning}\n</think>\n\n{REFUSE}{answer.reason}{tail}"
    steps = "\n".join(f"Step {k}: {encode_step(a)}" for k, a in enumerate(answer.actions, 1))
    return f"<think>\n{answer.reasoning}\n</think>\n\n{steps}"


_STEP_RE = re.compile(r"step\s*(\d+)\s*:?\s*(.*)", re.IGNORECASE)
_COARSE_FIELD = re.compile(r"""["']?\s*<\|(\d+)-(\d+)\|>\s*["']?""")
_LOCAL_FIELD = re.compile(r"""["']?\s*<\|local-(\d+)-(\d+)\|>\s*["']?""")
_INT_FIELD = re.compile(r"[+-]?\d+")
_NUMERIC_FIELDS = (("Z", MAX_Z), ("Roll", MAX_ROTATION), ("Pitch", MAX_ROTATION), ("Yaw", MAX_ROTATION), ("Gripper", 1))


def _parse_step(body: str, line: int) -> Action:
    body = body.strip()
    if not (body.startswith("[") and body.endswith("]")):
        raise ParseError("a step must be a [...] list", line, body)
    fields = [f.strip() for f in body[1:-1].split(",")]
    if len(fields) != 7:
        raise ParseError(
            f"a step has 7 fields (cell, local cell, Z, Roll, Pitch, Yaw, Gripper), got {len(fields)}", line, body
        )
    coarse = _COARSE_FIELD.fullmatch(fields[0])
    if coarse is None:
        raise ParseError("field 1 must be a coarse cell token <|row-col|>", line, fields[0])
    local = _LOCAL_FIELD.fullmatch(fields[1])
    if local is None:
        raise ParseError("field 2 must be a local cell token <|local-row-col|>", line, fields[1])
    r, c, i, j = int(coarse[1]), int(coarse[2]), int(local[1]), int(local[2])
    for name, value, size in (("coarse row", r, COARSE_SIZE), ("coarse column", c, COARSE_SIZE)):
        if value >= size:
            raise ParseError(f"{name} {value} out of range [0, {size - 1}]", line, fields[0])
    for name, value in (("local row", i), ("local column", j)):
        if value >= LOCAL_SIZE:
            raise ParseError(f"{name} {value} out of range [0, {LOCAL_SIZE - 1}]", line, fields[1])
    numbers = []
    for (name, high), text in zip(_NUMERIC_FIELDS, fields[2:], strict=True):
        if _INT_FIELD.fullmatch(text) is None:
            raise ParseError(f"{name} must be an integer in [0, {high}]", line, text)
        value = int(text)
        if not 0 <= value <= high:
            raise ParseError(f"{name} {value} out of range [0, {high}]", line, text)
        numbers.append(value)
    return Action(LOCAL_SIZE * r + i, LOCAL_SIZE * c + j, *numbers)


# ``steps`` of ``parse_reply``: the step counts some registered task kind's plans may have.
KIND_STEPS = "kinds"


def kind_step_counts() -> frozenset[int]:
    """The step counts the registered task kinds' plans may have (``tasks.kinds.step_counts``: a
    kind's ``steps``, and its steps after the grasp)."""
    return frozenset(n for name in task_kinds() for n in step_counts(get_kind(name)))


def parse_answer(text: str, steps: int | range | str | None = KIND_STEPS) -> Plan:
    """Answer text -> ``Plan``, or ``ParseError`` saying what is wrong and on which line (a
    refusal included: ``parse_reply`` reads those).

    Accepts the published format with any spacing; the ``<think>`` block is optional. ``steps`` is
    the number of steps required, or a range of them (``None``: any number, at least one; by
    default a count some registered kind's plans have, ``kind_step_counts``: a kind's own range is
    its ``violations``' to check).
    """
    reply = parse_reply(text, steps)
    if isinstance(reply, Refusal):
        raise ParseError(f"the answer is a refusal ({reply.reason}), not a plan")
    return reply


def parse_reply(text: str, steps: int | range | str | None = KIND_STEPS) -> Plan | Refusal:
    """Answer text -> ``Plan`` or ``Refusal`` (``Refuse: <reason>`` and its ``Candidate:`` lines
    after the reasoning), or ``ParseError``."""
    if not isinstance(text, str):
        raise ParseError(f"an answer must be text, got {type(text).__name__}")
    lines = text.splitlines()
    reasoning = ""
    start = 0
    opening = next((n for n, line in enumerate(lines) if line.strip()), None)
    if opening is not None and lines[opening].strip().startswith("<think>"):
        closing = next((n for n in range(opening, len(lines)) if "</think>" in lines[n]), None)
        if closing is None:
            raise ParseError("<think> is never closed by </think>", opening + 1)
        inner = "\n".join(lines[opening : closing + 1])
        inner = inner[inner.index("<think>") + len("<think>") : inner.rindex("</think>")]
        reasoning = inner.strip("\n")
        tail = lines[closing][lines[closing].rindex("</think>") + len("</think>") :]
        lines = [*([""] * closing), tail, *lines[closing + 1 :]]
        start = closing
    body = [(n, lines[n].strip()) for n in range(start, len(lines)) if lines[n].strip()]
    if body and body[0][1].startswith(REFUSE.strip()):
        return _parse_refusal(body, reasoning)
    actions: list[Action] = []
    for number in range(start, len(lines)):
        line = lines[number].strip()
        if not line:
            continue
        match = _STEP_RE.fullmatch(line)
        if match is None:
            raise ParseError("expected a line 'Step k: [...]'", number + 1, line)
        if int(match[1]) != len(actions) + 1:
            raise ParseError(f"expected step {len(actions) + 1}, got step {match[1]}", number + 1, line)
        actions.append(_parse_step(match[2], number + 1))
    if not actions:
        raise ParseError("the answer has no steps")
    allowed = kind_step_counts() if steps == KIND_STEPS else {steps} if isinstance(steps, int) else steps
    if allowed is not None and len(actions) not in allowed:
        counts = sorted(allowed)
        expected = str(counts[0]) if len(counts) == 1 else f"one of {', '.join(map(str, counts))}"
        raise ParseError(f"the answer has {len(actions)} steps, expected {expected}")
    return Plan(tuple(actions), reasoning)


def _parse_refusal(body: list[tuple[int, str]], reasoning: str) -> Refusal:
    """``Refuse: <reason>`` and ``Candidate: <line>`` lines (numbered as in the answer) -> ``Refusal``."""
    (number, first), *rest = body
    reason = first[len(REFUSE.strip()) :].strip()
    if reason not in REFUSAL_REASONS:
        raise ParseError(f"unknown refusal reason; allowed: {', '.join(REFUSAL_REASONS)}", number + 1, reason)
    candidates = []
    for number, line in rest:
        if not line.startswith(CANDIDATE.strip()):
            raise ParseError("expected a line 'Candidate: <object line>' after the refusal", number + 1, line)
        match = _COMPACT_LINE_RE.fullmatch(line[len(CANDIDATE.strip()) :].strip())
        if match is None:
            raise ParseError(
                "a candidate is a scene line <|shape|><|color|><|r-c|><|local-i-j|> height", number + 1, line
            )
        candidates.append(_line_object(match, number + 1))
    return Refusal(reason, reasoning, tuple(candidates))
