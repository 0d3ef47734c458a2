import random

import pytest

from alphaspace.decoding import AnswerGrammar
from alphaspace.runtime import configure_process
from alphaspace.tasks import sample_episode
from alphaspace.train.tokenizer import build_offline_tokenizer
from alphaspace.world import get_profile
from train_helpers import corpus

configure_process()  # the process defaults the CLI sets (alphaspace.runtime)


@pytest.fixture(scope="module")
def tokenizer():
    """A small offline tokenizer with the semantic vocabulary (grammar and decoding tests)."""
    return build_offline_tokenizer(corpus(), vocab_size=300)


@pytest.fixture(scope="module")
def grammar(tokenizer):
    """The plain answer grammar over ``tokenizer``, with room for any reasoning."""
    return AnswerGrammar(tokenizer, reasoning_budget=4000)


@pytest.fixture
def episodes():
    """A few (scene, task) pairs of every kind on both profiles."""
    rng = random.Random(1234)
    return [
        sample_episode(rng, kind, get_profile(profile), unique=unique)
        for profile in ("paper", "default")
        for kind in ("place", "stack", "move")
        for unique in (False, True)
        for _ in range(5)
    ]
