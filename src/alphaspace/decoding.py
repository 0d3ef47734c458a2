"""Decoding answers from a model: the answer grammar for constrained decoding, a logits processor for
Hugging Face ``generate``, and a fast greedy decoder for Qwen2 models on the CPU.

The grammar is the one ``tokens.encode_answer`` writes: ``<think>`` free reasoning ``</think>``, a
blank line, then seven lines ``Step k: ["<|r-c|>", "<|local-i-j|>", Z, Roll, Pitch, Yaw, Gripper]``
with Z in 0-100, rotations in 0-120 and the gripper 0 or 1. It works on *symbols*: a semantic token
(an added token of the tokenizer) is one symbol, any other token is its characters, so it fits any
tokenizer that holds the semantic vocabulary. Masks are computed lazily per grammar state and cached.

``AnswerGrammar.grounded(lines, point, instruction)`` narrows the grammar to one scene and one
instruction: the reasoning's object lines (``Tallest:``, ``Source, <phrase>:``, ``Target, <phrase>:``)
must each quote one of the scene's lines exactly as the compact prompt writes it
(``<|shape|><|color|><|r-c|><|local-i-j|> height``), each phrase is one of the instruction's noun
phrases and what it says must hold of the line (``Header``), a relative phrase's choice must follow
from the quoted values, the height lines follow from the lines chosen, and the steps use the cells
and heights the reasoning named: the source's cell for the grasp, the target's for the release. The
model still picks which phrase names the source and which the target, and which height each step
takes.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from alphaspace.planner import STEP_AT, height_lines, rest_on
from alphaspace.tasks.language import PHRASE_CHARACTERS, Description, describe, name_phrases
from alphaspace.tasks.references import MEASURES, RELATIONS
from alphaspace.tokens import COARSE_TOKENS, LOCAL_TOKENS, SEMANTIC_TOKENS, STEP_COUNT
from alphaspace.world import CONTAINER, MAX_ROTATION, MAX_Z

THINK_OPEN, THINK_CLOSE = "<think>", "</think>"
_SEMANTIC = set(SEMANTIC_TOKENS)
_COARSE, _LOCAL = set(COARSE_TOKENS), set(LOCAL_TOKENS)
_SEMANTIC_SPLIT = re.compile("(" + "|".join(re.escape(t) for t in sorted(SEMANTIC_TOKENS, key=len, reverse=True)) + ")")


def symbols(text: str) -> tuple[str, ...]:
    """``text`` as grammar symbols: each semantic token whole, every other character alone."""
    out: list[str] = []
    for part in _SEMANTIC_SPLIT.split(text):
        if part in _SEMANTIC:
            out.append(part)
        else:
            out.extend(part)
    return tuple(out)


# Pieces of the grammar: a literal run of symbols, a choice of one symbol, a bounded number, a quote of
# one of several runs, a run cited from what the answer wrote before, the reasoning, the end.
@dataclass(frozen=True)
class Literal:
    symbols: tuple[str, ...]


@dataclass(frozen=True)
class Choice:
    options: frozenset[str]


@dataclass(frozen=True)
class Number:
    high: int


@dataclass(frozen=True)
class Quote:
    """One of ``options`` (symbol runs), copied whole."""

    options: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Name:
    """A phrase of the instruction a role may copy, read against the scene's lines (``describe``).

    ``fits``: the lines it may name, for a relative phrase its candidates (None: it says no colour,
    shape or "object" this reader knows: any line); ``relation``: the (measure, direction) a relative
    phrase is resolved by (None: named directly); ``anchors``: the lines a "nearest to" phrase's
    anchor may be (None: any)."""

    symbols: tuple[str, ...]
    fits: frozenset[int] | None = None
    relation: tuple[str, str] | None = None
    anchors: frozenset[int] | None = None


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
    star" measures the distance to a red star's line. A phrase that names nothing in the scene
    leaves the choice free. The source is graspable (not a container), the target never the source,
    nor named by the source's phrase while another phrase or ``point`` (the instruction's named
    point) is left: a move's target is then the point. ``values``: (x, y, height) of each line,
    ``kinds`` its (shape, colour).
    """

    lines: tuple[tuple[str, ...], ...]
    point: tuple[str, ...] | None
    values: tuple[tuple[int, int, int], ...]
    names: tuple[Name, ...] = (Name(()),)  # the phrases a role may copy; (Name(()),): none
    kinds: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Cited:
    """A run the answer wrote before: ``cells`` (a cited cell: ``<|r-c|>", "<|local-i-j|>``; ``at``:
    the source's or the target's alone, else either) or ``values`` (a value the reasoning computed);
    ``fallback`` when there is none."""

    kind: str
    fallback: Any = None
    at: str | None = None


@dataclass(frozen=True)
class Reasoning:
    """Free reasoning up to ``</think>``. ``calculates``: a line's chain ``... = expression = value``
    must give the expression's value (:func:`evaluate`), and the values are remembered."""

    calculates: bool = False


@dataclass(frozen=True)
class End:
    pass


_CELL_SEPARATOR = symbols('", "')


def answer_pieces(steps: int = STEP_COUNT, grounded: bool = False) -> list[Any]:
    """The answer's pieces; ``grounded``: each step's cell is the one the reasoning chose for it (the
    source's for the grasp, the target's for the release: ``planner.STEP_AT``) and its Z one the
    reasoning computed."""
    coarse, local = Choice(frozenset(COARSE_TOKENS)), Choice(frozenset(LOCAL_TOKENS))
    pieces: list[Any] = [Literal((THINK_OPEN,)), Reasoning(), Literal(symbols("\n\n"))]  # Reasoning ends at </think>
    for k in range(1, steps + 1):
        pieces.append(Literal(symbols(f'Step {k}: ["')))
        at = STEP_AT[k - 1] if steps == len(STEP_AT) else None
        pieces += [Cited("cells", at=at)] if grounded else [coarse, Literal(_CELL_SEPARATOR), local]
        pieces.append(Literal(symbols('", ')))
        for position, high in enumerate((MAX_Z, MAX_ROTATION, MAX_ROTATION, MAX_ROTATION)):
            number = Number(high)
            pieces += [Cited("values", number) if grounded and position == 0 else number, Literal(symbols(", "))]
        pieces += [Number(1), Literal(symbols("]\n" if k < steps else "]"))]
    pieces.append(End())
    return pieces


