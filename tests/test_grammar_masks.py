"""``AnswerGrammar.allowed`` walks a trie of the vocabulary's symbols; these tests hold it to the
plain definition, token by token: a token is allowed where its first symbol is one the state may
start with and the grammar takes each of its symbols in turn (an end token where the answer may
end), and the state it leads to is the one its symbols lead to."""

import random

import pytest

from alphaspace import planner, tokens
from alphaspace.decoding import AnswerGrammar, Header
from alphaspace.decoding.pieces import End, Reasoning
from alphaspace.evaluation.suites import load_suite
from alphaspace.policies.model import schema_for
from alphaspace.policies.oracle import OraclePolicy
from alphaspace.train.tokenizer import build_offline_tokenizer
from alphaspace.world import REFUSAL_REASONS, Refusal
from train_helpers import corpus, episodes

# Every n-th episode of each suite: each kind, each refusal reason, each form of wording.
STRIDES = {
    "eb-spatial-24": 4,
    "standard-900": 90,
    "spatial-600": 60,
    "natural-900": 90,
    "refuse-300": 15,
    "sort-300": 30,
}


@pytest.fixture(scope="module", params=[300, 1000], ids=["small-vocabulary", "long-tokens"])
def vocabulary(request):
    """An offline tokenizer, and its tokens by first symbol; the larger one merges whole phrases,
    so that many tokens span several pieces of the grammar."""
    tokenizer = build_offline_tokenizer(corpus(), vocab_size=request.param)
    probe = AnswerGrammar(tokenizer)
    by_first: dict[str, list[int]] = {}
    for token_id, syms in enumerate(probe.token_symbols):
        if syms:
            by_first.setdefault(syms[0], []).append(token_id)
    return tokenizer, by_first


@pytest.fixture(scope="module")
def suite_episodes():
    return [(name, e.scene, e.task) for name, stride in STRIDES.items() for e in load_suite(name).episodes[::stride]]


def reference_allowed(grammar, by_first, state):
    """The tokens allowed in ``state``, each tried symbol by symbol, and the state each leads to."""
    firsts = set(grammar._first_symbols(state))
    candidates = sorted({t for symbol in firsts for t in by_first.get(symbol, [])})
    following = {}
    for token_id in candidates:
        result = grammar._advance_token(state, token_id)
        if result is not None:
            following[token_id] = result
    allowed = set(following)
    if grammar.can_end(state):
        allowed |= grammar.eos_ids
    return sorted(allowed), following


class Checked:
    """One grammar stepped token by token, its masks and next states held to the reference at
    every state the masks are computed for (the reasoning's, computed otherwise, are skipped)."""

    def __init__(self, grammar, by_first):
        self.grammar, self.by_first = grammar, by_first
        self.checked = 0

    def check(self, state, where):
        grammar = self.grammar
        piece = grammar.pieces[state[0]]
        allowed = grammar.allowed(state)
        if isinstance(piece, (Reasoning, End)):
            return allowed
        expected, following = reference_allowed(grammar, self.by_first, state)
        assert allowed == expected, (where, state, sorted(set(allowed) ^ set(expected))[:12])
        if not isinstance(piece, Header):  # a header's advance steps its tokens itself (the budget)
            for token_id, result in following.items():
                assert grammar.advance(state, token_id) == result, (where, state, token_id)
        self.checked += 1
        return allowed

    def follow(self, ids, where):
        """Step through ``ids``; whether the grammar takes them all."""
        state = self.grammar.start
        for k, token_id in enumerate(ids):
            if token_id not in self.check(state, (where, k)):
                return False
            state = self.grammar.advance(state, token_id)
        self.check(state, (where, len(ids)))
        return True

    def wander(self, rng, where, length=500):
        """A random walk of up to ``length`` tokens through the answers the grammar allows; in the
        reasoning after the header it soon closes it."""
        grammar, state = self.grammar, self.grammar.start
        for k in range(length):
            allowed = self.check(state, (where, k))
            if grammar.is_final(state):
                return
            choices = [t for t in allowed if t not in grammar.eos_ids]
            if not choices:
                return  # only the end is left
            close = [t for t in choices if t in grammar.close_ids]
            reasoning = isinstance(grammar.pieces[state[0]], Reasoning)
            state = grammar.advance(state, rng.choice(close if reasoning and close and rng.random() < 0.6 else choices))


def _grounded(grammars, tokenizer, scene, task, budget):
    schema = schema_for(task)
    key = (schema, budget)
    if key not in grammars:
        grammars[key] = AnswerGrammar(tokenizer, reasoning_budget=budget, schema=schema)
    instruction = task.instruction
    return grammars[key].grounded(tokens.scene_lines(scene), tokens.named_point_line(instruction), instruction)


def test_grounded_masks_equal_the_reference_on_oracle_answers_and_random_walks(vocabulary, suite_episodes):
    """Every suite's oracle answers, and random walks through the other answers a grounded grammar
    allows (other phrases, candidate orders, refusals), with room for any reasoning and with a
    budget that runs out inside the header (its shortest lines)."""
    tokenizer, by_first = vocabulary
    rng = random.Random(0)
    grammars: dict = {}
    kinds, checked = set(), 0
    for name, scene, task in suite_episodes:
        reply = OraclePolicy().plan(scene, task)
        kinds.add(reply.reason if isinstance(reply, Refusal) else task.kind)
        ids = tokenizer(tokens.encode_answer(reply), add_special_tokens=False)["input_ids"]
        for budget in (100_000, 12):
            walker = Checked(_grounded(grammars, tokenizer, scene, task, budget), by_first)
            taken = walker.follow(ids, (name, task.instruction, budget))
            assert taken or budget < 100_000, (name, task.instruction)  # the oracle's answer, given room
            walker.wander(rng, (name, task.instruction, budget))
            checked += walker.checked
    assert {"place", "stack", "move", "sort", *REFUSAL_REASONS} <= kinds
    assert checked > 10_000


def test_plain_masks_equal_the_reference_on_oracle_answers_and_random_walks(vocabulary):
    """The grammar that is not grounded: steps at any cell and value, and the refusal's fork, its
    reasons (a quote whose options share first letters) and candidates."""
    tokenizer, by_first = vocabulary
    rng = random.Random(1)
    walker = Checked(AnswerGrammar(tokenizer, reasoning_budget=4000), by_first)
    answers = [OraclePolicy().plan(scene, task) for scene, task in episodes(8, seed=5)]
    answers += [planner.refuse(e.scene, e.task) for e in load_suite("refuse-300").episodes[::10]]
    assert {a.reason for a in answers if isinstance(a, Refusal)} == set(REFUSAL_REASONS)
    for k, answer in enumerate(answers):
        ids = tokenizer(tokens.encode_answer(answer), add_special_tokens=False)["input_ids"]
        assert walker.follow(ids, k)
        walker.wander(rng, k)
    assert walker.checked > 1_000
