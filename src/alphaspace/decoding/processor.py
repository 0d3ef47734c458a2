"""A Hugging Face ``generate`` logits processor that follows the answer grammar."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from alphaspace.decoding.grammar import AnswerGrammar, State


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
        grammars = per_row(self.grammar, rows)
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


def per_row(grammar: Any, rows: int) -> list[Any]:
    """``grammar`` (one, one per row, or None) as a list of ``rows`` grammars."""
    if grammar is None or isinstance(grammar, AnswerGrammar):
        return [grammar] * rows
    grammars = list(grammar)
    if len(grammars) != rows:
        raise ValueError(f"{len(grammars)} grammars for {rows} rows")
    return grammars
