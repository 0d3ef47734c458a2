"""The answer grammar as a Lark grammar for llguidance (vLLM's structured outputs, any engine that
takes Lark), so that a served model decodes under the same format.

* ``answer_lark(tokenizer)``: the plain answer grammar: ``<think>`` free reasoning ``</think>``,
  a blank line, then the seven steps with in-range values, or a refusal (``Refuse: <reason>`` and
  any ``Candidate: <object line>`` lines).
* ``grounded_lark(tokenizer, lines, point, instruction)``: one request's grounded grammar, spelled
  out. It is finite up to the reasoning after the value lines: the scene, the instruction's
  phrases and every value computed from them are known when the request arrives. So the export
  walks our engine's own header from its start (``grounding.header_options``, with
  ``further_options`` and ``height_option`` past the target) and writes a rule for each context it
  reaches, whose alternatives are the whole lines the engine allows there, each followed by the
  rule of the context after it: the ``Tallest:`` line; each role's copied phrase and the line it
  quotes, or its resolution (every candidate with the phrase's own measure, the best value, a line
  that has it); the further roles' and the points' lines; the value lines (heights, yaws, their
  sums written out); every refusal with its reason and candidates. Where a header ends come the
  grammar's own step pieces, with the cells and values that header cited
  (``grammar.header_memory``, ``grammar.resolve_cited``).

  A resolution may list its candidates in any order; what may follow depends only on which were
  listed, so every order shares one context (``_canonical``), and rules with the same body are one
  rule (shared suffixes). A request of the suites exports to 4-16 rules (0.3-2 kB), at most 135
  (31 kB); the hard profile's crowded scenes with phrases that resolve over every line to about
  200 (40 kB); llguidance compiles any of them in milliseconds (docs/benchmarks.md, "The Lark
  export, exact").

What the export guarantees: llguidance takes exactly the answers our engine (``AnswerGrammar``
grounded in the same request) takes, less three kinds of answer none of our answers is:

* further reasoning with a sum or a semantic token: after the value lines the engine allows free
  reasoning in which a sum (``... = 7 + 25 + 3 = 35``) must be right, and which a step may cite
  where the plan has another step count than the schema's; no Lark grammar checks a sum, so the
  export allows further reasoning in plain text without ``=`` only, one lexeme, which is what lets
  llguidance bound its length (``further[max_tokens=N]``: the engine's whole reasoning budget, as
  the engine's own count of the header's tokens cannot be spelt in Lark);
* a resolution of a phrase that says nothing ("the gizmo": no colour, shape or "object"), which the
  engine lets resolve by any measure over any two lines or more: that takes a rule for each set of
  lines, per measure (past llguidance's limit of 65k grammar symbols on a nine-line scene); the
  export lets it quote its line directly only;
* nothing past the reasoning budget: the engine counts the header's tokens and past its budget
  allows only the lines that end the header soonest (``grounding.shortest_lines``); the export
  bounds the further reasoning alone, and leaves the header's length to the server's
  ``max_tokens``.

tests/test_lark_export.py compares the two token by token (the tokens each allows after every
prefix) on every suite's oracle answers and random walks through the other answers the engine
allows, and answer by answer on one-fault variants and the contradictions the engine refuses.

Both grammars open with ``%llguidance {"no_forcing": true}``. By default llguidance tokenizes text
the grammar forces canonically and its mask takes only that token (``\nTallest: `` as one token),
where our engine lets the model spell forced text with any tokens that write it; a model then went
on from other ids under vLLM than under our engine, and its answers parted at the first forced run
(docs/benchmarks.md, "vLLM on the CPU"). Without forcing, llguidance's mask takes every token our
engine takes, so a served model decodes greedily to our engine's answer.

llguidance reads ``<...>`` tokens as special tokens, which a Lark grammar names outside terminals:
``<think>``, ``<|cube|>``; a token whose name holds a space is named by its id (``<[971]>``), so the
grammar is built for one tokenizer.
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Sequence
from typing import Any

from alphaspace.decoding.grammar import DEFAULT_REASONING_BUDGET, Memory, header_memory, resolve_cited
from alphaspace.decoding.grounding import HEADER_START, REFUSED, Header, HeaderContext, grounded_pieces, header_options
from alphaspace.decoding.pieces import THINK_CLOSE, THINK_OPEN, Cited, End, Literal, Number, Quote, Reasoning
from alphaspace.tasks.schema import PICK_AND_PLACE, PlanSchema
from alphaspace.tokens import (
    CANDIDATE,
    COARSE_TOKENS,
    COLOR_TOKENS,
    LOCAL_TOKENS,
    REFUSE,
    SEMANTIC_TOKENS,
    SHAPE_TOKENS,
    STEP_COUNT,
)
from alphaspace.world import REFUSAL_REASONS

_NUMBERS = {
    "Z": r"/(0|[1-9][0-9]?|100)/",
    "ROTATION": r"/(0|[1-9][0-9]?|1[01][0-9]|120)/",
    "GRIPPER": r"/[01]/",
}
_TEXT = r"/[^<]+/"  # reasoning text between semantic tokens
# Let the model spell forced text with any tokens, as our engine does (module docstring).
_OPTIONS = '%llguidance {"no_forcing": true}'
_TOKEN = r"<\|[^|]+\|>|<[a-z/]+>"


def _token(token: str, tokenizer: Any) -> str:
    """A special token as Lark names it for llguidance."""
    return token if " " not in token else f"<[{_token_id(token, tokenizer)}]>"


def _token_id(token: str, tokenizer: Any) -> int:
    token_id = tokenizer.convert_tokens_to_ids(token)
    if token_id is None or token_id == tokenizer.unk_token_id:
        raise ValueError(f"the tokenizer has no token {token!r}")
    return int(token_id)


def _text(text: str, tokenizer: Any) -> str:
    """``text`` (plain characters and semantic tokens) as a sequence of Lark items."""
    items, position = [], 0
    for match in re.finditer(_TOKEN, text):
        if match.start() > position:
            items.append(json.dumps(text[position : match.start()]))
        items.append(_token(match.group(), tokenizer))
        position = match.end()
    if position < len(text):
        items.append(json.dumps(text[position:]))
    return " ".join(items) if items else '""'


def _alternatives(options: Sequence[str]) -> str:
    return " | ".join(dict.fromkeys(options))


@functools.lru_cache(maxsize=8)  # one tokenizer serves every request
def _semantic(tokenizer: Any) -> str:
    """The rule of the semantic tokens the reasoning may write (all but ``<think>`` and
    ``</think>``), as runs of token ids: llguidance compiles a few ranges in a fraction of the time
    of some 800 alternatives."""
    ids = sorted(_token_id(t, tokenizer) for t in SEMANTIC_TOKENS if t not in (THINK_OPEN, THINK_CLOSE))
    runs: list[list[int]] = []
    for token_id in ids:
        if runs and token_id == runs[-1][1] + 1:
            runs[-1][1] = token_id
        else:
            runs.append([token_id, token_id])
    return "semantic: " + " | ".join(f"<[{low}-{high}]>" if low < high else f"<[{low}]>" for low, high in runs)


def _common(tokenizer: Any) -> list[str]:
    rules = [
        f"reasoning: (TEXT | semantic)*\n{_semantic(tokenizer)}\nTEXT: {_TEXT}",
        f"coarse: {_alternatives([_token(t, tokenizer) for t in COARSE_TOKENS])}",
        f"local: {_alternatives([_token(t, tokenizer) for t in LOCAL_TOKENS])}",
    ]
    rules += [f"{name}: {pattern}" for name, pattern in _NUMBERS.items()]
    reasons = _alternatives([json.dumps(reason) for reason in REFUSAL_REASONS])
    rules.append(f"REASON: {reasons}")
    return rules


def _step(k: int, steps: int, cell: str, z: str) -> str:
    """Step ``k``'s rule, any rotation and gripper."""
    end = "]\\n" if k < steps else "]"
    rest = f'", " ROTATION ", " ROTATION ", " ROTATION ", " GRIPPER "{end}"'
    return f'"Step {k}: [\\"" {cell} "\\", " {z} {rest}'


