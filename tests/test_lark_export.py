"""The answer grammar exported to Lark, read by llguidance: the plain export on oracle answers, and
the grounded export against our engine (``AnswerGrammar.grounded``), token by token, on every
suite's oracle answers, their one-fault variants, walks through the other answers the engine
allows, and the contradictions it refuses."""

import dataclasses
import random
import re
import time

import llguidance
import llguidance.hf
import pytest

from alphaspace import planner, tokens
from alphaspace.decoding import AnswerGrammar
from alphaspace.decoding.lark import answer_lark, grounded_lark
from alphaspace.decoding.pieces import THINK_CLOSE, Reasoning, symbols
from alphaspace.evaluation.suites import load_suite
from alphaspace.policies.model import schema_for
from alphaspace.policies.oracle import OraclePolicy
from alphaspace.world import REFUSAL_REASONS, Refusal
from test_policies import _edits, _walk
from train_helpers import episodes

# Every n-th episode of each suite: each kind, each refusal reason, each form of wording.
STRIDES = {
    "eb-spatial-24": 3,
    "standard-900": 75,
    "spatial-600": 50,
    "natural-900": 75,
    "refuse-300": 13,
    "sort-300": 30,
}


@pytest.fixture(scope="module")
def lltokenizer(tokenizer):
    return llguidance.hf.from_tokenizer(tokenizer)


@pytest.fixture(scope="module")
def engines(tokenizer):
    """Our engine for each plan schema (and step count), with room for any reasoning (no budget
    cuts the header)."""
    made = {}

    def engine(schema, steps=None):
        key = (schema, steps or schema.count)
        if key not in made:
            made[key] = AnswerGrammar(tokenizer, reasoning_budget=100_000, steps=key[1], schema=schema)
        return made[key]

    return engine


@pytest.fixture(scope="module")
def suite_episodes():
    return [(name, e.scene, e.task) for name, stride in STRIDES.items() for e in load_suite(name).episodes[::stride]]


def _accepts(lltokenizer, tokenizer, lark, text):
    """Whether the Lark grammar takes ``text`` whole, then the end of the answer."""
    grammar = llguidance.LLMatcher.grammar_from_lark(lark)
    matcher = llguidance.LLMatcher(lltokenizer, grammar, log_level=0)
    assert not matcher.is_error(), matcher.get_error()
    ids = tokenizer(text, add_special_tokens=False)["input_ids"]
    return matcher.consume_tokens(ids) and not matcher.is_error() and matcher.is_accepting()


def _request(scene, task):
    """The scene's lines, the named point's line and the instruction, as a served request has them."""
    instruction = task.instruction
    return tokens.scene_lines(scene), tokens.named_point_line(instruction), instruction


def _grounded(tokenizer, scene, task):
    schema = schema_for(task)
    return grounded_lark(tokenizer, *_request(scene, task), schema.count, schema)


def _answer(scene, task):
    return tokens.encode_answer(OraclePolicy().plan(scene, task))