_LINE_VALUES = re.compile(r"<\|(\d+)-(\d+)\|><\|local-(\d+)-(\d+)\|>\s*(\d+)$")
_LINE_KIND = re.compile(r"^<\|([a-z ]+)\|><\|([a-z]+)\|>")


def read_phrase(phrase: str, kinds: Sequence[tuple[str, str]]) -> Name:
    """``phrase`` (of the instruction) as a ``Name`` over lines of ``kinds`` ((shape, colour) each)."""
    description = describe(phrase)

    def matching(said: Description | None) -> frozenset[int] | None:
        if said is None or not (said.color or said.shape or said.graspable):
            return None
        return frozenset(k for k, (shape, color) in enumerate(kinds) if said.fits(shape, color))

    relation = RELATIONS[description.relation] if description.relation else None
    anchors = matching(description.anchor) if description.relation == "nearest" else None
    return Name(symbols(f", {phrase}"), matching(description), relation, anchors)


def grounded_pieces(
    lines: Sequence[str], point: str | None = None, steps: int = STEP_COUNT, instruction: str = ""
) -> list[Any]:
    """The pieces of an answer grounded in one scene (see ``AnswerGrammar.grounded``)."""
    if not lines:
        raise ValueError("a grounded grammar needs the scene's lines")
    values, kinds = [], []
    for line in lines:
        match, kind = _LINE_VALUES.search(line), _LINE_KIND.search(line)
        if match is None or kind is None:
            raise ValueError(f"not a compact scene line: {line!r}")
        r, c, i, j, height = (int(v) for v in match.groups())
        values.append((4 * r + i, 4 * c + j, height))
        kinds.append((kind[1], kind[2]))
    names = tuple(read_phrase(phrase, kinds) for phrase in name_phrases(instruction)) or (Name(()),)
    header = Header(
        tuple(symbols(line) for line in lines), symbols(point) if point else None, tuple(values), names, tuple(kinds)
    )
    free = answer_pieces(steps, grounded=True)
    return [*free[:1], header, Reasoning(calculates=True), *free[2:]]  # the header ends with its "\n"


class HeaderContext(NamedTuple):
    """Where the header is: ``stage`` 0 expects the Tallest line, 1 the source, 2 the target, 3 the
    heights. ``block``: None, or a resolution under way: (measure, direction, anchor line or -1,
    candidates listed, done, pool, exhaustive), the candidates drawn from the pool, all of them when
    exhaustive (the phrase said which), else two or more. ``name``: the phrase the block resolves,
    then the source's. ``source``, ``target``, ``tallest``: the lines chosen (-1: none yet, or the
    target is the point)."""

    stage: int
    source: int = -1
    block: Any = None
    name: int = -1
    tallest: int = -1
    target: int = -1


HEADER_START = HeaderContext(0)
_ROLES = {1: "Source", 2: "Target"}


def role_names(header: Header, stage: int, source: int, used: int) -> list[tuple[int, Name, frozenset[int]]]:
    """(index, name, lines it may name) of each phrase the role may copy: the lines the role may take
    (the source a graspable one, the target any but the source) that the phrase fits. A phrase
    that fits none of them is left out, and the source's phrase from the target's where another
    phrase or the instruction's point remains (a move's target is then the point alone); when none
    is left, every phrase, read as saying nothing."""
    count = len(header.lines)
    eligible = frozenset(k for k in range(count) if k != source)
    if stage == 1:
        graspable = frozenset(k for k in eligible if header.kinds and header.kinds[k][0] != CONTAINER)
        eligible = graspable or eligible
    found = []
    for n, name in enumerate(header.names):
        pool = eligible if name.fits is None else eligible & name.fits
        if pool:
            found.append((n, name, pool))
    if stage == 2:
        others = [item for item in found if item[0] != used]
        if others or header.point is not None:
            return others  # another phrase names the target, or the point does
    return found or [(n, Name(name.symbols), eligible) for n, name in enumerate(header.names)]


def header_options(header: Header, context: HeaderContext) -> tuple[tuple[tuple[str, ...], Any], ...]:
    """The whole lines (each ending in a newline) the header allows next, each with the context after
    it, or ``("end", source, target, heights)`` (target -1: the point) once the heights are written."""
    stage, source, block, used, tallest, _ = context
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
    if stage == 3:
        return (height_option(header, context),)
    role = _ROLES[stage]

    def chosen(k: int, name: int) -> Any:
        if stage == 1:
            return HeaderContext(2, k, None, name, tallest)
        return HeaderContext(3, source, None, name, tallest, k)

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
        if stage == 2 and header.point is not None:
            options.append((symbols(f"Target: {''.join(header.point)}\n"), HeaderContext(3, source, None, -1, tallest)))
        return tuple(options)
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


def height_option(header: Header, context: HeaderContext) -> tuple[tuple[str, ...], Any]:
    """The height lines (``planner.height_lines``) of the lines chosen, and ``("end", source, target,
    values)``: the grasp height from the source's, the safe height over the tallest, the release
    where the target says the source comes to rest (a container's floor, an object's top, the table
    at the point)."""
    source, tallest, target = context.source, context.tallest, context.target
    if target < 0:
        resting = rest_on(None)
    else:
        resting = rest_on(header.kinds[target][0] if header.kinds else None, header.values[target][2])
    lines, values = height_lines(header.values[source][2], header.values[tallest][2], *resting)
    return symbols("\n".join(lines) + "\n"), ("end", source, target, values)


def _trie_node(trie: dict[str, Any], prefix: Sequence[str]) -> dict[str, Any] | None:
    """The subtree of ``trie`` after ``prefix``; None when the trie holds no such prefix."""
    node = trie
    for symbol in prefix:
        node = node.get(symbol)
        if not isinstance(node, dict):
            return None
    return node


@dataclass(frozen=True)
class _Complete:
    """A trie leaf: the header's context after the line that ends here."""

    after: Any


