"""``bench/bench_serve.py --compare`` without vLLM: its vLLM-alone client asks a fake vLLM server
(``test_vllm.fake_vllm``: vLLM's endpoints, our own decoder behind them) and must give our server's
answers, with the Lark grammar in every request; its table's ratio is ours / vLLM alone."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from alphaspace.errors import PolicyError
from alphaspace.policies import ModelPolicy
from alphaspace.serve import ServeSettings, create_app
from test_vllm import CONTEXT, MAX_NEW_TOKENS, Threaded, fake_vllm
from train_helpers import episodes, tiny_checkpoint

BENCH = Path(__file__).resolve().parents[1] / "bench" / "bench_serve.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_serve", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """The checkpoint, our server on it, and a fake vLLM in front of that server."""
    checkpoint = tiny_checkpoint(tmp_path_factory.mktemp("model") / "tiny", max_position_embeddings=CONTEXT)
    policy = ModelPolicy(checkpoint, max_new_tokens=MAX_NEW_TOKENS)
    decoder = Threaded(create_app(policy, ServeSettings(model_name="tiny")))
    vllm = Threaded(fake_vllm(policy.tokenizer, "tiny", decoder))
    yield checkpoint, decoder, vllm
    vllm.stop()
    decoder.stop()


def test_the_vllm_alone_client_gives_our_servers_answers(bench, served):
    checkpoint, decoder, vllm = served
    batch = episodes(4, seed=31)
    lark = bench.LarkClient(str(checkpoint), f"{vllm.base}/v1")
    try:
        vllm.app.state.asked.clear()
        alone = bench.AskPolicy("alone", lark.ask, concurrency=4).answer_batch(batch)
    finally:
        lark.close()
    ours = bench.chat_client(decoder.port, "compact")
    assert alone == [ours(scene, task.instruction) for scene, task in batch]
    assert len(vllm.app.state.asked) == len(batch)
    assert all(body["structured_outputs"]["grammar"].startswith("%llguidance") for body in vllm.app.state.asked)


def test_a_failed_request_is_the_episodes_api_error(bench):
    def refused(scene, instruction):
        raise ConnectionRefusedError("nothing listens")

    (answer,) = bench.AskPolicy("gone", refused, concurrency=1).answer_batch(episodes(1))
    assert isinstance(answer, PolicyError) and answer.kind == "api-error" and "nothing listens" in str(answer)


def test_the_table_gives_ours_over_vllm_alone_per_level(bench):
    def level(clients, plans_per_s):
        return {"clients": clients, "plans_per_s": plans_per_s, "p50_ms": 1234.0, "p99_ms": 2345.0, "errors": 1}

    success = [{"suite": "eb-spatial-24", "judge": "physics", "episodes": 24, "successes": 23, "success_rate": 23 / 24,
                "lost": {"format": 1}}]  # fmt: skip
    found = {
        "ours": {"success": success, "levels": [level(1, 6.0), level(8, 9.0)]},
        "vllm": {"success": success, "levels": [level(1, 2.0)]},
    }
    lines = bench.compare_tables(found, [1, 8]).splitlines()
    assert lines[2] == "| ours | 23/24 (95.8%), 1 lost (format 1) |"
    assert lines[-2] == "| 1 | 6.0 | 1,234 / 2,345 | 1 | 2.0 | 1,234 / 2,345 | 1 | 3.00× |"
    assert lines[-1] == "| 8 | 9.0 | 1,234 / 2,345 | 1 | – | – | – | – |"
