"""The answer grammar exported to Lark, checked with llguidance on oracle answers and on the
contradictions the export can express."""

import llguidance
import llguidance.hf
import pytest

from alphaspace import planner, tokens
from alphaspace.decoding.lark import answer_lark, grounded_lark
from test_policies import _edits
from train_helpers import episodes


@pytest.fixture(scope="module")
def lltokenizer(tokenizer):
    return llguidance.hf.from_tokenizer(tokenizer)


def _accepts(lltokenizer, tokenizer, lark, text):
    """Whether the Lark grammar takes ``text`` whole, then the end of the answer."""
    grammar = llguidance.LLMatcher.grammar_from_lark(lark)
    matcher = llguidance.LLMatcher(lltokenizer, grammar, log_level=0)
    assert not matcher.is_error(), matcher.get_error()
    ids = tokenizer(text, add_special_tokens=False)["input_ids"]
    return matcher.consume_tokens(ids) and not matcher.is_error() and matcher.is_accepting()


def _grounded(tokenizer, scene, task):
    lines = [tokens.compact_line(obj) for obj in scene.objects]
    return grounded_lark(tokenizer, lines, tokens.named_point_line(task.instruction), task.instruction)


def test_the_plain_export_takes_every_oracle_answer_and_rejects_bad_values(tokenizer, lltokenizer):
    lark = answer_lark(tokenizer)
    for scene, task in episodes(6, seed=3):
        answer = tokens.encode_answer(planner.plan(scene, task))
        assert _accepts(lltokenizer, tokenizer, lark, answer)
        step = next(line for line in answer.splitlines() if line.startswith("Step 1"))
        for bad in (step.replace(", 60, ", ", 121, ", 1), step.replace('"<|local', '"<|locale', 1)):
            assert not _accepts(lltokenizer, tokenizer, lark, answer.replace(step, bad))
        assert not _accepts(lltokenizer, tokenizer, lark, answer.rsplit("\n", 1)[0])  # six steps


def test_the_grounded_export_takes_oracle_answers_and_rejects_what_it_can_express(tokenizer, lltokenizer):
    expressible = {
        "an object that is not in the scene",
        "a height copied from another line",
        "the source as the target",
        "a step cell no line cited",
        "a tallest that is not the tallest",
        "a grasp height from another object's",
        "step 1 at the target's cell",
        "step 7 at the source's cell",
        "a step Z the reasoning did not compute",
        "a step Z from another height line",
    }
    checked = set()
    for scene, task in episodes(9, seed=21) + episodes(6, seed=8, references=1.0):
        lark = _grounded(tokenizer, scene, task)
        answer = tokens.encode_answer(planner.plan(scene, task))
        assert _accepts(lltokenizer, tokenizer, lark, answer), task.instruction
        for rule, bad in _edits(scene, task).items():
            if rule in expressible:
                checked.add(rule)
                assert not _accepts(lltokenizer, tokenizer, lark, bad), rule
    assert {"step 1 at the target's cell", "a tallest that is not the tallest", "the source as the target"} <= checked


def test_the_grounded_export_takes_the_oracle_answers_to_natural_wordings(tokenizer, lltokenizer):
    from alphaspace.evaluation.suites import load_suite

    natural = load_suite("natural-900").episodes
    for episode in natural[::60]:  # every form of wording, each kind
        lark = _grounded(tokenizer, episode.scene, episode.task)
        answer = tokens.encode_answer(planner.plan(episode.scene, episode.task))
        assert _accepts(lltokenizer, tokenizer, lark, answer), episode.task.instruction


def test_both_exports_take_the_oracle_refusals(tokenizer, lltokenizer):
    """Every reason, held-out wordings (refuse-300); a candidate that is no line of the scene is not."""
    from alphaspace.evaluation.suites import load_suite

    plain = answer_lark(tokenizer)
    for episode in load_suite("refuse-300").episodes[::25]:
        refusal = planner.refuse(episode.scene, episode.task)
        answer = tokens.encode_answer(refusal)
        lark = _grounded(tokenizer, episode.scene, episode.task)
        assert _accepts(lltokenizer, tokenizer, lark, answer), episode.task.instruction
        assert _accepts(lltokenizer, tokenizer, plain, answer)
        if refusal.candidates:
            stranger = "<|moon|><|white|><|0-0|><|local-0-0|> 3"
            wrong = answer.replace(tokens.compact_line(refusal.candidates[0]), stranger)
            assert not _accepts(lltokenizer, tokenizer, lark, wrong)
            assert _accepts(lltokenizer, tokenizer, plain, wrong)  # the plain grammar knows no scene