def shortest_lines(options: Sequence[tuple[tuple[str, ...], Any]], context: HeaderContext) -> list[Any]:
    """Of ``options``, those that end the header soonest: a role line rather than a resolution, and
    in a resolution the best value as soon as it may come (else every option)."""
    block = context[2]
    if context[0] in (0, 3) or (block is not None and (block[4] or len(block[3]) < 2)):
        return list(options)  # the Tallest line, the heights, a chosen line, a second candidate: all needed
    if block is not None:
        shortest = [o for o in options if o[1][2] is not None and o[1][2][4]]  # the best value
    else:
        shortest = [o for o in options if o[1][2] is None]  # the role's line itself
    return shortest or list(options)


# The most symbols the header may still write once the budget is spent: the line under way, a second
# candidate, the best value, the source's line, the target's line (the longest header line each), and
# the three height lines.
_LONGEST_LINE = "<|triangular prism|><|maroon|><|24-24|><|local-3-3|> 30"
HEADER_OVERRUN = 5 * len(symbols(f"Target, {'x' * PHRASE_CHARACTERS}, by distance to {_LONGEST_LINE}, max:\n")) + len(
    symbols("\n".join(height_lines(MAX_Z, MAX_Z, "floor", MAX_Z)[0]) + "\n")
)


def _measure(header: Header, measure: str, anchor: int, k: int) -> int:
    x, y, height = header.values[k]
    if measure == "distance":
        ax, ay, _ = header.values[anchor]
        return abs(x - ax) + abs(y - ay)
    return {"x": x, "y": y, "height": height}[measure]


_EXPRESSION_TOKEN = re.compile(r"\s*(?:(\d+)|(max|min)|([a-z]+)|([-+(),]))")


def evaluate(text: str) -> int | None:
    """The value of a reasoning line's expression (whole numbers, ``+``, ``-``, ``max(...)``,
    ``min(...)``, parentheses; lower-case words such as ``top`` are labels and are skipped), or None
    when ``text`` is not one."""
    parts: list[str] = []
    position = 0
    text = text.rstrip()
    while position < len(text):
        match = _EXPRESSION_TOKEN.match(text, position)
        if match is None:
            return None
        position = match.end()
        if match[3] is None:
            parts.append(match[0].strip())
    if not any(part.isdigit() for part in parts):
        return None
    at = 0

    def peek() -> str:
        return parts[at] if at < len(parts) else ""

    def term() -> int | None:
        nonlocal at
        part = peek()
        at += 1
        if part.isdigit():
            return int(part)
        if part in ("max", "min") and peek() == "(":
            at += 1
            values = [expression()]
            while peek() == ",":
                at += 1
                values.append(expression())
            if peek() != ")" or None in values:
                return None
            at += 1
            return (max if part == "max" else min)(values)  # type: ignore[type-var]
        if part == "(":
            value = expression()
            if peek() != ")":
                return None
            at += 1
            return value
        if part == "-":
            value = term()
            return None if value is None else -value
        return None

    def expression() -> int | None:
        nonlocal at
        value = term()
        while value is not None and peek() in ("+", "-"):
            sign = 1 if peek() == "+" else -1
            at += 1
            right = term()
            value = None if right is None else value + sign * right
        return value

    try:
        value = expression()
    except RecursionError:
        return None
    return value if at == len(parts) else None


@functools.lru_cache(maxsize=4096)  # asked for every token of every answer; the lines repeat
def pending_value(line: str) -> str | None:
    """What the reasoning line ``line`` must go on with: the rest of its value once it reads
    ``... = expression = `` (``""``: the value is complete, so no further digit), else None."""
    last = line.rfind("=")
    previous = line.rfind("=", 0, last) if last > 0 else -1
    if previous < 0:
        return None
    value = evaluate(line[previous + 1 : last])
    if value is None:
        return None
    wanted, written = f" {value}", line[last + 1 :]
    return wanted[len(written) :] if wanted.startswith(written) else None


def _line_value(line: str) -> int | None:
    """The value a finished reasoning line computed (``... = expression = value``), else None."""
    if pending_value(line) != "":
        return None
    return int(line[line.rfind("=") + 1 :])


def _cell_run(option: tuple[str, ...]) -> tuple[str, ...]:
    """A quoted line's cell as a step writes it: ``<|r-c|>", "<|local-i-j|>``."""
    coarse = next(s for s in option if s in _COARSE)
    local = next(s for s in option if s in _LOCAL)
    return (coarse, *_CELL_SEPARATOR, local)


# A state is (piece index, progress, memory). Progress: the symbols matched of a Literal, the digits so
# far of a Number, the symbols so far of a Quote or Cited run, (context, the current line's symbols)
# in a Header, the tokens spent in the Reasoning (with the current line, when it calculates), 0
# otherwise. Memory: (the cells the header cited, the values the reasoning computed); it stays empty
# in a grammar that is not grounded.
Memory = tuple[tuple[tuple[str, ...], ...], tuple[int, ...]]
State = tuple[int, Any, Memory]
NO_MEMORY: Memory = ((), ())