def answer_lark(tokenizer: Any, steps: int = STEP_COUNT) -> str:
    """The plain answer grammar (``answer_pieces``) in Lark."""
    cell = 'coarse "\\", \\"" local'
    body = " ".join(_step(k, steps, cell, "Z") for k in range(1, steps + 1))
    start = f'start: {THINK_OPEN} reasoning {THINK_CLOSE} "\\n\\n" ({body} | refusal)'
    shapes = _alternatives([_token(t, tokenizer) for t in SHAPE_TOKENS])
    colors = _alternatives([_token(t, tokenizer) for t in COLOR_TOKENS])
    rules = [
        f'refusal: "{REFUSE}" REASON candidate*',
        f'candidate: "\\n{CANDIDATE}" ({shapes}) ({colors}) coarse local " " HEIGHT',
        "HEIGHT: /[1-9][0-9]?/",
    ]
    return "\n".join([_OPTIONS, start, *rules, *_common(tokenizer)]) + "\n"


# Further reasoning after the value lines: plain text, no sum, one lexeme (the module docstring says why).
_FURTHER = r"/[^<=]*/"


def grounded_lark(
    tokenizer: Any,
    lines: Sequence[str],
    point: str | None = None,
    instruction: str = "",
    steps: int = STEP_COUNT,
    schema: PlanSchema = PICK_AND_PLACE,
    free_unsupported: bool = False,
    reasoning_budget: int = DEFAULT_REASONING_BUDGET,
) -> str:
    """The grounded grammar of one request in Lark: what ``AnswerGrammar(tokenizer, steps=steps,
    free_unsupported=..., schema=schema, reasoning_budget=...).grounded(lines, point, instruction)``
    takes, spelled out (module docstring). ``lines``: the scene's compact lines
    (``tokens.scene_lines``); ``point``: the named point's line (``tokens.named_point_line``);
    ``reasoning_budget`` bounds the reasoning after the value lines, in tokens."""
    if reasoning_budget < 1:
        raise ValueError(f"reasoning_budget must be at least 1 token, got {reasoning_budget}")
    if not schema.grounds:
        raise ValueError(f"the {schema.name} plan schema cannot be grounded (``PlanSchema.grounds``)")
    export = _GroundedExport(tokenizer, grounded_pieces(lines, point, steps, instruction, free_unsupported, schema))
    header = export.header_rule(HEADER_START)
    if header is None:
        raise ValueError(f"the grounded grammar of {instruction!r} over {len(lines)} lines takes no answer")
    rules = [
        _OPTIONS,
        f"start: {THINK_OPEN} {header}",
        *(f"{name}: {body}" for body, name in export.bodies.items()),
        f"further[max_tokens={reasoning_budget}]: {_FURTHER}",
        *(f"{name}: {pattern}" for name, pattern in export.numbers.items()),
    ]
    return "\n".join(rules) + "\n"


