"""Model presets, the semantic vocabulary on any tokenizer, and checkpoint metadata.

* ``tiny`` and ``small``: Qwen2-architecture models initialised at random, for the CPU.
* ``paper``: ``deepseek-ai/DeepSeek-R1-Distill-Qwen-1.5B`` from the Hub (a machine that can reach it).

Anything else given as ``model`` is a Hub id or a local checkpoint folder, loaded as pretrained.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from alphaspace.errors import AlphaSpaceError
from alphaspace.tokens import SEMANTIC_TOKENS

METADATA_FILE = "alphaspace.json"
FORMAT_VERSION = 1


class CheckpointError(AlphaSpaceError, ValueError):
    """A checkpoint or tokenizer that cannot be used as asked (no semantic tokens, another encoding, ...)."""


@dataclass(frozen=True)
class ModelPreset:
    name: str
    hub_id: str = ""  # pretrained presets
    architecture: dict[str, Any] = field(default_factory=dict)  # random presets: Qwen2Config fields

    @property
    def pretrained(self) -> bool:
        return bool(self.hub_id)


PRESETS: dict[str, ModelPreset] = {
    "tiny": ModelPreset(
        "tiny",
        architecture={
            "hidden_size": 128,
            "intermediate_size": 512,
            "num_hidden_layers": 3,
            "num_attention_heads": 4,
            "num_key_value_heads": 4,
            "max_position_embeddings": 1024,
        },
    ),
    "small": ModelPreset(
        "small",
        architecture={
            "hidden_size": 384,
            "intermediate_size": 1024,
            "num_hidden_layers": 6,
            "num_attention_heads": 6,
            "num_key_value_heads": 2,
            "max_position_embeddings": 4096,
        },
    ),
    "paper": ModelPreset("paper", hub_id="deepseek-ai/DeepSeek-R1-Distill-Qwen-1.5B"),
}


def missing_semantic_tokens(tokenizer: Any) -> list[str]:
    """Semantic tokens that ``tokenizer`` does not encode as one normal (non-special) token."""
    vocab = tokenizer.get_vocab()
    special = set(tokenizer.all_special_tokens)
    missing = []
    for token in SEMANTIC_TOKENS:
        if token not in vocab or token in special:
            missing.append(token)
    return missing


def extend_tokenizer(tokenizer: Any) -> int:
    """Add the semantic vocabulary as normal tokens (kept by ``skip_special_tokens`` decoding);
    returns how many were new."""
    return int(tokenizer.add_tokens(missing_semantic_tokens(tokenizer)))


def resize_embeddings(model: Any, tokenizer: Any, pretrained: bool) -> None:
    """Grow the embeddings to the tokenizer: new rows from the mean of the old ones for a pretrained
    model (they start as 'some token'), plain random rows for a random one (mean rows slow learning)."""
    current = model.get_input_embeddings().weight.shape[0]
    if current < len(tokenizer):
        model.resize_token_embeddings(len(tokenizer), mean_resizing=pretrained)


def random_model(preset: ModelPreset, tokenizer: Any, overrides: dict[str, Any] | None = None, seed: int = 0) -> Any:
    """A Qwen2 model of the preset's shape, initialised at random, sized to ``tokenizer``."""
    import torch
    from transformers import Qwen2Config, Qwen2ForCausalLM

    architecture = {**preset.architecture, **(overrides or {})}
    try:
        config = Qwen2Config(
            vocab_size=len(tokenizer),
            tie_word_embeddings=True,
            bos_token_id=tokenizer.bos_token_id,
            eos_token_id=tokenizer.eos_token_id,
            pad_token_id=tokenizer.pad_token_id,
            **architecture,
        )
    except TypeError as error:
        raise CheckpointError(f"model_overrides: {error}") from None
    torch.manual_seed(seed)
    model = Qwen2ForCausalLM(config)
    structure_embeddings(model, tokenizer, seed)
    return model


def structure_embeddings(model: Any, tokenizer: Any, seed: int = 0) -> int:
    """Give a random model's semantic tokens embeddings that reflect what they name; returns the rows set.

    A coarse cell ``<|r-c|>`` starts as a row vector plus a column vector, a local cell likewise, and a
    whole number (the offline tokenizer's ``0``-``120``) as sinusoids of its value. Cells that share a
    row then look alike, so what the model learns about one transfers to its neighbours, and numbers
    start on a line the model can add along. (Pretrained models keep mean-initialised rows.)
    """
    import math

    import torch

    from alphaspace.world import COARSE_SIZE, LOCAL_SIZE

    vocab = tokenizer.get_vocab()
    weight = model.get_input_embeddings().weight
    width = weight.shape[1]
    scale = float(getattr(model.config, "initializer_range", 0.02))
    generator = torch.Generator().manual_seed(seed)
    rows_set = 0

    def grid(size: int, name: str) -> None:
        nonlocal rows_set
        rows = torch.randn(size, width, generator=generator) * scale
        cols = torch.randn(size, width, generator=generator) * scale
        for r in range(size):
            for c in range(size):
                token_id = vocab.get(name.format(r=r, c=c))
                if token_id is not None and token_id < weight.shape[0]:
                    weight[token_id] = (rows[r] + cols[c]) / math.sqrt(2.0)
                    rows_set += 1

    numbers = [(n, vocab[str(n)]) for n in range(121) if str(n) in vocab]
    with torch.no_grad():
        grid(COARSE_SIZE, "<|{r}-{c}|>")
        grid(LOCAL_SIZE, "<|local-{r}-{c}|>")
        if numbers:
            half = width // 2
            periods = torch.logspace(math.log10(3.0), math.log10(500.0), half)
            for value, token_id in numbers:
                angles = 2 * math.pi * value / periods
                features = torch.cat([angles.sin(), angles.cos()]) * scale * math.sqrt(2.0)
                weight[token_id, : 2 * half] = features
                rows_set += 1
    return rows_set


def read_metadata(checkpoint: Path | str) -> dict[str, Any]:
    path = Path(checkpoint) / METADATA_FILE
    if not path.is_file():
        return {}
    return json.loads(path.read_text())


def write_metadata(checkpoint: Path | str, encoding: str, model: str, extra: dict[str, Any] | None = None) -> None:
    data = {"format_version": FORMAT_VERSION, "encoding": encoding, "model": model, **(extra or {})}
    (Path(checkpoint) / METADATA_FILE).write_text(json.dumps(data, indent=2))


def check_semantic_tokens(tokenizer: Any, where: str) -> None:
    missing = missing_semantic_tokens(tokenizer)
    if missing:
        raise CheckpointError(
            f"{where} lacks {len(missing)} of the {len(SEMANTIC_TOKENS)} semantic tokens (e.g. {missing[0]}); "
            "train from it with add_semantic_tokens: true, or use a checkpoint trained by alphaspace"
        )