class AnswerGrammar:
    """The answer grammar over one tokenizer's vocabulary.

    ``prefill`` is text the prompt already ends with (a chat template that opens ``<think>`` itself);
    ``reasoning_budget`` caps the reasoning's tokens, after which only ``</think>`` is allowed, so the
    steps always fit in the generation budget.
    """

    def __init__(self, tokenizer: Any, prefill: str = "", reasoning_budget: int = 384, steps: int = STEP_COUNT) -> None:
        self.pieces = answer_pieces(steps)
        self.steps = steps
        self.prefill = prefill
        self.reasoning_budget = reasoning_budget
        self.eos_ids = _eos_ids(tokenizer)
        special = set(tokenizer.all_special_ids)
        size = len(tokenizer)
        self.token_symbols: list[tuple[str, ...] | None] = []
        for token_id in range(size):
            if token_id in special:
                self.token_symbols.append(None)
                continue
            text = tokenizer.decode([token_id], skip_special_tokens=False, clean_up_tokenization_spaces=False)
            self.token_symbols.append(symbols(text) if text else None)
        self.vocab_size = size
        self.by_first: dict[str, list[int]] = {}
        reasoning_ids = []
        self.close_ids = []
        for token_id, syms in enumerate(self.token_symbols):
            if not syms:
                continue
            self.by_first.setdefault(syms[0], []).append(token_id)
            # The reasoning is free text with semantic tokens; a '<' outside one could spell a tag.
            if syms == (THINK_CLOSE,):
                self.close_ids.append(token_id)
            elif not any(s in (THINK_OPEN, THINK_CLOSE, "<") for s in syms):
                reasoning_ids.append(token_id)
        self.reasoning_ids = sorted(reasoning_ids + self.close_ids)
        # Whether every token that holds a digit holds none of the steps' punctuation (see _key).
        punctuation = {s for piece in self.pieces[3:] if isinstance(piece, Literal) for s in piece.symbols}
        punctuation -= {str(d) for d in range(10)}
        self.digits_alone = not any(
            any(s.isdigit() for s in syms) and any(s in punctuation for s in syms)
            for syms in self.token_symbols
            if syms
        )
        # Masks, next states and mask tensors: this grammar's, and (``shared``) those of the pieces from
        # ``shared_from`` on, which every grounded copy has alike.
        self._local: tuple[dict, dict, dict] = ({}, {}, {})
        self._shared = self._local
        self.shared_from = len(self.pieces)
        self._grounded_shared: tuple[dict, dict, dict] = ({}, {}, {})
        self._values: dict[str, list[int]] = {}  # a calculating reasoning's masks, by the value's rest
        self._resolved: dict[tuple[Any, Memory], Any] = {}
        self._symbol_steps: dict[tuple[State, str], State | None] = {}
        self._header_tries: dict[tuple[HeaderContext, bool], dict[str, Any]] = {}
        self.start = self._start()

    def _start(self) -> State:
        start: State | None = (0, 0, NO_MEMORY)
        for symbol in symbols(self.prefill):
            start = self._advance_symbol(start, symbol) if start is not None else None
        if start is None:
            raise ValueError(f"the generation prompt's prefill {self.prefill!r} does not start an answer")
        return start

    def grounded(self, lines: Sequence[str], point: str | None = None, instruction: str = "") -> AnswerGrammar:
        """This grammar narrowed to one scene; ``lines`` are its objects' compact lines
        (``tokens.compact_line``), ``point`` the line of the point a task names (``tokens.point_line``),
        ``instruction`` the task's text (its "the ..." phrases are the names the reasoning may copy).

        * ``Tallest:``, ``Source:`` and ``Target:`` each quote one of the lines whole (the target may
          also be the point), each role first copying a noun phrase of the instruction that fits the
          line it quotes; a relative phrase's resolution lists its candidates with their own values
          and the role's line is the candidate with the best value; the height lines follow
          (``Header``);
        * in any further line's sum (``... = 7 + 25 + 3 = ``) the value is the sum of what the model
          wrote before it;
        * each step's cell is the source's (grasp) or the target's (release), as ``planner.STEP_AT``
          places it, and its Z a value the reasoning computed.

        The model still chooses which phrase names each role and which value each step's Z takes.
        The copy shares the tokenizer tables, and the masks past the quotes, with every other copy.
        """
        copy = object.__new__(AnswerGrammar)
        copy.__dict__.update(self.__dict__)
        copy.pieces = grounded_pieces(lines, point, self.steps, instruction)
        copy._local = ({}, {}, {})
        copy._symbol_steps, copy._resolved = {}, {}  # keyed by states with this answer's memory
        copy._header_tries = {}
        copy._shared = self._grounded_shared
        copy.shared_from = next(i for i, piece in enumerate(copy.pieces) if isinstance(piece, Reasoning))
        copy.start = copy._start()
        return copy

    def _key(self, state: State) -> tuple[tuple[dict, dict, dict], Any, str]:
        """The caches for ``state``, its key in them, and what the key is:

        * ``stripped``: past the quotes, where no piece near ``state`` reads the memory, (piece,
          progress), in the caches every grounded copy shares;
        * ``content``: a cited run, by what it may be and the two pieces after it (the seven steps
          cite the same runs), in this copy's caches, for the mask only. Where no token holds a digit
          and the steps' punctuation together (``digits_alone``: ours; Qwen2's tokenizer splits
          digits too), no token reaches past those pieces, whose ends are followed by a number;
        * ``state``: the whole state, in this copy's caches.
        """
        index = state[0]
        piece = self.pieces[index]
        if isinstance(piece, Cited) and self.digits_alone:
            resolved = self._resolve(piece, state[2])
            return self._local, (resolved, state[1], *self.pieces[index + 1 : index + 3]), "content"
        if index < self.shared_from or any(isinstance(p, Cited) for p in self.pieces[index : index + 2]):
            return self._local, state, "state"
        return self._shared, (index, state[1]), "stripped"

    # -- symbol level
    def _following(self, index: int, memory: Memory) -> State:
        """The start of the piece after ``index``."""
        after = self.pieces[index + 1]
        if isinstance(after, Header):
            return (index + 1, (HEADER_START, (), 0), memory)
        return (index + 1, (0, "") if isinstance(after, Reasoning) and after.calculates else 0, memory)

    def _resolve(self, piece: Any, memory: Memory) -> Any:
        """A Cited piece as the Quote (or fallback) it stands for under ``memory``; other pieces as they are."""
        if not isinstance(piece, Cited):
            return piece
        key = (piece, memory)
        resolved = self._resolved.get(key)
        if resolved is None:
            if piece.kind == "cells":
                cells = memory[0]
                if piece.at is not None and len(cells) == 2:  # (the source's, the target's)
                    cells = cells[:1] if piece.at == "source" else cells[1:]
                options = tuple(dict.fromkeys(cells))
            else:
                options = tuple(tuple(str(v)) for v in dict.fromkeys(memory[1]) if 0 <= v <= MAX_Z)
            resolved = Quote(options) if options or piece.fallback is None else piece.fallback
            self._resolved[key] = resolved
        return resolved

    @staticmethod
    def _quote_options(piece: Quote, prefix: tuple[str, ...]) -> list[int]:
        """Indices of ``piece``'s options that start with ``prefix``."""
        return [k for k, option in enumerate(piece.options) if option[: len(prefix)] == prefix]

    def _header_next(
        self, piece: Header, context: HeaderContext, prefix: tuple[str, ...], spent: int
    ) -> dict[str, Any]:
        """For each symbol that may follow ``prefix`` in the header's current line: the context after
        the line when the symbol completes it, else None. Once ``spent`` reaches the reasoning budget,
        only the lines that end the header soonest (``shortest_lines``)."""
        node = self._header_trie(piece, context, spent >= self.reasoning_budget)
        found = _trie_node(node, prefix)
        if found is None:  # the budget ran out during this line: it goes on as it began
            found = _trie_node(self._header_trie(piece, context, False), prefix)
        assert found is not None
        node = found
        return {symbol: child.after if isinstance(child, _Complete) else None for symbol, child in node.items()}

    def _header_trie(self, piece: Header, context: HeaderContext, over: bool) -> dict[str, Any]:
        """The context's lines as a trie (symbol -> subtree, or the context after a complete line);
        ``over``: only the lines that end the header soonest."""
        trie = self._header_tries.get((context, over))
        if trie is None:
            trie = {}
            options = header_options(piece, context)
            for option, after in shortest_lines(options, context) if over else options:
                node = trie
                for symbol in option[:-1]:
                    node = node.setdefault(symbol, {})
                node[option[-1]] = _Complete(after)
            self._header_tries[(context, over)] = trie
        return trie

    def _header_end(self, index: int, piece: Header, ending: Any, memory: Memory) -> State:
        """The state after the header's height lines: the source's and target's cells cited, the
        heights computed."""
        _, source, target, values = ending
        target_line = piece.lines[target] if target >= 0 else piece.point
        assert target_line is not None
        cells = (*memory[0], _cell_run(piece.lines[source]), _cell_run(target_line))
        return self._following(index, (cells, (*memory[1], *values)))

    def _advance_symbol(self, state: State, symbol: str) -> State | None:
        index, _, memory = state
        piece = self.pieces[index]
        if isinstance(piece, (Quote, Cited, Header)):  # many candidate tokens start alike: keep each symbol's step
            key = (state, symbol)
            if key in self._symbol_steps:
                return self._symbol_steps[key]
            result = self._piece_symbol(state, self._resolve(piece, memory), symbol)
            self._symbol_steps[key] = result
            return result
        return self._piece_symbol(state, piece, symbol)

    def _piece_symbol(self, state: State, piece: Any, symbol: str) -> State | None:
        index, progress, memory = state
        if isinstance(piece, Literal):
            if piece.symbols[progress] != symbol:
                return None
            if progress + 1 < len(piece.symbols):
                return (index, progress + 1, memory)
            return self._following(index, memory)
        if isinstance(piece, Choice):
            return self._following(index, memory) if symbol in piece.options else None
        if isinstance(piece, Number):
            digits = progress or ""
            if symbol.isdigit() and len(symbol) == 1:
                grown = digits + symbol
                if digits == "0" or int(grown) > piece.high:
                    return None
                return (index, grown, memory)
            if not digits:
                return None
            return self._advance_symbol(self._following(index, memory), symbol)
        if isinstance(piece, Quote):
            prefix = progress or ()
            options = self._quote_options(piece, prefix)
            if any(len(piece.options[k]) > len(prefix) and piece.options[k][len(prefix)] == symbol for k in options):
                return (index, (*prefix, symbol), memory)
            if not any(len(piece.options[k]) == len(prefix) for k in options):
                return None
            return self._advance_symbol(self._following(index, memory), symbol)
        if isinstance(piece, Header):
            context, prefix, spent = progress
            following = self._header_next(piece, context, prefix, spent)
            if symbol not in following:
                return None
            after = following[symbol]
            if after is None:
                return (index, (context, (*prefix, symbol), spent), memory)
            if after[0] == "end":
                return self._header_end(index, piece, after, memory)
            return (index, (after, (), spent), memory)
        if isinstance(piece, Reasoning):
            if symbol in (THINK_OPEN, "<"):  # as in reasoning_ids
                return None
            if not piece.calculates:
                return self._following(index, memory) if symbol == THINK_CLOSE else state
            spent, line = progress
            rest = pending_value(line)
            # </think> may cut a value short (allowed() offers it then only once the budget is spent).
            if symbol != THINK_CLOSE and rest is not None and (symbol != rest[0] if rest else symbol.isdigit()):
                return None
            if symbol in ("\n", THINK_CLOSE):
                value = _line_value(line)
                if value is not None:
                    memory = (memory[0], (*memory[1], value))
                if symbol == THINK_CLOSE:
                    return self._following(index, memory)
                return (index, (spent, ""), memory)
            return (index, (spent, line + symbol), memory)
        return None  # End takes no symbol

    def _first_symbols(self, state: State) -> list[str]:
        """The symbols a token may start with in ``state``."""
        index, progress, memory = state
        piece = self._resolve(self.pieces[index], memory)
        if isinstance(piece, Literal):
            return [piece.symbols[progress]]
        if isinstance(piece, Choice):
            return sorted(piece.options)
        if isinstance(piece, Number):
            digits = [str(d) for d in range(10)]
            return digits + self._first_symbols(self._following(index, memory)) if progress else digits
        if isinstance(piece, Quote):
            prefix = progress or ()
            firsts: set[str] = set()
            for k in self._quote_options(piece, prefix):
                option = piece.options[k]
                if len(option) > len(prefix):
                    firsts.add(option[len(prefix)])
                else:
                    firsts.update(self._first_symbols(self._following(index, memory)))
            return sorted(firsts)
        if isinstance(piece, Header):
            return sorted(self._header_next(piece, *progress))
        return []

    # -- token level
    def advance(self, state: State, token_id: int) -> State:
        """The state after ``token_id`` (which must be allowed in ``state``)."""
        piece = self.pieces[state[0]]
        if isinstance(piece, Header):
            # The header's tokens count toward the reasoning budget, so the steps always fit.
            result = self._advance_token(state, token_id)
            if result is None:
                raise ValueError(f"token {token_id} is not allowed in grammar state {state}")
            spent = state[1][2] + 1
            if result[0] == state[0]:
                return (result[0], (*result[1][:2], spent), result[2])
            if isinstance(self.pieces[result[0]], Reasoning):
                return (result[0], (result[1][0] + spent, result[1][1]), result[2])
            return result
        if isinstance(piece, Reasoning):
            if not piece.calculates:
                return (
                    self._following(state[0], state[2])
                    if token_id in self.close_ids
                    else (state[0], state[1] + 1, state[2])
                )
            result = self._advance_token(state, token_id)
            if result is None:
                raise ValueError(f"token {token_id} is not allowed in grammar state {state}")
            if result[0] == state[0]:
                result = (result[0], (result[1][0] + 1, result[1][1]), result[2])
            return result
        caches, key, kind = self._key(state)
        following = caches[1]
        if kind == "content":
            key = state
        cached = following.get((key, token_id))
        if cached is not None:
            return (*cached, state[2]) if kind == "stripped" else cached
        if token_id in self.eos_ids and self.is_final(state):
            return state
        result = self._advance_token(state, token_id)
        if result is None:
            raise ValueError(f"token {token_id} is not allowed in grammar state {state}")
        following[(key, token_id)] = result[:2] if kind == "stripped" else result
        return result

    def _advance_token(self, state: State, token_id: int) -> State | None:
        syms = self.token_symbols[token_id] if token_id < self.vocab_size else None
        if not syms:
            return None
        current: State | None = state
        for symbol in syms:
            if current is None or isinstance(self.pieces[current[0]], End):
                return None
            current = self._advance_symbol(current, symbol)
        return current

    def allowed_index(self, state: State) -> Any:
        """``allowed(state)`` as a cached tensor of token ids (for indexing logits)."""
        import torch

        allowed = self.allowed(state)
        cache = self._key(state)[0][2]
        key = id(allowed)
        index = cache.get(key)
        if index is None or len(index) != len(allowed):
            index = cache[key] = torch.tensor(allowed, dtype=torch.long)
        return index

    def is_final(self, state: State) -> bool:
        return isinstance(self.pieces[state[0]], End)

    def allowed(self, state: State) -> list[int]:
        """Token ids allowed in ``state``, in increasing order."""
        piece = self.pieces[state[0]]
        if isinstance(piece, Reasoning):
            if not piece.calculates:
                return self.close_ids if state[1] >= self.reasoning_budget else self.reasoning_ids
            spent, line = state[1]
            if spent >= self.reasoning_budget:
                return self.close_ids
            rest = pending_value(line)
            return self.reasoning_ids if rest is None else self._value_ids(rest)
        caches, key, kind = self._key(state)
        allowed_cache, next_cache, _ = caches
        cached = allowed_cache.get(key)
        if cached is not None:
            return cached
        next_key = state if kind == "content" else key
        if isinstance(piece, End):
            allowed = sorted(self.eos_ids)
        else:
            candidates = {t for s in self._first_symbols(state) for t in self.by_first.get(s, [])}
            allowed = []
            for token_id in sorted(candidates):
                result = self._advance_token(state, token_id)
                if result is not None:
                    allowed.append(token_id)
                    next_cache[(next_key, token_id)] = result[:2] if kind == "stripped" else result
        allowed_cache[key] = allowed
        return allowed

    def _value_ids(self, rest: str) -> list[int]:
        """Reasoning tokens that go on with a value's remaining characters ``rest`` (``""``: any
        token that does not start with a digit)."""
        cached = self._values.get(rest)
        if cached is not None:
            return cached
        allowed = []
        for token_id in self.reasoning_ids:
            text = "".join(self.token_symbols[token_id] or ())
            if not rest:
                ok = not text[:1].isdigit()
            else:
                ok = rest.startswith(text) or (text.startswith(rest) and not text[len(rest) : len(rest) + 1].isdigit())
            if ok:
                allowed.append(token_id)
        self._values[rest] = allowed
        return allowed


