"""Grounding the answer grammar in one scene and one instruction: the reasoning's header (``Header``)
quotes the scene's lines, copies the instruction's noun phrases and resolves relative phrases from
the quoted values, and the height lines follow from the lines chosen."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from alphaspace.decoding.pieces import (
    THINK_CLOSE,
    Reasoning,
    answer_pieces,
    symbols,
)
from alphaspace.tasks.language import (
    BOTH_ROLES,
    PHRASE_CHARACTERS,
    SOURCE,
    TARGET,
    Description,
    copied_name,
    describe,
    named_point,
    named_points,
    off_table,
    phrase_roles,
    placements,
)
from alphaspace.tasks.pick_place import height_lines, pick_place_values
from alphaspace.tasks.references import MEASURES, RELATIONS
from alphaspace.tasks.refusals import standing_at
from alphaspace.tasks.schema import PICK_AND_PLACE, Facts, PlanSchema
from alphaspace.tokens import CANDIDATE, REFUSE, STEP_COUNT, point_line
from alphaspace.world import MAX_Z, PROFILES, UNGRASPABLE


@dataclass(frozen=True)
class Name:
    """A phrase of the instruction a role may copy, read against the scene's lines (``describe``).

    ``fits``: the lines it may name, for a relative phrase its candidates (None: it says no colour,
    shape or "object" this reader knows: any line); ``relation``: the (measure, direction) a relative
    phrase is resolved by (None: named directly); ``anchors``: the lines a "nearest to" phrase's
    anchor may be (None: any); ``whole``: every word of it is one the reader knows and it says no
    relation, so it names one object only where it fits one line; ``roles``: the roles the
    preposition before it leaves it (``language.phrase_roles``: after a placing one it names where
    the source goes, never the source; after a relating one never the target)."""

    symbols: tuple[str, ...]
    fits: frozenset[int] | None = None
    relation: tuple[str, str] | None = None
    anchors: frozenset[int] | None = None
    whole: bool = False
    roles: frozenset[str] = BOTH_ROLES

    def may_name(self, stage: int) -> bool:
        """Whether the phrase may be the source's (stage 1) or the target's (stage 2)."""
        return (SOURCE if stage == 1 else TARGET) in self.roles


@dataclass(frozen=True)
class Header:
    """The grounded reasoning's object lines, one whole line at a time (``header_options``):

    * ``Tallest: <line>``;
    * for the source, then the target: the phrase of the instruction that names it copied
      (``Role, the red cube``: one of ``names``), then either ``: <line>`` directly, or a resolution:
      ``, by <measure>, <min|max>:``, the candidates ``<line> <measure> <value>`` (each value the
      line's own x, y, height, or ``|dx| + |dy|`` to the anchor line of ``distance to <line>``),
      then ``<min|max> <best>``, and ``Role: <line>`` of the candidate with the best value.

    What the copied phrase says must hold of the line it names: "the red cube" quotes a red cube's
    line; "the left star" resolves by ``y, min`` among every star; "the cube nearest to the red
    star" measures the distance to a red star's line; a phrase read whole that fits several lines
    ("the cube" among two) quotes none. A phrase that fits no line the role may take leaves it only
    refusals (``refusal_options``), as does an instruction that names no object. The source is
    graspable (not a container), the target never the source, nor named by the source's phrase, nor
    a point another object stands on (``point_taken``). ``values``: (x, y, height) of each line,
    ``kinds`` its (shape, colour).
    """

    lines: tuple[tuple[str, ...], ...]
    point: tuple[str, ...] | None
    values: tuple[tuple[int, int, int], ...]
    names: tuple[Name, ...] = (Name(()),)  # the phrases a role may copy; (Name(()),): none
    kinds: tuple[tuple[str, str], ...] = ()
    point_at: tuple[int, int] | None = None  # the named point's (x, y)
    off_table: bool = False  # the instruction names a point off the table
    free_unsupported: bool = False  # the model may refuse as unsupported where it could quote a target
    placements: int = 0  # how many places the instruction names (``language.placements``)
    yaws: tuple[int, ...] = ()  # each line's yaw bin
    schema: PlanSchema = PICK_AND_PLACE  # the plan's roles, points and value lines
    named_points: tuple[tuple[str, ...], ...] = ()  # the point lines of the points the instruction names

    @property
    def extras(self) -> tuple[str, ...]:
        """The schema's roles besides the source and the target, in its order."""
        return tuple(role for role in self.schema.roles if role not in ("source", "target"))

    @property
    def value_stage(self) -> int:
        """The stage of the value lines: after the tallest, source, target, further roles and points."""
        return 3 + len(self.extras) + self.schema.point_count

    @property
    def places_allowed(self) -> int:
        """How many places the instruction may name: the target, and each point the plan visits."""
        return 1 + self.schema.point_count


_LINE_VALUES = re.compile(r"<\|(\d+)-(\d+)\|><\|local-(\d+)-(\d+)\|>\s*(\d+)$")
_LINE_YAW = re.compile(r"<\|yaw-(\d+)\|>")
_LINE_KIND = re.compile(r"^<\|([a-z ]+)\|><\|([a-z]+)\|>")


def read_phrase(phrase: str, kinds: Sequence[tuple[str, str]], roles: frozenset[str] = BOTH_ROLES) -> Name:
    """``phrase`` (of the instruction) as a ``Name`` over lines of ``kinds`` ((shape, colour) each)
    that may fill ``roles``."""
    description = describe(phrase)

    def matching(said: Description | None) -> frozenset[int] | None:
        if said is None or not (said.color or said.shape or said.graspable or said.area):
            return None
        return frozenset(k for k, (shape, color) in enumerate(kinds) if said.fits(shape, color))

    relation = RELATIONS[description.relation] if description.relation else None
    anchors = matching(description.anchor) if description.relation == "nearest" else None
    whole = description.read_whole and description.relation is None
    return Name(symbols(f", {copied_name(phrase)}"), matching(description), relation, anchors, whole, roles)


def line_values(line: str) -> tuple[tuple[int, int, int], tuple[str, str]]:
    """A compact scene line's (x, y, height) and (shape, colour); ``ValueError`` for another text."""
    match, kind = _LINE_VALUES.search(line), _LINE_KIND.search(line)
    if match is None or kind is None:
        raise ValueError(f"not a compact scene line: {line!r}")
    r, c, i, j, height = (int(v) for v in match.groups())
    return (4 * r + i, 4 * c + j, height), (kind[1], kind[2])


def grounded_pieces(
    lines: Sequence[str],
    point: str | None = None,
    steps: int = STEP_COUNT,
    instruction: str = "",
    free_unsupported: bool = False,
    schema: PlanSchema = PICK_AND_PLACE,
) -> list[Any]:
    """The pieces of an answer grounded in one scene (see ``AnswerGrammar.grounded``)."""
    if not lines:
        raise ValueError("a grounded grammar needs the scene's lines")
    values, kinds = zip(*(line_values(line) for line in lines), strict=True)
    # No instruction: any line (a grammar for no request); an instruction that names no object: none,
    # so that only a refusal remains.
    names = tuple(read_phrase(phrase, kinds, roles) for phrase, roles in phrase_roles(instruction).items())
    names = names if names or instruction.strip() else (Name(()),)
    named = named_point(instruction)
    found = _LINE_VALUES.search(point) if point else None  # the point line's cells, as an object's
    point_at = None
    if found is not None:
        r, c, i, j, _ = (int(v) for v in found.groups())
        point_at = (4 * r + i, 4 * c + j)
    yaws = tuple(int(found[1]) if (found := _LINE_YAW.search(line)) else 0 for line in lines)
    visits = schema.point_count
    header = Header(
        tuple(symbols(line) for line in lines),
        symbols(point) if point and not visits else None,  # a kind that visits points has an object target
        tuple(values),
        names,
        tuple(kinds),
        point_at if not visits else None,
        named is not None and off_table(named),
        free_unsupported,
        placements(instruction),
        yaws,
        schema,
        tuple(symbols(point_line(*p)) for p in named_points(instruction)[:visits] if not off_table(p)),
    )
    free = answer_pieces(steps, grounded=True, schema=schema)
    return [*free[:1], header, Reasoning(calculates=True), *free[2:]]  # the header ends with its "\n"


REFUSED = ("refuse",)  # a header line's context after it when it ends the answer with a refusal


class HeaderContext(NamedTuple):
    """Where the header is: ``stage`` 0 expects the Tallest line, 1 the source, 2 the target, then
    one stage for each further role of the schema and each point it visits (``Header.extras``),
    and then the value lines (``Header.value_stage``). ``block``: None, or a resolution under way:
    (measure, direction, anchor line or -1, candidates listed, done, pool, exhaustive), the
    candidates drawn from the pool, all of them when exhaustive (the phrase said which), else two
    or more. ``name``: the phrase the block resolves,
    then the source's. ``source``, ``target``, ``tallest``: the lines chosen (-1: none yet, or the
    target is the point). ``extra``: the further roles' lines chosen."""

    stage: int
    source: int = -1
    block: Any = None
    name: int = -1
    tallest: int = -1
    target: int = -1
    extra: tuple[int, ...] = ()


HEADER_START = HeaderContext(0)
_ROLES = {1: "Source", 2: "Target"}


def role_names(header: Header, stage: int, source: int, used: int) -> list[tuple[int, Name, frozenset[int]]]:
    """(index, name, lines it may name) of each phrase the role may copy: the lines the role may take
    (the source a graspable one, the target any but the source) that the phrase fits. A phrase
    that fits none of them is left out, as is one whose preposition says it is not the role's
    (``Name.may_name``: "into the box" is no source, "next to the box" no target), and the source's
    phrase from the target's where another phrase or the instruction's point remains (a move's
    target is then the point alone). An instruction that names two places or more has no target:
    that is two requests in one. When none is left, the role has no line to quote: only a refusal
    remains (``refusal_options``)."""
    if stage == 2 and header.placements > header.places_allowed:
        return []
    count = len(header.lines)
    eligible = frozenset(k for k in range(count) if k != source)
    if stage == 1:
        graspable = frozenset(k for k in eligible if header.kinds and header.kinds[k][0] not in UNGRASPABLE)
        eligible = graspable or eligible
    found = []
    for n, name in enumerate(header.names):
        if not name.may_name(stage):
            continue
        pool = eligible if name.fits is None else eligible & name.fits
        if pool and not (name.whole and len(pool) > 1):  # "the cube" among two cubes names neither
            found.append((n, name, pool))
    if stage == 2:
        return [item for item in found if item[0] != used]  # another phrase names the target, or the point does
    return found


def refusal_options(
    header: Header, stage: int, source: int, used: int, planning: bool = False
) -> list[tuple[tuple[str, ...], Any]]:
    """The refusals the role's line may be instead (each ending the answer: ``REFUSED``), those the
    scene and the instruction allow:

    * ``Request: unsupported``: where the role has no line to quote (``planning`` False), and with
      ``Header.free_unsupported`` at the target too, where the model judges what the request asks of
      the source it named (off by default: the demo's models refused possible requests so far more
      often than they caught unsupported ones; docs/benchmarks.md);
    * ``<Role>, <phrase>: absent``: the phrase fits no line the role may take (of the phrases the
      role may copy, ``Name.may_name``; none at the target of an instruction that names two places);
    * ``Source, <phrase>: not-graspable``: it fits containers only;
    * ``<Role>, <phrase>: ambiguous``: it says no relation and fits two or more of them, which the
      refusal lists as its candidates, in the prompt's order (tallest first, as ``planner.refuse``);
    * ``Target: off-table``: the instruction names a point off the table (and then not
      ``Request: unsupported`` at the target);
    * ``Target: <point line>: unreachable``: another object stands at the named point."""
    role = _ROLES[stage]
    free = stage == 2 and header.free_unsupported
    # A move to a point off the table is a request a kind does, to a point it cannot reach: it is
    # off-table, not unsupported.
    sequence = stage == 2 and header.placements > header.places_allowed  # two requests in one
    specific = stage == 2 and header.off_table and not sequence
    unsupported = (free or not planning) and not specific
    options = [_refusal(header, "Request: unsupported", "unsupported")] if unsupported else []
    if stage == 2 and header.off_table:
        options.append(_refusal(header, "Target: off-table", "off-table"))
    if stage == 2 and header.point is not None and point_taken(header, source):
        options.append(_refusal(header, f"Target: {''.join(header.point)}: unreachable", "unreachable"))
    for n, name in enumerate(header.names):
        if name.fits is None or (stage == 2 and n == used) or not name.may_name(stage) or sequence:
            continue
        head = f"{role}{''.join(name.symbols)}"
        fits = name.fits - {source}
        if not fits:
            options.append(_refusal(header, f"{head}: absent", "absent"))
            continue
        if stage == 1:
            fits = frozenset(k for k in fits if header.kinds[k][0] not in UNGRASPABLE)
            if not fits:
                options.append(_refusal(header, f"{head}: not-graspable", "not-graspable"))
                continue
        if name.relation is None and len(fits) >= 2:
            prompt_order = sorted(fits, key=lambda k: (-header.values[k][2], k))  # tallest first, as the prompt
            options.append(_refusal(header, f"{head}: ambiguous", "ambiguous", prompt_order))
    return options


def point_taken(header: Header, source: int) -> bool:
    """Whether another object than the source stands at the instruction's named point (a move there
    would set the source on it: no plan goes there)."""
    return header.point_at is not None and standing_at(header.values, header.point_at, source) is not None


def _refusal(header: Header, line: str, reason: str, candidates: Sequence[int] = ()) -> tuple[tuple[str, ...], Any]:
    """A refusal line and the answer's end after it: ``</think>``, ``Refuse: <reason>``, and a
    ``Candidate:`` line for each candidate (``tokens.encode_answer``)."""
    tail = "".join(f"\n{CANDIDATE}{''.join(header.lines[k])}" for k in candidates)
    return symbols(f"{line}\n{THINK_CLOSE}\n\n{REFUSE}{reason}{tail}"), REFUSED


def header_options(header: Header, context: HeaderContext) -> tuple[tuple[tuple[str, ...], Any], ...]:
    """The whole lines (each ending in a newline) the header allows next, each with the context after
    it, or ``("end", source, target, values, extra)`` (target -1: the point) once the value lines are
    written."""
    stage, source, block, used, tallest = context[:5]
    count = len(header.lines)

    def line(k: int) -> str:
        return "".join(header.lines[k])

    if stage == 0:  # the tallest: the line with the greatest height
        top = max(height for _, _, height in header.values)
        return tuple(
            (symbols(f"\nTallest: {line(k)}\n"), HeaderContext(1, tallest=k))
            for k in range(count)
            if header.values[k][2] == top
        )
    if stage == header.value_stage:
        return (height_option(header, context),)
    if stage >= 3:
        return further_options(header, context)
    role = _ROLES[stage]

    def chosen(k: int, name: int) -> Any:
        if stage == 1:
            return HeaderContext(2, k, None, name, tallest)
        return HeaderContext(3, source, None, name, tallest, k)

    if stage == 1 and header.schema.tool is not None:
        return tool_options(header, context)
    if block is None:
        head = symbols(role)
        options = []
        for n, name, pool in role_names(header, stage, source, used):
            direct = [(symbols(": ") + header.lines[k] + ("\n",), chosen(k, n)) for k in sorted(pool)]
            if name.relation is None and name.fits is not None:
                options += [(head + name.symbols + rest, after) for rest, after in direct]
                continue
            resolutions = []
            if name.relation is None:  # a phrase that says nothing: any measure, two candidates or more
                measures = [(m, d, -1) for m in MEASURES if m != "distance" for d in ("min", "max")]
                measures += [("distance", d, k) for k in range(count) for d in ("min", "max")]
            elif name.relation[0] == "distance":  # from each line the anchor's words fit
                anchors = range(count) if name.anchors is None else sorted(name.anchors)
                measures = [(*name.relation, k) for k in anchors]
            else:
                measures = [(*name.relation, -1)]
            for measure, direction, anchor in measures:
                candidates = pool - {anchor}
                if len(candidates) < 2:
                    continue  # fewer than two candidates: nothing to compare
                words = measure if anchor < 0 else f"distance to {line(anchor)}"
                exhaustive = name.relation is not None
                block = (measure, direction, anchor, (), False, candidates, exhaustive)
                after = HeaderContext(stage, source, block, n, tallest)
                resolutions.append((symbols(f", by {words}, {direction}:\n"), after))
            if name.relation is None:
                resolutions = direct + resolutions
            options += [(head + name.symbols + rest, after) for rest, after in resolutions or direct]
        point_free = header.placements <= header.places_allowed and not point_taken(header, source)
        if stage == 2 and header.point is not None and point_free:
            options.append((symbols(f"Target: {''.join(header.point)}\n"), HeaderContext(3, source, None, -1, tallest)))
        return tuple(options + refusal_options(header, stage, source, used, planning=bool(options)))
    measure, direction, anchor, candidates, done, pool, exhaustive = block
    values = {k: _measure(header, measure, anchor, k) for k in candidates}
    if done:
        best = (min if direction == "min" else max)(values.values())
        return tuple((symbols(f"{role}: {line(k)}\n"), chosen(k, used)) for k in candidates if values[k] == best)
    options = [
        (
            symbols(f"{line(k)} {measure} {_measure(header, measure, anchor, k)}\n"),
            HeaderContext(
                stage, source, (measure, direction, anchor, (*candidates, k), False, pool, exhaustive), used, tallest
            ),
        )
        for k in sorted(pool)
        if k not in candidates
    ]
    if len(candidates) >= 2 and not (exhaustive and options):
        best = (min if direction == "min" else max)(values.values())
        after = HeaderContext(
            stage, source, (measure, direction, anchor, candidates, True, pool, exhaustive), used, tallest
        )
        options.append((symbols(f"{direction} {best}\n"), after))
    return tuple(options)


def tool_options(header: Header, context: HeaderContext) -> tuple[tuple[tuple[str, ...], Any], ...]:
    """The source's line where the schema's source is its tool (``PlanSchema.tool``, a wipe's
    sponge) and the instruction names none: ``Source: <line>`` of each line of the tool's shape,
    copying no phrase; without one, only ``Request: unsupported``."""
    tool = header.schema.tool
    found = [k for k in range(len(header.lines)) if header.kinds and header.kinds[k][0] == tool]
    return tuple(
        (symbols(f"Source: {''.join(header.lines[k])}\n"), HeaderContext(2, k, None, -1, context.tallest))
        for k in found
    ) or (_refusal(header, "Request: unsupported", "unsupported"),)


def further_options(header: Header, context: HeaderContext) -> tuple[tuple[tuple[str, ...], Any], ...]:
    """A further role's line (``Via: <line>``: any line the source, the target and the roles before
    it did not take; the instruction's words are not read for it), or a point's (``Point k: <point
    line>``: the k-th point the instruction names; without it only ``Request: unsupported``)."""
    stage, extra = context.stage, context.extra
    roles = header.extras
    if stage - 3 < len(roles):
        name = roles[stage - 3]
        role = name.capitalize()
        taken = {context.source, context.target, *extra}
        picks = header.schema.picks
        chosen = chosen_facts(header, context) if picks is not None else {}
        return tuple(
            (symbols(f"{role}: {''.join(header.lines[k])}\n"), context._replace(stage=stage + 1, extra=(*extra, k)))
            for k in range(len(header.lines))
            if k not in taken and (picks is None or picks(name, chosen, line_facts(header, k)))
        ) or (_refusal(header, "Request: unsupported", "unsupported"),)
    k = stage - 3 - len(roles)
    if k >= len(header.named_points):
        return (_refusal(header, "Request: unsupported", "unsupported"),)
    return ((symbols(f"Point {k + 1}: {''.join(header.named_points[k])}\n"), context._replace(stage=stage + 1)),)


def facts_of(line: str) -> Facts:
    """What a compact scene line says of its object (``line_values``, and its yaw)."""
    (x, y, height), (shape, color) = line_values(line)
    found = _LINE_YAW.search(line)
    return Facts(x, y, height, shape, int(found[1]) if found else 0, color)


def line_facts(header: Header, k: int) -> Facts:
    """What line ``k`` says of its object, as a kind's value lines read it."""
    x, y, height = header.values[k]
    shape, color = header.kinds[k] if header.kinds else (None, None)
    return Facts(x, y, height, shape, header.yaws[k] if header.yaws else 0, color)


def chosen_facts(header: Header, context: HeaderContext) -> dict[str, Facts | None]:
    """The facts of the lines the roles have quoted so far: the source, the target (None: the
    point) and the further roles chosen."""
    chosen: dict[str, Facts | None] = {"source": line_facts(header, context.source)}
    chosen["target"] = line_facts(header, context.target) if context.target >= 0 else None
    return chosen | {role: line_facts(header, k) for role, k in zip(header.extras, context.extra, strict=False)}


def height_option(header: Header, context: HeaderContext) -> tuple[tuple[str, ...], Any]:
    """The schema's value lines (the pick and place's by default, ``pick_place.pick_place_values``:
    the grasp height from the source's line, the safe height over the tallest, the release where
    the target says the source comes to rest) from the lines chosen, and ``("end", source, target,
    values, extra)``."""
    source, tallest, target = context.source, context.tallest, context.target
    chosen = chosen_facts(header, context)
    lines, values = (header.schema.values or pick_place_values)(chosen, line_facts(header, tallest))
    return symbols("\n".join(lines) + "\n"), ("end", source, target, values, context.extra)


def shortest_lines(options: Sequence[tuple[tuple[str, ...], Any]], context: HeaderContext) -> list[Any]:
    """Of ``options``, those that end the header soonest: a role line rather than a resolution, and
    in a resolution the best value as soon as it may come (else every option)."""
    block = context[2]
    if context[0] == 0 or context[0] >= 3 or (block is not None and (block[4] or len(block[3]) < 2)):
        # the Tallest line, the further lines and heights, a chosen line, a second candidate: all needed
        return list(options)
    if block is not None:
        shortest = [o for o in options if o[1] != REFUSED and o[1][2] is not None and o[1][2][4]]  # the best value
    else:
        shortest = [o for o in options if o[1] == REFUSED or o[1][2] is None]  # the role's line, or a refusal
    return shortest or list(options)


# The most symbols the header may still write once the budget is spent: the line under way, a second
# candidate, the best value, the source's line, the target's line (the longest header line each), and
# the three height lines.
_LONGEST_LINE = "<|triangular prism|><|maroon|><|24-24|><|local-3-3|> 30"
# A refusal instead ends the answer: its line, and a candidate line for each object the scene may hold.
HEADER_OVERRUN = max(
    5 * len(symbols(f"Target, {'x' * PHRASE_CHARACTERS}, by distance to {_LONGEST_LINE}, max:\n"))
    + len(symbols("\n".join(height_lines(MAX_Z, MAX_Z, "floor", MAX_Z)[0]) + "\n")),
    len(symbols(f"Target, {'x' * PHRASE_CHARACTERS}: ambiguous\n</think>\n\nRefuse: ambiguous"))
    + max(p.max_objects for p in PROFILES.values()) * len(symbols(f"\nCandidate: {_LONGEST_LINE}")),
)


def _measure(header: Header, measure: str, anchor: int, k: int) -> int:
    x, y, height = header.values[k]
    if measure == "distance":
        ax, ay, _ = header.values[anchor]
        return abs(x - ax) + abs(y - ay)
    return {"x": x, "y": y, "height": height}[measure]


def header_overrun(schema: PlanSchema = PICK_AND_PLACE) -> int:
    """``HEADER_OVERRUN`` for plans of ``schema``: its further roles' and points' lines and any
    value lines beyond the pick and place's three, each at most as long as a role's line."""
    further = len([r for r in schema.roles if r not in ("source", "target")]) + schema.point_count
    further += max(0, len(schema.heights) - 3)
    return HEADER_OVERRUN + further * len(symbols(f"Target, {'x' * PHRASE_CHARACTERS}: {_LONGEST_LINE}\n"))
