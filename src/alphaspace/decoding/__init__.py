"""Decoding answers from a model: the answer grammar for constrained decoding, a logits processor for
Hugging Face ``generate``, and a fast greedy decoder for Qwen2 models on the CPU.

The grammar is the one ``tokens.encode_answer`` writes: ``<think>`` free reasoning ``</think>``, a
blank line, then seven lines ``Step k: ["<|r-c|>", "<|local-i-j|>", Z, Roll, Pitch, Yaw, Gripper]``
with Z in 0-100, rotations in 0-120 and the gripper 0 or 1, or a refusal (``Refuse: <reason>`` and
its ``Candidate:`` lines, a ``Fork`` after the blank line). It works on *symbols*: a semantic token
(an added token of the tokenizer) is one symbol, any other token is its characters, so it fits any
tokenizer that holds the semantic vocabulary. Masks are computed lazily per grammar state and cached.

``AnswerGrammar.grounded(lines, point, instruction)`` narrows the grammar to one scene and one
instruction: the reasoning's object lines (``Tallest:``, ``Source, <phrase>:``, ``Target, <phrase>:``)
must each quote one of the scene's lines exactly as the compact prompt writes it
(``<|shape|><|color|><|r-c|><|local-i-j|> height``), each phrase is one of the instruction's noun
phrases and what it says must hold of the line (``Header``), a relative phrase's choice must follow
from the quoted values, the height lines follow from the lines chosen, and the steps use the cells
and heights the reasoning named: the source's cell for the grasp, the target's for the release, and
the height line each step's place in the plan gives it. In place of the source's line or the
target's, it allows only the refusals the scene bears out, and only refusals where no line fits
(``grounding.refusal_options``). The model still picks which phrase names the source and which the
target, and whether to plan or refuse where both are open.

The package's modules: ``pieces`` (symbols and the grammar's pieces), ``grounding`` (the per-scene
header), ``expressions`` (the reasoning's arithmetic), ``grammar`` (``AnswerGrammar``), ``processor``
(the ``generate`` logits processor) and ``qwen2`` (the fast CPU decoder).
"""

from alphaspace.decoding.expressions import evaluate, pending_value
from alphaspace.decoding.grammar import AnswerGrammar, State
from alphaspace.decoding.grounding import HEADER_OVERRUN, Header, HeaderContext, grounded_pieces, read_phrase
from alphaspace.decoding.pieces import THINK_CLOSE, THINK_OPEN, answer_pieces, symbols
from alphaspace.decoding.processor import GrammarLogitsProcessor
from alphaspace.decoding.qwen2 import Qwen2Decoder, RunningBatch, Sampler, draft_lookup

__all__ = [
    "HEADER_OVERRUN",
    "THINK_CLOSE",
    "THINK_OPEN",
    "AnswerGrammar",
    "GrammarLogitsProcessor",
    "Header",
    "HeaderContext",
    "Qwen2Decoder",
    "RunningBatch",
    "Sampler",
    "State",
    "answer_pieces",
    "draft_lookup",
    "evaluate",
    "grounded_pieces",
    "pending_value",
    "read_phrase",
    "symbols",
]