def _eos_ids(tokenizer: Any) -> set[int]:
    ids = set()
    if tokenizer.eos_token_id is not None:
        ids.add(int(tokenizer.eos_token_id))
    return ids


class GrammarLogitsProcessor:
    """A ``transformers`` logits processor that masks every token the answer grammar forbids.

    It follows each row from ``prompt_length`` on, so it works with ``generate`` for any model and
    any search (greedy, sampling). ``grammar`` is one grammar for every row or one per row (grounded
    grammars, one per scene).
    """

    def __init__(self, grammar: AnswerGrammar | Sequence[AnswerGrammar], prompt_length: int) -> None:
        self.grammar = grammar
        self.prompt_length = prompt_length
        self.states: list[State] = []
        self.seen: list[int] = []

    def __call__(self, input_ids: Any, scores: Any) -> Any:
        import torch

        rows = input_ids.shape[0]
        grammars = _per_row(self.grammar, rows)
        if not self.states:
            self.states = [g.start for g in grammars]
            self.seen = [self.prompt_length] * rows
        mask = torch.full_like(scores, float("-inf"))
        for row, grammar in enumerate(grammars):
            state = self.states[row]
            for token_id in input_ids[row, self.seen[row] :].tolist():
                state = grammar.advance(state, token_id) if not grammar.is_final(state) else state
            self.states[row], self.seen[row] = state, input_ids.shape[1]
            mask[row, grammar.allowed_index(state)] = 0.0
        return scores + mask


