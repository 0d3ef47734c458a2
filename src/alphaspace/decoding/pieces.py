"""The answer grammar's pieces and symbols: a literal run, a choice of one symbol, a bounded number,
a quote of one of several runs, a run cited from what the answer wrote before, the reasoning, the end;
``answer_pieces`` lays them out as ``tokens.encode_answer`` writes an answer."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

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
from alphaspace.world import DEFAULT_ORIENTATION, MAX_HEIGHT, MAX_ROTATION, MAX_Z, REFUSAL_REASONS

THINK_OPEN, THINK_CLOSE = "<think>", "</think>"
SEMANTIC = set(SEMANTIC_TOKENS)
COARSE, LOCAL = set(COARSE_TOKENS), set(LOCAL_TOKENS)
SEMANTIC_SPLIT = re.compile("(" + "|".join(re.escape(t) for t in sorted(SEMANTIC_TOKENS, key=len, reverse=True)) + ")")


def symbols(text: str) -> tuple[str, ...]:
    """``text`` as grammar symbols: each semantic token whole, every other character alone."""
    out: list[str] = []
    for part in SEMANTIC_SPLIT.split(text):
        if part in SEMANTIC:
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
class Fork:
    """The answer goes on at one of ``alternatives`` (piece indices): the one whose first symbol
    comes next (they start differently), or it ends there where one is the ``End``."""

    alternatives: tuple[int, ...]


@dataclass(frozen=True)
class End:
    pass


CELL_SEPARATOR = symbols('", "')


def step_hand(schema: PlanSchema, k: int) -> str | None:
    """Step ``k``'s roll, pitch, yaw and gripper as ``schema`` fixes them (``PlanSchema.hand``), as
    the step writes them; None where the schema turns the gripper."""
    hand = schema.hand(k)
    return None if hand is None else ", ".join(str(v) for v in hand)


def answer_pieces(steps: int = STEP_COUNT, grounded: bool = False, schema: PlanSchema = PICK_AND_PLACE) -> list[Any]:
    """The answer's pieces; ``grounded``: each step as ``schema`` lays it out (where it has ``steps``
    steps): its cell the one the reasoning chose for the role it goes to (the source's for the
    grasp, the target's for the release), its Z the height line it names, and its orientation and
    gripper the schema's own (``step_hand``), or for a step that turns, top-down at the yaw its
    value line gave (``StepSpec.yaw``)."""
    coarse, local = Choice(frozenset(COARSE_TOKENS)), Choice(frozenset(LOCAL_TOKENS))
    pieces: list[Any] = [Literal((THINK_OPEN,)), Reasoning(), Literal(symbols("\n\n"))]  # Reasoning ends at </think>
    for k in range(1, steps + 1):
        pieces.append(Literal(symbols(f'Step {k}: ["')))
        # The plan's shape (which cell, which height line) is the schema's, for as many steps as it has.
        spec = schema.steps[k - 1] if steps == schema.count else None
        at, z_at = (spec.at, spec.z) if spec is not None else (None, None)
        pieces += [Cited("cells", at=at)] if grounded else [coarse, Literal(CELL_SEPARATOR), local]
        pieces.append(Literal(symbols('", ')))
        z = Cited("values", Number(MAX_Z), at=z_at) if grounded else Number(MAX_Z)
        end = "]\n" if k < steps else "]"
        hand = step_hand(schema, k) if grounded and spec is not None else None
        if hand is not None:  # the schema holds the gripper so, and opens and closes it at its steps
            pieces += [z, Literal(symbols(f", {hand}{end}"))]
            continue
        if grounded and spec is not None and spec.yaw is not None:  # top-down, turned by the yaw line's value
            roll, pitch, _ = DEFAULT_ORIENTATION
            yaw = Cited("values", Number(MAX_ROTATION), at=spec.yaw)
            pieces += [z, Literal(symbols(f", {roll}, {pitch}, ")), yaw, Literal(symbols(f", {spec.gripper}{end}"))]
            continue
        for number in (z, Number(MAX_ROTATION), Number(MAX_ROTATION), Number(MAX_ROTATION)):
            pieces += [number, Literal(symbols(", "))]
        pieces += [Number(1), Literal(symbols(end))]
    pieces.append(End())
    if grounded:
        return pieces  # the grounded header writes a refusal whole (``grounding.refusal_options``)
    # After the blank line, the steps or a refusal: ``Refuse: <reason>`` and any ``Candidate:`` lines.
    refusal = len(pieces)
    pieces.insert(3, Fork((4, refusal + 1)))
    candidate, end = refusal + 4, refusal + 12
    pieces += [
        Literal(symbols(REFUSE)),
        Quote(tuple(symbols(reason) for reason in REFUSAL_REASONS)),
        Fork((end, candidate)),
        Literal(symbols(f"\n{CANDIDATE}")),
        Choice(frozenset(SHAPE_TOKENS)),
        Choice(frozenset(COLOR_TOKENS)),
        coarse,
        local,
        Literal((" ",)),
        Number(MAX_HEIGHT),
        Fork((end, candidate)),
        End(),
    ]
    assert isinstance(pieces[candidate], Literal) and isinstance(pieces[end], End)
    return pieces


def cell_run(option: tuple[str, ...]) -> tuple[str, ...]:
    """A quoted line's cell as a step writes it: ``<|r-c|>", "<|local-i-j|>``."""
    coarse = next(s for s in option if s in COARSE)
    local = next(s for s in option if s in LOCAL)
    return (coarse, *CELL_SEPARATOR, local)
