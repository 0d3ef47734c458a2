"""Tiny offline models and datasets for the training and policy tests (no network, seconds to build)."""

from __future__ import annotations

import random
from pathlib import Path

from alphaspace import planner, tokens
from alphaspace.tasks import sample_episode, sample_spatial_episode
from alphaspace.world import get_profile

TINY_ARCHITECTURE = {
    "hidden_size": 32,
    "intermediate_size": 64,
    "num_hidden_layers": 2,
    "num_attention_heads": 4,
    "num_key_value_heads": 2,
    "max_position_embeddings": 1024,
}


def episodes(count: int, seed: int = 0, references: float = 0.5):
    """Episodes of every kind; every fourth built like EB-Manipulation's spatial ones, and of the
    rest about ``references`` with relative references."""
    rng = random.Random(seed)
    out = []
    for i in range(count):
        kind = ("place", "stack", "move")[i % 3]
        if i % 4 == 3 and references:
            out.append(sample_spatial_episode(rng, kind, get_profile("default")))
        else:
            out.append(sample_episode(rng, kind, get_profile("default"), references=references))
    return out


def corpus(count: int = 30, seed: int = 0) -> list[str]:
    texts = []
    for scene, task in episodes(count, seed):
        texts += [
            tokens.encode_prompt(scene, task.instruction, "compact"),
            tokens.encode_answer(planner.plan(scene, task)),
        ]
    return texts


def tiny_checkpoint(
    path: Path, encoding: str = "compact", with_semantic_tokens: bool = True, **architecture: int
) -> Path:
    """A random Qwen2 checkpoint with an offline tokenizer, as ``alphaspace train`` writes it
    (``architecture``: ``TINY_ARCHITECTURE`` entries to change)."""
    from alphaspace.train.model import PRESETS, random_model, write_metadata
    from alphaspace.train.tokenizer import build_offline_tokenizer

    tokenizer = build_offline_tokenizer(corpus(), vocab_size=300)
    if not with_semantic_tokens:
        from tokenizers import Tokenizer, models, pre_tokenizers
        from transformers import PreTrainedTokenizerFast

        bare = Tokenizer(models.WordLevel({"<|pad|>": 0, "<|end|>": 1, "a": 2}, unk_token="a"))
        bare.pre_tokenizer = pre_tokenizers.Whitespace()
        tokenizer = PreTrainedTokenizerFast(tokenizer_object=bare, pad_token="<|pad|>", eos_token="<|end|>")
    model = random_model(PRESETS["tiny"], tokenizer, TINY_ARCHITECTURE | architecture, seed=0)
    path.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(path)
    tokenizer.save_pretrained(path)
    write_metadata(path, encoding, "tiny")
    return path


def tiny_dataset(path: Path, samples: int = 48, encoding: str = "compact") -> Path:
    from alphaspace.dataset import GenerateConfig, generate

    config = GenerateConfig(samples=samples, encoding=encoding, shard_size=samples, validation_fraction=0.1)
    generate(config, path, workers=1, progress=False)
    return path