def _per_row(grammar: Any, rows: int) -> list[Any]:
    """``grammar`` (one, one per row, or None) as a list of ``rows`` grammars."""
    if grammar is None or isinstance(grammar, AnswerGrammar):
        return [grammar] * rows
    grammars = list(grammar)
    if len(grammars) != rows:
        raise ValueError(f"{len(grammars)} grammars for {rows} rows")
    return grammars


# ---------------------------------------------------------------------------------------------
# Fast greedy decoding for Qwen2 models on the CPU


class Qwen2Decoder:
    """Greedy decoding for a Hugging Face Qwen2 model with a preallocated key/value cache.

    Same weights and same arithmetic as ``Qwen2ForCausalLM`` (tests check the logits), without the
    per-step overhead of ``generate``; with a grammar, runs of forced tokens go through the model in
    one forward pass at batch size 1.
    """

    SUPPORTED = ("qwen2",)

    def __init__(self, model: Any, lookahead: int = 8) -> None:
        import torch

        self.lookahead = lookahead  # speculated tokens per step at batch 1 (0: none)
        self.reference: list[int] = []  # example answers' tokens, a second source of drafts
        self.accepted = 0  # speculated tokens kept, over this decoder's life
        self.forwards = 0  # forward passes, over this decoder's life

        config = model.config
        if config.model_type not in self.SUPPORTED:
            raise ValueError(f"Qwen2Decoder needs a Qwen2 model, got {config.model_type!r}")
        self.heads = config.num_attention_heads
        self.kv_heads = config.num_key_value_heads
        self.head_dim = getattr(config, "head_dim", None) or config.hidden_size // self.heads
        self.eps = config.rms_norm_eps
        inner = model.model
        self.embed = inner.embed_tokens.weight.detach()
        self.layers = []
        for layer in inner.layers:
            attention = layer.self_attn
            projections = (attention.q_proj, attention.k_proj, attention.v_proj)
            weight = torch.cat([p.weight for p in projections]).detach()
            bias = torch.cat([p.bias if p.bias is not None else torch.zeros(p.out_features) for p in projections])
            mlp = layer.mlp
            self.layers.append(
                (
                    layer.input_layernorm.weight.detach(),
                    weight,
                    bias.detach(),
                    attention.o_proj.weight.detach(),
                    layer.post_attention_layernorm.weight.detach(),
                    torch.cat([mlp.gate_proj.weight, mlp.up_proj.weight]).detach(),
                    mlp.down_proj.weight.detach(),
                )
            )
        self.norm = inner.norm.weight.detach()
        self.head = model.lm_head.weight.detach()
        parameters = getattr(config, "rope_parameters", None) or {}
        theta = parameters.get("rope_theta", getattr(config, "rope_theta", 10000.0))
        if parameters.get("rope_type", "default") != "default":
            raise ValueError(f"Qwen2Decoder supports the default rotary embedding, got {parameters.get('rope_type')!r}")
        self.inverse_frequency = 1.0 / (
            theta ** (torch.arange(0, self.head_dim, 2, dtype=torch.float32) / self.head_dim)
        )
        self.max_positions = 0
        self.cos = self.sin = torch.empty(0)

    def _rotary(self, length: int) -> None:
        import torch

        if length <= self.max_positions:
            return
        positions = torch.arange(length, dtype=torch.float32)
        frequencies = torch.outer(positions, self.inverse_frequency)
        angles = torch.cat([frequencies, frequencies], dim=-1)
        self.cos, self.sin = angles.cos().to(self.embed.dtype), angles.sin().to(self.embed.dtype)
        self.max_positions = length

    def _forward(
        self, ids: Any, positions: Any, column: int, key_valid: Any, caches: list[Any], every: bool = False
    ) -> Any:
        """Logits of the last column (``every``: of all columns) for ``ids`` (B, T) written at cache
        columns ``column``..``column+T``."""
        import torch
        import torch.nn.functional as F

        batch, width = ids.shape
        self.forwards += 1
        x = F.embedding(ids, self.embed)
        cos = self.cos[positions].unsqueeze(1)
        sin = self.sin[positions].unsqueeze(1)
        q_size, rotated = self.heads * self.head_dim, self.heads + self.kv_heads
        end = column + width
        if width == 1 and key_valid is None:
            mask = None
        else:
            causal = torch.ones(width, end, dtype=torch.bool).tril(column)
            mask = causal.unsqueeze(0).unsqueeze(0)
            if key_valid is not None:
                # A padding column attends to itself, so that no row is fully masked (NaN).
                itself = torch.zeros(width, end, dtype=torch.bool)
                itself[:, column:end] = torch.eye(width, dtype=torch.bool)
                mask = (mask & key_valid[:, None, None, :end]) | itself
        for (norm_in, qkv_weight, qkv_bias, out_weight, norm_post, gate_up, down), (keys, values) in zip(
            self.layers, caches, strict=True
        ):
            hidden = F.rms_norm(x, (x.shape[-1],), norm_in, self.eps)
            # q, k and v side by side are heads + 2 kv_heads heads; one rotary call turns q and k together.
            qkv = F.linear(hidden, qkv_weight, qkv_bias).view(batch, width, rotated + self.kv_heads, self.head_dim)
            qkv = qkv.transpose(1, 2)
            qk = _rope(qkv[:, :rotated], cos, sin)
            q, k = qk[:, : self.heads], qk[:, self.heads :]
            keys[:, :, column:end] = k
            values[:, :, column:end] = qkv[:, rotated:]
            attended = F.scaled_dot_product_attention(
                q, keys[:, :, :end], values[:, :, :end], attn_mask=mask, enable_gqa=self.kv_heads != self.heads
            )
            x = x + F.linear(attended.transpose(1, 2).reshape(batch, width, q_size), out_weight)
            hidden = F.rms_norm(x, (x.shape[-1],), norm_post, self.eps)
            gate, up = F.linear(hidden, gate_up).chunk(2, dim=-1)
            x = x + F.linear(F.silu(gate) * up, down)
        last = x if every else x[:, -1]
        return F.linear(F.rms_norm(last, (last.shape[-1],), self.norm, self.eps), self.head)

    def generate(
        self,
        prompts: Sequence[Sequence[int]],
        max_new_tokens: int,
        eos_ids: set[int],
        pad_id: int,
        grammar: AnswerGrammar | Sequence[AnswerGrammar] | None = None,
    ) -> list[list[int]]:
        """Greedy continuations of ``prompts`` (token ids, left-padded together), at most
        ``max_new_tokens`` each, ending at an end token (not included). ``grammar``: one for every
        prompt, one per prompt, or None (unconstrained)."""
        import torch

        grammars = _per_row(grammar, len(prompts))
        if len(prompts) == 1 and self.lookahead:
            return [self._generate_one(list(prompts[0]), max_new_tokens, eos_ids, grammars[0])]
        batch = len(prompts)
        longest = max(len(p) for p in prompts)
        total = longest + max_new_tokens + 1
        self._rotary(total)
        pads = [longest - len(p) for p in prompts]
        ids = torch.tensor([[pad_id] * pad + list(p) for pad, p in zip(pads, prompts, strict=True)], dtype=torch.long)
        key_valid = None
        if any(pads):
            key_valid = torch.ones(batch, total, dtype=torch.bool)
            for row, pad in enumerate(pads):
                key_valid[row, :pad] = False
        offsets = torch.tensor(pads, dtype=torch.long).unsqueeze(1)
        caches = [
            (
                torch.zeros(batch, self.kv_heads, total, self.head_dim, dtype=self.embed.dtype),
                torch.zeros(batch, self.kv_heads, total, self.head_dim, dtype=self.embed.dtype),
            )
            for _ in self.layers
        ]
        outputs: list[list[int]] = [[] for _ in range(batch)]
        done = [False] * batch
        states = [g.start for g in grammars] if grammar is not None else []
        with torch.inference_mode():
            positions = (torch.arange(longest).unsqueeze(0) - offsets).clamp(min=0)
            logits = self._forward(ids, positions, 0, key_valid, caches)
            column = longest
            while not all(done):
                chosen: list[list[int]] = []
                for row in range(batch):
                    if done[row]:
                        chosen.append([pad_id])
                        continue
                    run = self._choose(logits[row], states, row, grammars[row], batch == 1)
                    budget = max_new_tokens - len(outputs[row])
                    run = run[:budget]
                    for position, token in enumerate(run):
                        if token in eos_ids:
                            run = run[:position]
                            done[row] = True
                            break
                    outputs[row].extend(run)
                    if len(outputs[row]) >= max_new_tokens:
                        done[row] = True
                    chosen.append(run or [pad_id])
                if all(done):
                    break
                step = torch.tensor(chosen, dtype=torch.long)
                width = step.shape[1]
                positions = (torch.arange(column, column + width).unsqueeze(0) - offsets).clamp(min=0)
                logits = self._forward(step, positions, column, key_valid, caches)
                column += width
        return outputs

    def _generate_one(
        self, prompt: list[int], max_new_tokens: int, eos_ids: set[int], grammar: AnswerGrammar | None
    ) -> list[int]:
        """Batch 1 with prompt-lookup speculation: the tokens that followed the latest earlier
        occurrence of the last few tokens are proposed, checked in one forward pass, and kept while
        they equal the greedy (constrained) choice. The output is the plain greedy one; the answer
        repeats itself (cells, heights, the orientation) so most steps take several tokens."""
        import torch

        total = len(prompt) + max_new_tokens + self.lookahead + 2
        self._rotary(total)
        caches = [
            (
                torch.zeros(1, self.kv_heads, total, self.head_dim, dtype=self.embed.dtype),
                torch.zeros(1, self.kv_heads, total, self.head_dim, dtype=self.embed.dtype),
            )
            for _ in self.layers
        ]
        sequence, output = list(prompt), []
        states = [grammar.start] if grammar is not None else []
        with torch.inference_mode():
            ids = torch.tensor([sequence], dtype=torch.long)
            logits = self._forward(ids, torch.arange(len(sequence)).unsqueeze(0), 0, None, caches)[0]
            column = len(sequence)
            while len(output) < max_new_tokens:
                run = self._choose(logits, states, 0, grammar, True)
                for position, token in enumerate(run):
                    if token in eos_ids:
                        return (output + run[:position])[:max_new_tokens]
                draft = draft_lookup(sequence + run, self.lookahead, self.reference)
                feed = run + draft
                width = len(feed)
                positions = torch.arange(column, column + width).unsqueeze(0)
                every = self._forward(torch.tensor([feed], dtype=torch.long), positions, column, None, caches, True)[0]
                sequence += run
                output += run
                column += len(run)
                index = len(run) - 1
                for token in draft:
                    expected = self._greedy(every[index], states[0] if states else None, grammar)
                    if expected != token or expected in eos_ids or len(output) >= max_new_tokens:
                        break
                    if grammar is not None:
                        states[0] = grammar.advance(states[0], token)
                    sequence.append(token)
                    output.append(token)
                    column += 1
                    index += 1
                    self.accepted += 1
                logits = every[index]
        return output[:max_new_tokens]

    @staticmethod
    def _greedy(logits: Any, state: State | None, grammar: AnswerGrammar | None) -> int:
        """The greedy token within the grammar (an end token once the answer is complete)."""
        if grammar is None or state is None:
            return int(logits.argmax())
        allowed = grammar.allowed(state)
        return allowed[0] if len(allowed) == 1 else allowed[int(logits[grammar.allowed_index(state)].argmax())]

    @staticmethod
    def _choose(
        logits: Any, states: list[State], row: int, grammar: AnswerGrammar | None, fast_forward: bool
    ) -> list[int]:
        """The next token of ``row`` (greedy, within the grammar) and, at batch 1, the forced run after it."""
        if grammar is None:
            return [int(logits.argmax())]
        token = Qwen2Decoder._greedy(logits, states[row], grammar)
        run = [token]
        state = grammar.advance(states[row], token) if not grammar.is_final(states[row]) else states[row]
        if fast_forward:
            while not grammar.is_final(state):
                forced = grammar.allowed(state)
                if len(forced) != 1:
                    break
                run.append(forced[0])
                state = grammar.advance(state, forced[0])
            if grammar.is_final(state):
                run.extend(sorted(grammar.eos_ids)[:1])
        states[row] = state
        return run


def draft_lookup(sequence: list[int], length: int, reference: Sequence[int] = ()) -> list[int]:
    """The ``length`` tokens that followed the latest earlier occurrence of ``sequence``'s last 3
    (else 2, else 1) tokens in ``sequence``, or else their first occurrence in ``reference`` (example
    answers: the fixed phrases of the format); empty when there is none."""
    for size in (3, 2, 1):
        if len(sequence) <= size:
            continue
        tail = sequence[-size:]
        for start in range(len(sequence) - size - 1, -1, -1):
            if sequence[start : start + size] == tail:
                return sequence[start + size : start + size + length]
        for start in range(len(reference) - size):
            if list(reference[start : start + size]) == tail:
                return list(reference[start + size : start + size + length])
    return []


def _rope(x: Any, cos: Any, sin: Any) -> Any:
    import torch

    first, second = x.chunk(2, dim=-1)
    return x * cos + torch.cat([-second, first], dim=-1) * sin