class _GroundedExport:
    """One request's grounded grammar as Lark rules: a rule for each header context our engine
    reaches (``grounding.header_options``), its alternatives the lines the engine allows there, each
    followed by the rule after it; where the header ends, the steps with the cells and values it
    cited. Rules are named by their bodies, so that a body written twice is one rule."""

    def __init__(self, tokenizer: Any, pieces: Sequence[Any]) -> None:
        self.tokenizer = tokenizer
        self.header: Header = next(piece for piece in pieces if isinstance(piece, Header))
        reasoning = next(k for k, piece in enumerate(pieces) if isinstance(piece, Reasoning))
        self.steps = list(pieces[reasoning + 1 :])  # "\n\n", then the steps, then the end
        self.bodies: dict[str, str] = {}  # a rule's body -> its name
        self.contexts: dict[HeaderContext, str | None] = {}  # None: the engine allows nothing there
        self.numbers: dict[str, str] = {}  # a Number piece's terminal -> its pattern
        self.texts: dict[tuple[str, ...], str] = {}  # a header line's symbols -> its Lark items

    def _text(self, line: tuple[str, ...]) -> str:
        """A header line in Lark (the same candidate lines come back in many contexts)."""
        text = self.texts.get(line)
        if text is None:
            text = self.texts[line] = _text("".join(line), self.tokenizer)
        return text

    def _rule(self, body: str) -> str:
        name = self.bodies.get(body)
        if name is None:
            name = self.bodies[body] = f"r{len(self.bodies)}"
        return name

    def header_rule(self, context: HeaderContext) -> str | None:
        """The rule of the header from ``context`` on, to the end of the answer."""
        context = _canonical(context)
        if context in self.contexts:
            return self.contexts[context]
        # One line, one context after it: a line offered twice keeps its last (the engine's trie).
        following = dict(header_options(self.header, context))
        alternatives = []
        for line, after in following.items():
            if _resolves_freely(after):  # a rule for each set of lines it may list (module docstring)
                continue
            text = self._text(line)
            if after == REFUSED:  # the refusal line wrote the answer's end
                alternatives.append(text)
                continue
            rest = self.steps_rule(after) if after[0] == "end" else self.header_rule(after)
            if rest is not None:
                alternatives.append(f"{text} {rest}")
        name = self._rule(_alternatives(alternatives)) if alternatives else None
        self.contexts[context] = name
        return name

    def steps_rule(self, ending: Any) -> str | None:
        """The rest of the answer once the header ends with ``ending`` (``("end", source, target,
        values, extra)``): further reasoning, ``</think>``, and the grammar's own step pieces with
        the cells and values the header cited."""
        memory = header_memory(self.header, ending)
        items = ["further", THINK_CLOSE]
        for piece in self.steps:
            item = self._piece(piece, memory)
            if item is None:
                return None
            if item:
                items.append(item)
        return self._rule(" ".join(items))

    def _piece(self, piece: Any, memory: Memory) -> str | None:
        """A step piece in Lark ("": the end; None: a citation with nothing to cite)."""
        if isinstance(piece, Cited):
            piece = resolve_cited(piece, memory, self.header.schema)
        if isinstance(piece, Literal):
            return _text("".join(piece.symbols), self.tokenizer)
        if isinstance(piece, Quote):
            options = [_text("".join(option), self.tokenizer) for option in piece.options]
            return f"({_alternatives(options)})" if options else None
        if isinstance(piece, Number):
            name = f"NUMBER{piece.high}"
            self.numbers[name] = "/(" + "|".join(str(v) for v in range(piece.high + 1)) + ")/"
            return name
        if isinstance(piece, End):
            return ""
        raise TypeError(f"a grounded answer has no {type(piece).__name__} piece after its reasoning")


def _canonical(context: HeaderContext) -> HeaderContext:
    """``context`` with its resolution's candidates in one order: what may follow depends on which
    were listed, not in what order (``header_options``), so every order shares one rule."""
    block = context.block
    if block is None:
        return context
    measure, direction, anchor, listed, *rest = block
    return context._replace(block=(measure, direction, anchor, tuple(sorted(listed)), *rest))


def _resolves_freely(after: Any) -> bool:
    """Whether ``after`` starts a resolution that need not list every candidate: that of a phrase
    that says nothing, by any measure, over any two lines or more (``header_options``)."""
    return isinstance(after, HeaderContext) and after.block is not None and not after.block[6]
