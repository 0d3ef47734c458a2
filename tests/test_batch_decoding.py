"""On one torch thread a batch's caches drop the rows that are done (``Qwen2Decoder._generate_batch``):
attention for the live rows alone gives the same logits bit for bit, so a batch answers as one that
keeps every row."""

import random

import pytest
import torch

from alphaspace.decoding import Qwen2Decoder
from alphaspace.policies import ModelPolicy
from train_helpers import episodes, tiny_checkpoint


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("model") / "tiny")


@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_attention_for_the_live_rows_gives_the_same_logits_and_caches(checkpoint, one_thread):
    from transformers import AutoModelForCausalLM

    model = AutoModelForCausalLM.from_pretrained(checkpoint).eval()
    decoder = Qwen2Decoder(model)
    decoder._rotary(1024)
    rng, generator = random.Random(0), torch.Generator().manual_seed(0)
    batch = 12
    with torch.inference_mode():
        for _ in range(40):
            width, column = rng.choice([1, 2, 5, 9, 14]), rng.choice([20, 300, 511, 513, 900])
            shape = (batch, decoder.kv_heads, column + width + 3, decoder.head_dim)
            caches = [
                (torch.randn(shape, generator=generator), torch.randn(shape, generator=generator))
                for _ in decoder.layers
            ]
            key_valid = torch.rand(batch, shape[2], generator=generator) > 0.5
            ids = torch.randint(0, model.config.vocab_size, (batch, width), generator=generator)
            positions = torch.randint(0, 1000, (batch, width), generator=generator)
            live = sorted(rng.sample(range(batch), rng.randint(1, batch - 1)))
            select = torch.tensor([(row, k) for row in live for k in range(rng.randrange(width), width)])
            rows = torch.tensor(live)
            every = [(k.clone(), v.clone()) for k, v in caches]
            held = [(k[rows].clone(), v[rows].clone()) for k, v in caches]
            expected = decoder._forward(ids, positions, column, key_valid, every, select=select)
            got = decoder._forward(ids, positions, column, key_valid, held, select=select, live=rows)
            assert torch.equal(got, expected), (width, column, live)
            for (k, v), (held_k, held_v) in zip(every, held, strict=True):
                assert torch.equal(k[rows], held_k) and torch.equal(v[rows], held_v)


def test_a_batch_that_drops_its_done_rows_answers_as_one_that_keeps_them(checkpoint, one_thread):
    policy = ModelPolicy(checkpoint, max_new_tokens=1000)
    decoder = policy.decoder
    batch = episodes(8, seed=7)
    prompts = [policy.prompt_ids(scene, task) for scene, task in batch]
    grammars = [policy.grammar_for(scene, task) for scene, task in batch]
    limits = [40 + 30 * k for k in range(len(batch))]  # rows end at different steps
    dropped_at = []
    forward = decoder._forward

    def recording(*args, **kwargs):
        dropped_at.append(kwargs.get("live") is not None)
        return forward(*args, **kwargs)

    decoder._forward = recording
    dropped = decoder.generate(prompts, limits, policy.eos_ids, policy.pad_id, grammars)
    assert any(dropped_at)  # the caches did drop rows
    decoder.drop_done = False
    kept = decoder.generate(prompts, limits, policy.eos_ids, policy.pad_id, grammars)
    assert dropped == kept
    assert len({len(answer) for answer in kept}) > 2
