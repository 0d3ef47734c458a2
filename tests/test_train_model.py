"""Extending any tokenizer with the semantic vocabulary, resizing embeddings, structured initialisation."""

import pytest
import torch
from tokenizers import Tokenizer, models, pre_tokenizers
from transformers import PreTrainedTokenizerFast

from alphaspace.tokens import SEMANTIC_TOKENS
from alphaspace.train.model import (
    PRESETS,
    CheckpointError,
    check_semantic_tokens,
    extend_tokenizer,
    missing_semantic_tokens,
    random_model,
    resize_embeddings,
)
from alphaspace.train.tokenizer import build_offline_tokenizer
from train_helpers import TINY_ARCHITECTURE, corpus


def _plain_tokenizer():
    vocab = {"<pad>": 0, "</s>": 1, **{chr(c): i + 2 for i, c in enumerate(range(32, 127))}}
    backend = Tokenizer(models.WordLevel(vocab, unk_token="<pad>"))
    backend.pre_tokenizer = pre_tokenizers.Split("", behavior="isolated")
    return PreTrainedTokenizerFast(tokenizer_object=backend, pad_token="<pad>", eos_token="</s>")


def test_extending_a_tokenizer_adds_normal_tokens_that_decoding_keeps():
    tokenizer = _plain_tokenizer()
    assert len(missing_semantic_tokens(tokenizer)) == len(SEMANTIC_TOKENS)
    with pytest.raises(CheckpointError, match="lacks"):
        check_semantic_tokens(tokenizer, "plain")
    assert extend_tokenizer(tokenizer) == len(SEMANTIC_TOKENS)
    assert extend_tokenizer(tokenizer) == 0  # idempotent
    check_semantic_tokens(tokenizer, "extended")
    text = 'Step 1: ["<|3-4|>", "<|local-0-1|>", 7, 0, 60, 90, 1]'
    ids = tokenizer(text, add_special_tokens=False)["input_ids"]
    assert tokenizer.convert_tokens_to_ids("<|3-4|>") in ids
    assert tokenizer.decode(ids, skip_special_tokens=True).replace(" ", "") == text.replace(" ", "")


def test_resize_uses_mean_rows_for_pretrained_models_only():
    tokenizer = build_offline_tokenizer(corpus(), vocab_size=300)
    for pretrained in (True, False):
        model = random_model(PRESETS["tiny"], tokenizer, TINY_ARCHITECTURE)
        old = model.get_input_embeddings().weight.detach().clone()
        tokenizer_plus = build_offline_tokenizer(corpus(), vocab_size=300)
        tokenizer_plus.add_tokens(["<|new-a|>", "<|new-b|>"])
        resize_embeddings(model, tokenizer_plus, pretrained=pretrained)
        new = model.get_input_embeddings().weight.detach()
        assert new.shape[0] == len(tokenizer_plus) == old.shape[0] + 2
        assert torch.equal(new[: old.shape[0]], old)
        mean = old.mean(dim=0)
        assert torch.allclose(new[-1], mean, atol=1e-3) == pretrained


def test_random_models_start_with_structured_semantic_embeddings():
    tokenizer = build_offline_tokenizer(corpus(), vocab_size=300)
    model = random_model(PRESETS["tiny"], tokenizer, TINY_ARCHITECTURE)
    weight = model.get_input_embeddings().weight.detach()
    vocab = tokenizer.get_vocab()

    def similarity(a: str, b: str) -> float:
        return float(torch.cosine_similarity(weight[vocab[a]], weight[vocab[b]], dim=0))

    assert similarity("<|3-4|>", "<|3-9|>") > 0.3 > abs(similarity("<|3-4|>", "<|10-11|>"))
    assert similarity("<|local-1-2|>", "<|local-1-0|>") > 0.3
    assert similarity("57", "58") > similarity("57", "90")
    # a cell is built from its row and column numbers: rows 3 and 4 are closer than rows 3 and 20
    # (random row vectors: ~0.5 for any two cells of a column)
    assert similarity("<|3-4|>", "<|4-4|>") > max(0.7, similarity("<|3-4|>", "<|20-4|>") + 0.2)
    assert model.lm_head.weight.data_ptr() == weight.data_ptr()  # tied: the output side shares the structure


def test_random_models_start_with_an_induction_circuit():
    """A random preset model copies at initialisation: shown a random sequence twice, it predicts the
    second copy from the first (an induction circuit); without the circuit it predicts nothing."""
    from transformers import Qwen2Config, Qwen2ForCausalLM

    from alphaspace.train.model import induction_circuit

    def repeat_accuracy(model) -> float:
        torch.manual_seed(1)
        first = torch.randint(0, 500, (8, 30))
        ids = torch.cat([first, first], dim=1)
        with torch.no_grad():
            predicted = model(ids).logits[:, 30:-1].argmax(-1)
        return float((predicted == ids[:, 31:]).float().mean())

    architecture = {**PRESETS["tiny"].architecture, "num_key_value_heads": 2}
    torch.manual_seed(0)
    model = Qwen2ForCausalLM(Qwen2Config(vocab_size=500, tie_word_embeddings=True, **architecture))
    assert repeat_accuracy(model) < 0.05
    assert induction_circuit(model)
    assert repeat_accuracy(model) > 0.85
    # too narrow for a free head's worth of dimensions: left alone
    narrow = Qwen2ForCausalLM(Qwen2Config(vocab_size=50, hidden_size=32, intermediate_size=64, num_attention_heads=2))
    assert not induction_circuit(narrow)
