import random

import pytest

from alphaspace import planner, tokens
from alphaspace.tasks import sample_episode
from alphaspace.train.tokenizer import END_TOKEN, TokenizerError, build_offline_tokenizer
from alphaspace.world import get_profile


def _corpus(count: int, seed: int = 0) -> list[tuple[str, str]]:
    rng = random.Random(seed)
    pairs = []
    for index in range(count):
        scene, task = sample_episode(rng, ("place", "stack", "move")[index % 3], get_profile("default"))
        prompt = tokens.encode_prompt(scene, task.instruction, "compact")
        pairs.append((prompt, tokens.encode_answer(planner.plan(scene, task))))
    return pairs


@pytest.fixture(scope="module")
def corpus() -> list[tuple[str, str]]:
    return _corpus(60)


@pytest.fixture(scope="module")
def tokenizer(corpus):
    return build_offline_tokenizer([text for pair in corpus for text in pair], vocab_size=400)


def test_semantic_tokens_are_single_normal_tokens(tokenizer):
    for token in tokens.SEMANTIC_TOKENS:
        ids = tokenizer(token, add_special_tokens=False)["input_ids"]
        assert len(ids) == 1, token
        # Normal tokens survive skip_special_tokens (GRPO-style decoding).
        assert tokenizer.decode(ids, skip_special_tokens=True) == token


def test_round_trip_and_numbers_are_whole(tokenizer, corpus):
    prompt, answer = corpus[0]
    for text in (prompt, answer):
        ids = tokenizer(text, add_special_tokens=False)["input_ids"]
        assert tokenizer.decode(ids) == text
    pieces = [tokenizer.decode([i]) for i in tokenizer("Z 100, 57 and 3", add_special_tokens=False)["input_ids"]]
    assert "100" in pieces and "57" in pieces and "3" in pieces


def test_chat_template_marks_the_assistant_span_with_its_end_token(tokenizer, corpus):
    prompt, answer = corpus[1]
    messages = [{"role": "user", "content": prompt}, {"role": "assistant", "content": answer}]
    encoded = tokenizer.apply_chat_template(
        messages, tokenize=True, return_dict=True, return_assistant_tokens_mask=True
    )
    ids, mask = encoded["input_ids"], encoded["assistant_masks"]
    marked = [token for token, flag in zip(ids, mask, strict=True) if flag]
    assert tokenizer.decode(marked) == answer + END_TOKEN
    assert marked[-1] == tokenizer.eos_token_id
    generation_prompt = tokenizer.apply_chat_template(messages[:1], tokenize=True, add_generation_prompt=True)
    generation_prompt = generation_prompt.get("input_ids", generation_prompt)
    assert ids[: len(generation_prompt)] == list(generation_prompt)
    assert not any(mask[: len(generation_prompt)])


def test_vocab_size_below_the_byte_alphabet_is_refused():
    with pytest.raises(TokenizerError, match="at least"):
        build_offline_tokenizer(["abc"], vocab_size=100)


@pytest.fixture(scope="module")
def demo_sized():
    """A tokenizer of the demo's vocabulary size, from a corpus with relative references."""
    from train_helpers import corpus

    return build_offline_tokenizer(corpus(200), vocab_size=1024)


@pytest.mark.parametrize("word", ["left", "rear", "frontmost", "tallest", "nearest", "object", "red", "cube"])
def test_a_naming_word_is_one_token_with_its_space_in_instructions_and_reasoning(demo_sized, word):
    tokenizer = demo_sized
    token = tokenizer(f" {word}", add_special_tokens=False)["input_ids"]
    assert len(token) == 1
    for text in (f"Stack the {word} cube onto the star.", f"Source, the {word} star, by y, min:"):
        assert token[0] in tokenizer(text, add_special_tokens=False)["input_ids"], text


def test_the_word_that_decides_a_phrase_has_the_sentence_frame_before_it(demo_sized):
    """The two tokens before each phrase's first word differ between the phrases of a stack, so the
    frame ("onto the", "and the") is there to read at the token where the reasoning picks a phrase."""
    tokenizer = demo_sized
    for sentence in (
        "Stack the left cube onto the right star.",
        "put the rear cube on top of the front star",
        "Stack the front cube and the right star in sequence.",
        "Put the red cube on the blue star.",
    ):
        ids = tokenizer(sentence, add_special_tokens=False)["input_ids"]
        pieces = [tokenizer.decode([i]) for i in ids]
        words = ("left", "right", "rear", "front", "red", "blue")
        firsts = [i for i, piece in enumerate(pieces) if piece.strip() in words]
        assert len(firsts) == 2, pieces
        assert ids[firsts[0] - 2 : firsts[0]] != ids[firsts[1] - 2 : firsts[1]], pieces