class _Pair:
    """Our engine and the Lark export of one request, stepped together token by token."""

    def __init__(self, tokenizer, lltokenizer, engines, scene, task, steps=None):
        schema = schema_for(task)
        steps = schema.count if steps is None else steps
        self.engine = engines(schema, steps).grounded(*_request(scene, task))
        self.tokenizer = tokenizer
        lark = grounded_lark(tokenizer, *_request(scene, task), steps, schema)
        self.pristine = llguidance.LLMatcher(lltokenizer, llguidance.LLMatcher.grammar_from_lark(lark), log_level=0)
        assert not self.pristine.is_error(), self.pristine.get_error()
        # Tokens whose text llguidance reads otherwise than the tokenizer decodes it (the offline
        # tokenizer's " " beside its byte-level "Ġ", and "ÿ"): no grammar can agree on them.
        added = tokenizer.added_tokens_decoder
        self.compared = {
            t
            for t in range(len(tokenizer))
            if t in added or lltokenizer.decode_bytes([t]) == tokenizer.decode([t]).encode()
        }
        self.reset()

    def reset(self):
        self.matcher = self.pristine.deep_copy()  # reset() keeps an error
        self.state = self.engine.start

    def masks(self):
        """(the tokens the export's mask takes, those our engine takes: all but those that write
        ``=`` or a semantic token in the reasoning after the value lines, ``decoding.lark``). The export does not force
        canonical tokens (``no_forcing``), so its mask itself must hold every token our engine
        takes, a split of forced text included ("a" of "allest" where "al" is a token)."""
        bias = self.matcher.compute_logit_bias()
        exported = {t for t in self.compared if bias[t]}
        engine = {t for t in self.engine.allowed(self.state) if t in self.compared and not self._left_out(t)}
        return exported, engine

    def _left_out(self, token_id):
        """Whether ``token_id`` writes ``=`` or a ``<`` (a semantic token) in the reasoning after the
        value lines, which ``</think>`` closes."""
        if self.engine.is_final(self.state):
            return False
        current = self.state
        for symbol in self.engine.token_symbols[token_id] or ():
            further = symbol != THINK_CLOSE and ("=" in symbol or "<" in symbol)
            if further and isinstance(self.engine.pieces[current[0]], Reasoning):
                return True
            current = self.engine._advance_symbol(current, symbol)
        return False

    def step(self, token_id):
        assert self.matcher.consume_token(token_id), self.matcher.get_error()
        self.state = self.engine.advance(self.state, token_id)

    def takes(self, text):
        """(whether our engine takes ``text`` whole, whether the export does), symbol by symbol in
        our engine, token by token in llguidance."""
        state = self.engine.start
        for symbol in symbols(text):
            state = self.engine._advance_symbol(state, symbol)
            if state is None:
                break
        engine = state is not None and self.engine.can_end(state)
        self.reset()
        ids = self.tokenizer(text, add_special_tokens=False)["input_ids"]
        exported = self.matcher.consume_tokens(ids) and self.matcher.is_accepting()
        return engine, exported

    def ends(self):
        """Whether both may end here (after the last token, the end of the answer)."""
        engine = self.engine.is_final(self.state) or self.engine.can_end(self.state)
        assert engine == self.matcher.is_accepting()
        return engine

    def follow(self, text, where):
        """Step through ``text`` while both allow its next token, the masks equal at every token;
        whether both take it whole and may end after it."""
        self.reset()
        for k, token_id in enumerate(self.tokenizer(text, add_special_tokens=False)["input_ids"]):
            exported, engine = self.masks()
            assert exported == engine, (where, k, self._words(exported ^ engine))
            if token_id not in engine:
                return False
            self.step(token_id)
        return self.ends()

    def wander(self, rng, where, length=600):
        """A random walk through the answers both allow, the masks equal at every token; in the
        reasoning after the value lines it soon closes it."""
        self.reset()
        for k in range(length):
            exported, engine = self.masks()
            assert exported == engine, (where, k, self._words(exported ^ engine))
            if self.engine.is_final(self.state):
                return
            choices = sorted(engine - set(self.engine.eos_ids))
            reasoning = isinstance(self.engine.pieces[self.state[0]], Reasoning)
            close = [t for t in choices if t in self.engine.close_ids]
            self.step(rng.choice(close if reasoning and close and rng.random() < 0.6 else choices))
        raise AssertionError(f"{where}: a walk of {length} tokens did not end")

    def _words(self, ids):
        return [self.tokenizer.decode([t]) for t in sorted(ids)][:12]


def _one_fault_variants(scene, answer, rng):
    """The answer with one thing changed: a number one more or less, a line of the scene quoted in
    another's place, a semantic token for another of its kind, a line dropped, two lines swapped."""
    lines = answer.split("\n")
    scene_lines = tokens.scene_lines(scene)
    variants = []
    for k, line in enumerate(lines):
        numbers = [(m.start(), m.group()) for m in re.finditer(r"\d+", line)]
        for at, number in rng.sample(numbers, min(2, len(numbers))):
            for value in (int(number) + 1, int(number) - 1):
                if value >= 0:
                    variants.append([*lines[:k], line[:at] + str(value) + line[at + len(number) :], *lines[k + 1 :]])
        quoted = [q for q in scene_lines if q in line]
        if quoted:
            other = rng.choice([q for q in scene_lines if q != quoted[0]] or quoted)
            variants.append([*lines[:k], line.replace(quoted[0], other), *lines[k + 1 :]])
            shape = quoted[0].split("|>")[0] + "|>"
            for swap in ("<|cube|>", "<|star|>", "<|container|>"):
                if swap != shape:
                    variants.append([*lines[:k], line.replace(shape, swap, 1), *lines[k + 1 :]])
                    break
        if 1 <= k < len(lines) - 1:
            variants.append([*lines[:k], *lines[k + 1 :]])
            variants.append([*lines[: k - 1], line, lines[k - 1], *lines[k + 1 :]])
    texts = ["\n".join(v) for v in variants]
    return [text for text in dict.fromkeys(texts) if text != answer]


