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

from alphaspace.errors import CheckpointError
from alphaspace.tokens import SEMANTIC_TOKENS

METADATA_FILE = "alphaspace.json"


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
            "rope_theta": 1000000.0,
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
            "rope_theta": 1000000.0,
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
    induction_circuit(model, seed)
    return model


def induction_circuit(model: Any, seed: int = 0, match: float = 4.0, sharpness: float = 7.0) -> bool:
    """Start a random model with a working induction circuit; returns whether it was set.

    Reading a named object's cell and height off the scene is copying what followed its name there,
    which a transformer does with two layers of heads: the first moves each token's predecessors to
    its position, the second matches the current context against them and copies the token found.
    From random weights that circuit forms only after far more steps than a CPU budget allows (the
    model then guesses cells from the whole scene), so it is written in at the start:

    * the token embeddings leave the last ``head_dim`` dimensions of the residual stream empty;
    * in layer 0, head 0 attends one token back and head ``group`` (the next key/value group) two
      back (zero query and key weights; biases that make the rotary score peak at that distance,
      ``sharpness`` setting how sharply); each writes a projection of that token into its half of the
      empty dimensions. Layer 0's other heads and its MLP start with zero output;
    * layer 1, head 0 scores a position by two matches: the current token against the token one
      before it, and the current token's predecessor against the token two before it, each on slowly
      turning rotary pairs (so the match holds at any distance). The position that follows the same
      *pair* of tokens wins (``<|cube|><|red|>`` finds the red cube's cell, not any cube's), and the
      head copies its token to the output (tied embeddings turn it into that token's logit).

    At initialisation the model predicts ~95% of a repeated random sequence (a plain random one: 0%).
    Everything stays trainable. Needs 2 layers, 2 key/value heads, query/key biases (Qwen2 has them)
    and a head dimension of at most a quarter of the hidden size.
    """
    import torch

    config = model.config
    heads, kv_heads, width = config.num_attention_heads, config.num_key_value_heads, config.hidden_size
    head_dim = getattr(config, "head_dim", None) or width // heads
    layers = model.model.layers
    if len(layers) < 2 or kv_heads < 2 or layers[0].self_attn.q_proj.bias is None or 4 * head_dim > width:
        return False
    half = head_dim // 2
    parameters = getattr(config, "rope_parameters", None) or {}
    theta = parameters.get("rope_theta", getattr(config, "rope_theta", 10000.0))
    frequencies = theta ** (-torch.arange(half, dtype=torch.float32) / half)
    slow = [f for f in range(half) if float(frequencies[f]) < 0.004]  # < 0.5 rad over 128 tokens
    if len(slow) < 2:
        return False
    # The slow pairs, split between the two matches.
    split = len(slow) // 2
    match_dims = [part + [f + half for f in part] for part in (slow[:split], slow[split:])]
    tokens = width - head_dim  # the token embedding's dimensions; the rest carry the two predecessors
    written = half  # dimensions each predecessor gets
    if max(len(dims) for dims in match_dims) > written:
        return False
    group = heads // kv_heads
    generator = torch.Generator().manual_seed(seed + 1)

    def orthonormal(rows: int, cols: int) -> Any:
        q, _ = torch.linalg.qr(torch.randn(cols, rows, generator=generator))
        return q.T[:rows].contiguous()

    embed = model.model.embed_tokens.weight
    first, second = layers[0].self_attn, layers[1].self_attn
    read = orthonormal(written, tokens)  # one projection of a token, used by every part of the circuit
    fast = min(6, half)
    with torch.no_grad():
        embed[:, tokens:] = 0.0
        scale = float(embed[:, :tokens].std()) * (tokens / written) ** 0.5
        first.o_proj.weight.zero_()
        layers[0].mlp.down_proj.weight.zero_()
        for kv_head, offset in enumerate((1, 2)):
            rows = slice(kv_head * head_dim, (kv_head + 1) * head_dim)
            key_bias = torch.zeros(head_dim)
            key_bias[:fast] = sharpness * torch.cos(frequencies[:fast] * offset)
            key_bias[half : half + fast] = sharpness * torch.sin(frequencies[:fast] * offset)
            query_bias = torch.zeros(head_dim)
            query_bias[:fast] = sharpness
            first.k_proj.weight[rows] = 0.0
            first.k_proj.bias[rows] = key_bias
            for h in range(kv_head * group, (kv_head + 1) * group):
                q_rows = slice(h * head_dim, (h + 1) * head_dim)
                first.q_proj.weight[q_rows] = 0.0
                first.q_proj.bias[q_rows] = query_bias
            first.v_proj.weight[rows] = 0.0
            first.v_proj.weight[kv_head * head_dim : kv_head * head_dim + written, :tokens] = read
            first.v_proj.bias[rows] = 0.0
            # The first query head of the group writes the token into its free dimensions.
            target = tokens + kv_head * written
            column = kv_head * group * head_dim
            first.o_proj.weight[target : target + written, column : column + written] = torch.eye(written) * scale
        # Layer 1, head 0: the two matches, then copy.
        previous, before = slice(tokens, tokens + written), slice(tokens + written, tokens + 2 * written)
        query = torch.zeros(head_dim, width)
        key = torch.zeros(head_dim, width)
        ones, twos = match_dims
        query[ones, :tokens] = read[: len(ones)] * match  # the current token ...
        key[ones, previous] = torch.eye(written)[: len(ones)] * match  # ... against the one before
        query[twos, previous] = torch.eye(written)[: len(twos)] * match  # its predecessor ...
        key[twos, before] = torch.eye(written)[: len(twos)] * match  # ... against the one two before
        head = slice(0, head_dim)
        second.k_proj.weight[head] = key
        second.k_proj.bias[head] = 0.0
        for h in range(group):
            q_rows = slice(h * head_dim, (h + 1) * head_dim)
            second.q_proj.weight[q_rows] = query
            second.q_proj.bias[q_rows] = 0.0
        copy = orthonormal(head_dim, tokens)
        second.v_proj.weight[head] = 0.0
        second.v_proj.weight[head, :tokens] = copy
        second.v_proj.bias[head] = 0.0
        second.o_proj.weight[:, head] = 0.0
        second.o_proj.weight[:tokens, head] = copy.T
    return True


