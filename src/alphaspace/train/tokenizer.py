"""Tokenizers: an offline one built from the corpus for CPU work, and any Hugging Face tokenizer
extended with the semantic vocabulary.

The semantic tokens are *normal* added tokens (never special ones), so decoding with
``skip_special_tokens=True`` keeps them. Both kinds get a chat template whose assistant span is
wrapped in ``{% generation %}`` so that assistant-only loss works, the end token included.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from tokenizers import Regex, Tokenizer, decoders, models, pre_tokenizers, trainers
from transformers import PreTrainedTokenizerBase, PreTrainedTokenizerFast

from alphaspace.errors import TokenizerError
from alphaspace.tasks.references import RELATIONS
from alphaspace.tokens import SEMANTIC_TOKENS
from alphaspace.world import COLORS, SHAPES

USER_TOKEN = "<|user|>"
ASSISTANT_TOKEN = "<|assistant|>"
END_TOKEN = "<|end|>"
PAD_TOKEN = "<|pad|>"
UNKNOWN_TOKEN = "<|unk|>"
OFFLINE_SPECIAL_TOKENS = [PAD_TOKEN, END_TOKEN, USER_TOKEN, ASSISTANT_TOKEN, UNKNOWN_TOKEN]
# Whole numbers are single tokens: coordinates, heights and the sums in the reasoning then cost one
# token each, and a small model adds numbers instead of digit strings.
NUMBER_TOKENS = [str(n) for n in range(121)]
# The words that name objects, each with its leading space, as pre-tokens of their own: colours and
# shapes, and the relative references' words ("the left cube", "the tallest object", "the red one").
# Every phrase then opens with " the" and one word token, so the token that decides a phrase has the
# sentence's frame word ("onto the", "and the") two tokens back, whichever way the phrase names its
# object; without the reference words, "the left cube" was " the", " ", "left", and both phrases of
# "the left cube onto the right star" opened with the same two tokens.
NAME_WORDS = (*COLORS, *SHAPES, *RELATIONS, "object", "one")
OBJECT_WORDS = r" ?\b(?:" + "|".join(sorted(NAME_WORDS, key=len, reverse=True)) + r")\b"

# The offline tokenizer's template: one user turn, one assistant turn ended by END_TOKEN.
OFFLINE_CHAT_TEMPLATE = (
    "{%- for message in messages -%}"
    "{%- if message['role'] == 'assistant' -%}"
    "<|assistant|>{% generation %}{{ message['content'] }}<|end|>{% endgeneration %}"
    "{%- else -%}"
    "<|user|>{{ message['content'] }}"
    "{%- endif -%}"
    "{%- endfor -%}"
    "{%- if add_generation_prompt -%}<|assistant|>{%- endif -%}"
)


def load_tokenizer(path: str | Path) -> PreTrainedTokenizerBase:
    """The tokenizer saved at ``path`` (a folder or a Hub id), exactly as it was saved.

    ``AutoTokenizer`` picks the class from the folder's model config when there is one: for a Qwen2
    checkpoint it rebuilds a Qwen2 tokenizer with Qwen2's own pre-tokenizer around our vocabulary, which
    tokenizes our corpus differently from training. A tokenizer saved as a plain ``tokenizers`` one is
    therefore loaded as such.
    """
    from transformers import AutoTokenizer

    config_path = Path(path) / "tokenizer_config.json"
    if config_path.is_file():
        saved_class = json.loads(config_path.read_text()).get("tokenizer_class")
        if saved_class in ("TokenizersBackend", "PreTrainedTokenizerFast"):
            return PreTrainedTokenizerFast.from_pretrained(str(path))
    return AutoTokenizer.from_pretrained(str(path))


def build_offline_tokenizer(texts: Iterable[str], vocab_size: int = 1024) -> PreTrainedTokenizerFast:
    """A byte-level BPE tokenizer trained on ``texts``, with the semantic vocabulary, whole numbers
    0-120 as added tokens and a chat template that marks the assistant span.

    Text is not split at spaces, so the corpus' fixed phrases ("Release Z = ") become a few tokens
    each; digit runs and the words that name objects (``NAME_WORDS``: colours, shapes, relative
    references, with their leading space) are cut out, so that numbers never merge with words and
    "the red cube" or "the left cube" in any instruction is " the" and the same two word tokens.
    ``vocab_size`` counts the BPE part (the byte alphabet and merges); the added tokens come on top.
    """
    minimum = 256 + len(OFFLINE_SPECIAL_TOKENS)
    if vocab_size < minimum:
        raise TokenizerError(f"vocab_size must be at least {minimum} (the byte alphabet), got {vocab_size}")
    tokenizer = Tokenizer(models.BPE(unk_token=None))
    tokenizer.pre_tokenizer = pre_tokenizers.Sequence(
        [
            pre_tokenizers.Split(Regex(OBJECT_WORDS), behavior="isolated"),
            pre_tokenizers.Split(Regex(r"\d+"), behavior="isolated"),
            pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False),
        ]
    )
    tokenizer.decoder = decoders.ByteLevel()
    # The semantic and number tokens are added before training so the BPE never spends merges on them.
    tokenizer.add_special_tokens(OFFLINE_SPECIAL_TOKENS)
    tokenizer.add_tokens([*SEMANTIC_TOKENS, *NUMBER_TOKENS])
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        min_frequency=2,
        show_progress=False,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        special_tokens=OFFLINE_SPECIAL_TOKENS,
    )
    tokenizer.train_from_iterator(texts, trainer=trainer)
    wrapped = PreTrainedTokenizerFast(
        tokenizer_object=tokenizer,
        pad_token=PAD_TOKEN,
        eos_token=END_TOKEN,
        unk_token=None,
        model_max_length=4096,
    )
    wrapped.chat_template = OFFLINE_CHAT_TEMPLATE
    return wrapped