def test_the_plain_export_takes_every_oracle_answer_and_rejects_bad_values(tokenizer, lltokenizer):
    lark = answer_lark(tokenizer)
    for scene, task in episodes(6, seed=3):
        answer = tokens.encode_answer(planner.plan(scene, task))
        assert _accepts(lltokenizer, tokenizer, lark, answer)
        step = next(line for line in answer.splitlines() if line.startswith("Step 1"))
        for bad in (step.replace(", 60, ", ", 121, ", 1), step.replace('"<|local', '"<|locale', 1)):
            assert not _accepts(lltokenizer, tokenizer, lark, answer.replace(step, bad))
        assert not _accepts(lltokenizer, tokenizer, lark, answer.rsplit("\n", 1)[0])  # six steps


def test_the_grounded_export_allows_what_our_engine_allows_token_by_token(
    tokenizer, lltokenizer, engines, suite_episodes
):
    """Every suite's oracle answers, and random walks through the other answers our engine allows
    (other phrases, other candidate orders, refusals): the same tokens allowed after every prefix."""
    rng = random.Random(0)
    refused, kinds = [], set()
    for name, scene, task in suite_episodes:
        pair = _Pair(tokenizer, lltokenizer, engines, scene, task)
        where = (name, task.instruction)
        reply = OraclePolicy().plan(scene, task)
        if not pair.follow(tokens.encode_answer(reply), where):
            refused.append((where, reply))
        kinds.add(reply.reason if isinstance(reply, Refusal) else task.kind)
        pair.wander(rng, where)
    assert {"place", "stack", "move", "sort", *REFUSAL_REASONS} <= kinds
    assert not refused, refused  # our engine takes every oracle answer


def test_a_plan_of_another_step_count_is_exported_as_our_engine_allows_it(tokenizer, lltokenizer, engines):
    """Five steps where the schema has seven: each step at any cell the header cited, at any value
    it computed, with any rotation and gripper."""
    rng = random.Random(2)
    for scene, task in episodes(4, seed=5):
        pair = _Pair(tokenizer, lltokenizer, engines, scene, task, steps=5)
        for _ in range(3):
            pair.wander(rng, task.instruction)


def test_one_fault_variants_are_refused_by_both_or_taken_by_both(tokenizer, lltokenizer, engines, suite_episodes):
    rng = random.Random(1)
    verdicts = {True: 0, False: 0}
    for name, scene, task in suite_episodes[::2]:
        pair = _Pair(tokenizer, lltokenizer, engines, scene, task)
        answer = _answer(scene, task)
        for variant in _one_fault_variants(scene, answer, rng):
            engine, exported = pair.takes(variant)
            assert engine == exported, (name, task.instruction, variant)
            verdicts[engine] += 1
    # Most faults break the answer; a few change nothing the grammar reads (two candidates swapped).
    assert verdicts[False] > 10 * verdicts[True] > 0, verdicts


def test_the_grounded_export_refuses_every_contradiction_our_engine_refuses(tokenizer, lltokenizer, engines):
    """The contradictions of ``test_policies._edits``, each of which our engine refuses: a phrase
    that does not describe its line, a wrong sum, a rotation or gripper the schema does not give, a
    cell or Z no line cited..."""
    checked = set()
    for scene, task in episodes(9, seed=21) + episodes(6, seed=8, references=1.0):
        lark = _grounded(tokenizer, scene, task)
        engine = engines(schema_for(task)).grounded(*_request(scene, task))
        assert _accepts(lltokenizer, tokenizer, lark, _answer(scene, task)), task.instruction
        for rule, bad in _edits(scene, task).items():
            assert _walk(engine, tokenizer, bad) is None, rule
            assert not _accepts(lltokenizer, tokenizer, lark, bad), rule
            checked.add(rule)
    assert {"a line the copied phrase does not describe", "a sum with the wrong value"} <= checked
    assert {"a rotation the skill does not turn to", "step 7 at the source's cell"} <= checked


def test_the_reasoning_after_the_value_lines_is_bounded_by_the_budget(tokenizer, lltokenizer):
    """So that a model that rambles under vLLM still closes its reasoning and plans, as under our
    engine's budget: more tokens of further reasoning than the budget are refused."""
    episode = load_suite("eb-spatial-24").episodes[0]
    answer = _answer(episode.scene, episode.task)
    rambling = answer.replace("</think>", "so the plan follows. " * 4 + "</think>")
    words = len(tokenizer("so the plan follows. " * 4, add_special_tokens=False)["input_ids"])
    schema = schema_for(episode.task)
    for budget, takes in ((words + 2, True), (words - 1, False)):
        lark = grounded_lark(
            tokenizer, *_request(episode.scene, episode.task), schema.count, schema, reasoning_budget=budget
        )
        assert _accepts(lltokenizer, tokenizer, lark, rambling) == takes, budget
        assert _accepts(lltokenizer, tokenizer, lark, answer)
    with pytest.raises(ValueError, match="reasoning_budget must be at least 1"):
        grounded_lark(tokenizer, *_request(episode.scene, episode.task), reasoning_budget=0)