def number_features(value: int, width: int, scale: float) -> Any:
    """The embedding a whole number starts with: sines and cosines of ``value`` over ``width // 2``
    periods, exactly 4 and 2 (a cell's local index is a coordinate mod 4) then 3 to 500 on a log scale."""
    import math

    import torch

    half = width // 2
    periods = torch.cat([torch.tensor([4.0, 2.0]), torch.logspace(math.log10(3.0), math.log10(500.0), half - 2)])
    angles = 2 * math.pi * value / periods
    features = torch.zeros(width)
    features[: 2 * half] = torch.cat([angles.sin(), angles.cos()]) * scale * math.sqrt(2.0)
    return features


def structure_embeddings(model: Any, tokenizer: Any, seed: int = 0) -> int:
    """Give a random model's semantic tokens embeddings that reflect what they name; returns the rows set.

    A whole number (the offline tokenizer's ``0``-``120``) starts as sinusoids of its value
    (:func:`number_features`), so numbers lie on a curve the model can count and add along. A coarse
    cell ``<|r-c|>`` starts as ``(N(r) A + N(c) B) / sqrt(2)``: the features of its row and column
    numbers under two fixed random rotations ``A`` and ``B`` (a second pair for local cells). Cells
    that share a row then look alike, and a cell is a linear function of the two numbers it is
    written from: composing ``<|r-c|>`` from ``r`` and ``c`` (a move target given as coordinates only,
    as in the desk prompt) is one linear map, not 625 facts (measured with prompt format 1, whose move
    reasoning composed cells: 159 against 54 of 300 moves in physics).
    Pretrained models keep mean-initialised rows.
    """
    import math

    import torch

    from alphaspace.train.tokenizer import NUMBER_TOKENS
    from alphaspace.world import COARSE_SIZE, LOCAL_SIZE

    vocab = tokenizer.get_vocab()
    weight = model.get_input_embeddings().weight
    width = weight.shape[1]
    scale = float(getattr(model.config, "initializer_range", 0.02))
    generator = torch.Generator().manual_seed(seed)
    features = [number_features(n, width, scale) for n in range(len(NUMBER_TOKENS))]  # 0-120, cells reuse 0-24
    rows_set = 0

    def rotation() -> Any:
        q, _ = torch.linalg.qr(torch.randn(width, width, generator=generator))
        return q

    def grid(size: int, name: str) -> None:
        nonlocal rows_set
        row_map, column_map = rotation(), rotation()
        for r in range(size):
            for c in range(size):
                token_id = vocab.get(name.format(r=r, c=c))
                if token_id is not None and token_id < weight.shape[0]:
                    weight[token_id] = (features[r] @ row_map + features[c] @ column_map) / math.sqrt(2.0)
                    rows_set += 1

    with torch.no_grad():
        grid(COARSE_SIZE, "<|{r}-{c}|>")
        grid(LOCAL_SIZE, "<|local-{r}-{c}|>")
        for value, number in enumerate(NUMBER_TOKENS):
            token_id = vocab.get(number)
            if token_id is not None and token_id < weight.shape[0]:
                weight[token_id] = features[value]
                rows_set += 1
    return rows_set


def read_metadata(checkpoint: Path | str) -> dict[str, Any]:
    path = Path(checkpoint) / METADATA_FILE
    if not path.is_file():
        return {}
    return json.loads(path.read_text())


def write_metadata(checkpoint: Path | str, encoding: str, model: str, extra: dict[str, Any] | None = None) -> None:
    from alphaspace.tokens import FORMAT_VERSION

    data = {"format_version": FORMAT_VERSION, "encoding": encoding, "model": model, **(extra or {})}
    (Path(checkpoint) / METADATA_FILE).write_text(json.dumps(data, indent=2))


def check_semantic_tokens(tokenizer: Any, where: str) -> None:
    missing = missing_semantic_tokens(tokenizer)
    if missing:
        raise CheckpointError(
            f"{where} lacks {len(missing)} of the {len(SEMANTIC_TOKENS)} semantic tokens (e.g. {missing[0]}); "
            "train from it with add_semantic_tokens: true, or use a checkpoint trained by alphaspace"
        )
