"""Policies, the answer grammar, constrained decoding and the fast decoder (random tiny models)."""

import pytest
import torch

from alphaspace import planner, tokens
from alphaspace.decoding import AnswerGrammar, Qwen2Decoder
from alphaspace.errors import ParseError
from alphaspace.policies import ModelPolicy, OraclePolicy, Policy
from alphaspace.train.model import CheckpointError
from alphaspace.train.tokenizer import build_offline_tokenizer
from train_helpers import corpus, episodes, tiny_checkpoint


@pytest.fixture(scope="module")
def tokenizer():
    return build_offline_tokenizer(corpus(), vocab_size=300)


@pytest.fixture(scope="module")
def grammar(tokenizer):
    return AnswerGrammar(tokenizer, reasoning_budget=4000)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("model") / "tiny")


def _walk(grammar, tokenizer, text):
    state = grammar.start
    for token_id in tokenizer(text, add_special_tokens=False)["input_ids"]:
        if token_id not in grammar.allowed(state):
            return None
        state = grammar.advance(state, token_id)
    return state


def test_oracle_policy_is_the_planner():
    policy = OraclePolicy()
    assert isinstance(policy, Policy)
    for scene, task in episodes(6):
        assert policy.plan(scene, task) == planner.plan(scene, task)


def test_grammar_accepts_every_oracle_answer(grammar, tokenizer):
    for scene, task in episodes(30, seed=3):
        state = _walk(grammar, tokenizer, tokens.encode_answer(planner.plan(scene, task)))
        assert state is not None and grammar.is_final(state)
        assert grammar.allowed(state) == [tokenizer.eos_token_id]


@pytest.mark.parametrize(
    "bad",
    [
        'Step 1: ["<|1-2|>", "<|local-0-0|>", 101, 0, 60, 90, 1]',  # Z above 100
        'Step 1: ["<|1-2|>", "<|local-0-0|>", 10, 121, 60, 90, 1]',  # rotation above 120
        'Step 1: ["<|1-2|>", "<|local-0-0|>", 10, 0, 60, 90, 2]',  # gripper not 0/1
        'Step 1: ["<|local-0-0|>", "<|1-2|>", 10, 0, 60, 90, 1]',  # fields swapped
        'Step 2: ["<|1-2|>", "<|local-0-0|>", 10, 0, 60, 90, 1]',  # wrong step number
        'Step 1: ["<|1-2|>", "<|local-0-0|>", 010, 0, 60, 90, 1]',  # leading zero
    ],
)
def test_grammar_rejects_what_the_parser_would(grammar, tokenizer, bad):
    assert _walk(grammar, tokenizer, "<think>\nx\n</think>\n\n" + bad) is None


def test_reasoning_budget_forces_the_closing_tag(tokenizer):
    grammar = AnswerGrammar(tokenizer, reasoning_budget=3)
    state = grammar.advance(grammar.start, tokenizer.convert_tokens_to_ids("<think>"))
    for _ in range(3):
        state = grammar.advance(state, grammar.allowed(state)[0])
    assert grammar.allowed(state) == [tokenizer.convert_tokens_to_ids("</think>")]


def test_fast_decoder_logits_match_transformers(checkpoint):
    from transformers import AutoModelForCausalLM

    model = AutoModelForCausalLM.from_pretrained(checkpoint).eval()
    decoder = Qwen2Decoder(model)
    ids = torch.randint(0, model.config.vocab_size, (2, 17))
    decoder._rotary(64)
    caches = [
        (torch.zeros(2, decoder.kv_heads, 64, decoder.head_dim), torch.zeros(2, decoder.kv_heads, 64, decoder.head_dim))
        for _ in decoder.layers
    ]
    with torch.inference_mode():
        expected = model(input_ids=ids).logits
        got = decoder._forward(ids[:, :12], torch.arange(12).expand(2, 12), 0, None, caches)
        assert torch.allclose(got, expected[:, 11], atol=1e-4)
        got = decoder._forward(ids[:, 12:], torch.arange(12, 17).expand(2, 5), 12, None, caches)
        assert torch.allclose(got, expected[:, 16], atol=1e-4)


@pytest.mark.parametrize("constrained", [True, False])
def test_fast_decoder_and_generate_agree(checkpoint, constrained):
    fast = ModelPolicy(checkpoint, constrained=constrained, max_new_tokens=120, backend="fast")
    slow = ModelPolicy(checkpoint, constrained=constrained, max_new_tokens=120, backend="generate")
    batch = episodes(3, seed=5)  # prompts of different lengths: left padding in a batch
    assert fast.answer_batch(batch) == slow.answer_batch(batch)
    assert fast.answer_batch(batch[:1]) == slow.answer_batch(batch[:1])


def test_speculation_keeps_the_greedy_output(checkpoint):
    from alphaspace.decoding import _lookup

    assert _lookup([1, 2, 3, 9, 1, 2, 3], 2) == [9, 1]
    assert _lookup([5, 6, 7], 3) == []
    policy = ModelPolicy(checkpoint, max_new_tokens=300)
    batch = episodes(3, seed=13)
    policy.decoder.lookahead = 0
    plain = [policy.answer_batch([episode])[0] for episode in batch]
    forwards = policy.decoder.forwards
    policy.decoder.lookahead = 8
    speculated = [policy.answer_batch([episode])[0] for episode in batch]
    assert speculated == plain
    assert policy.decoder.accepted > 0
    assert policy.decoder.forwards - forwards < forwards


def test_constrained_answers_always_parse_and_unconstrained_ones_are_raw(checkpoint):
    batch = episodes(4, seed=11)
    policy = ModelPolicy(checkpoint, max_new_tokens=300)
    plans = policy.plan_batch(batch)  # an untrained model, yet every answer parses
    assert all(len(plan.actions) == 7 for plan in plans)
    assert policy.plan(*batch[0]) == plans[0]
    raw = ModelPolicy(checkpoint, constrained=False, max_new_tokens=60)
    with pytest.raises(ParseError):
        raw.plan_batch(batch)


def test_prefilled_think_tag_is_part_of_the_answer(checkpoint, tmp_path):
    policy = ModelPolicy(checkpoint, max_new_tokens=300)
    template = policy.tokenizer.chat_template.replace(
        "<|assistant|>{%- endif -%}", "<|assistant|>{{ '<think>\\n' }}{%- endif -%}"
    )
    assert template != policy.tokenizer.chat_template
    policy.tokenizer.chat_template = template
    assert policy._prefill() == "<think>\n"
    grammar = AnswerGrammar(policy.tokenizer, prefill="<think>\n")
    assert grammar.start != AnswerGrammar(policy.tokenizer).start


def test_bad_checkpoints_are_refused(tmp_path):
    with pytest.raises(CheckpointError, match=r"no config\.json"):
        ModelPolicy(tmp_path)
    bare = tiny_checkpoint(tmp_path / "bare", with_semantic_tokens=False)
    with pytest.raises(CheckpointError, match="semantic tokens"):
        ModelPolicy(bare)
    desk = tiny_checkpoint(tmp_path / "desk", encoding="desk")
    with pytest.raises(CheckpointError, match="'desk' encoding"):
        ModelPolicy(desk, encoding="compact")