def test_a_resolution_quotes_the_line_it_picked(tokenizer, lltokenizer):
    """What the old export let through (4/24 on eb-spatial-24 through vLLM): a resolution that
    picks one value, then quotes another candidate's line and plans for it, each line after it
    true to that line; and a resolution that leaves a candidate out."""
    for episode in load_suite("eb-spatial-24").episodes[:6]:
        scene, task = episode.scene, episode.task
        lark = _grounded(tokenizer, scene, task)
        lines = _answer(scene, task).split("\n")
        picked = next(k for k, line in enumerate(lines) if line.startswith("Source: "))
        candidates = [line.rsplit(" ", 2)[0] for line in lines[:picked] if " y " in line or " x " in line]
        other = next(c for c in candidates if c != lines[picked][len("Source: ") :])
        source = [tokens.compact_line(o) for o in scene.objects].index(other)
        moved = tokens.encode_answer(planner.plan(scene, dataclasses.replace(task, source=source, source_ref=None)))
        rest = moved.split("\n")
        after = next(k for k, line in enumerate(rest) if line.startswith("Source")) + 1
        quoting_another = "\n".join([*lines[:picked], f"Source: {other}", *rest[after:]])
        assert _accepts(lltokenizer, tokenizer, lark, "\n".join(lines))
        assert not _accepts(lltokenizer, tokenizer, lark, quoting_another)
        assert not _accepts(lltokenizer, tokenizer, lark, "\n".join(lines[: picked - 3] + lines[picked - 2 :]))


def test_the_plain_export_takes_the_oracle_refusals(tokenizer, lltokenizer):
    """Every reason; a candidate that is no line of the scene too (the plain grammar knows no scene)."""
    plain = answer_lark(tokenizer)
    for episode in load_suite("refuse-300").episodes[::25]:
        refusal = planner.refuse(episode.scene, episode.task)
        answer = tokens.encode_answer(refusal)
        assert _accepts(lltokenizer, tokenizer, plain, answer)
        if refusal.candidates:
            stranger = "<|moon|><|white|><|0-0|><|local-0-0|> 3"
            wrong = answer.replace(tokens.compact_line(refusal.candidates[0]), stranger)
            assert _accepts(lltokenizer, tokenizer, plain, wrong)
            assert not _accepts(lltokenizer, tokenizer, _grounded(tokenizer, episode.scene, episode.task), wrong)


def test_both_take_the_oracle_ambiguous_refusals(tokenizer, lltokenizer, engines):
    """An ambiguous refusal lists its candidates in the prompt's order (tallest first), as the oracle
    writes them: both grammars take every one of refuse-300's."""
    for episode in load_suite("refuse-300").episodes:
        if episode.task.reason != "ambiguous":
            continue
        answer = _answer(episode.scene, episode.task)
        engine = engines(schema_for(episode.task)).grounded(*_request(episode.scene, episode.task))
        assert _walk(engine, tokenizer, answer) is not None
        assert _accepts(lltokenizer, tokenizer, _grounded(tokenizer, episode.scene, episode.task), answer)


def test_the_export_stays_small_and_quick_to_compile(tokenizer, lltokenizer):
    """A resolution lists its candidates in any order: one rule per set of candidates, not per
    order, keeps the export to tens of kilobytes on the hard profile's crowded scenes (nine lines,
    six graspable); a phrase that says nothing ("the gizmo") quotes its line directly."""
    instructions = (
        "Put the left object on the right object.",
        "Put the object nearest to the object on the object.",
        "Put the gizmo on the widget.",
    )
    for episode in load_suite("hard").episodes[:4]:
        lines = tokens.scene_lines(episode.scene)
        for instruction in instructions:
            lark = grounded_lark(tokenizer, lines, None, instruction)
            start = time.perf_counter()
            matcher = llguidance.LLMatcher(lltokenizer, llguidance.LLMatcher.grammar_from_lark(lark), log_level=0)
            matcher.compute_logit_bias()
            assert not matcher.is_error(), matcher.get_error()
            assert len(lark) < 60_000 and time.perf_counter() - start < 1.0, (instruction, len(lark))
