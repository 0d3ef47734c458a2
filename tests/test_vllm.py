"""``serve --vllm-base`` (``serve.engines.VLLMEngine``): its request path and its start-up check
against a fake vLLM server (vLLM's ``/tokenize`` and its context check, our own server decoding behind
them), and, where ``.venv-vllm`` is built (``make vllm-env``), against a real vLLM server on a small
checkpoint: the local decoder's answers on ``eb-spatial-24``, episode for episode."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from alphaspace import tokens
from alphaspace.errors import EngineError, RequestError
from alphaspace.policies import ChatAPIPolicy, ModelPolicy
from alphaspace.policies.model import steps_reserve
from alphaspace.serve import ServeSettings, create_app
from alphaspace.serve.engines import LocalEngine, VLLMEngine
from test_serve import Threaded as Served
from test_serve import free_port
from train_helpers import episodes, tiny_checkpoint

REPO = Path(__file__).resolve().parents[1]
VLLM_VENV = REPO / ".venv-vllm"
CONTEXT = 1024  # the tiny checkpoint's; the engine asks for 1536 new tokens, as `alphaspace serve` does
MAX_NEW_TOKENS = 1536


class Threaded(Served):
    """An ASGI app on uvicorn in a thread of this process (``test_serve.Threaded``), posted to with
    urllib."""

    def post(self, path: str, body: dict) -> tuple[int, dict]:
        asked = urllib.request.Request(
            self.base + path, json.dumps(body).encode(), {"Content-Type": "application/json"}
        )
        try:
            with urllib.request.urlopen(asked, timeout=300) as reply:
                return reply.status, json.loads(reply.read())
        except urllib.error.HTTPError as error:
            return error.code, json.loads(error.read())


def fake_vllm(tokenizer, model: str, decoder: Threaded | None, context: int = CONTEXT):
    """A FastAPI app answering what ``VLLMEngine`` asks of vLLM's OpenAI server as vLLM answers it:
    ``/tokenize`` with the tokenizer vLLM loaded and its ``max_model_len``, a 404 for another model's
    name, and ``/v1/completions`` refused (400) where the prompt and ``max_tokens`` overrun the context,
    else decoded by ``decoder`` (our own server, which applies our grammar, not the Lark one). The
    completion requests it was sent are kept in ``app.state.asked``."""
    app = FastAPI()
    app.state.asked = []

    def unknown(name: str) -> JSONResponse:
        return JSONResponse({"error": {"message": f"The model `{name}` does not exist.", "code": 404}}, 404)

    @app.post("/tokenize")
    async def tokenize(request: Request):
        body = await request.json()
        if body.get("model") not in (None, model):
            return unknown(body["model"])
        ids = tokenizer(body["prompt"], add_special_tokens=body.get("add_special_tokens", True))["input_ids"]
        return {"count": len(ids), "max_model_len": context, "tokens": ids, "token_strs": None}

    @app.post("/v1/completions")
    async def completions(request: Request):
        body = await request.json()
        app.state.asked.append(body)
        if body.get("model") != model:
            return unknown(body.get("model"))
        prompt = len(tokenizer(body["prompt"])["input_ids"])
        if prompt + body["max_tokens"] > context:
            message = f"max_tokens {body['max_tokens']} and {prompt} prompt tokens exceed the context {context}"
            return JSONResponse({"error": {"message": message, "code": 400}}, 400)
        status, reply = await asyncio.to_thread(decoder.post, "/v1/completions", body)
        return JSONResponse(reply, status)

    return app


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("model") / "tiny", max_position_embeddings=CONTEXT)


@pytest.fixture(scope="module")
def policy(checkpoint):
    return ModelPolicy(checkpoint, max_new_tokens=MAX_NEW_TOKENS)


@pytest.fixture(scope="module")
def decoder(policy):
    """Our own server on the checkpoint: the local decoder's answers, and vLLM's decoding in the fake."""
    running = Threaded(create_app(policy, ServeSettings(model_name="tiny")))
    yield running
    running.stop()


@pytest.fixture(scope="module")
def vllm(policy, decoder):
    running = Threaded(fake_vllm(policy.tokenizer, "tiny", decoder))
    yield running
    running.stop()


def test_the_engine_sends_the_prompt_the_lark_grammar_and_a_limit_the_context_holds(checkpoint, policy, decoder, vllm):
    """The same answers as the local server, with a 1536-token budget on a 1024-token model: every
    request asks for the context left after its prompt (vLLM refuses more with a 400)."""
    from alphaspace.decoding.lark import grounded_lark
    from alphaspace.policies.model import render_prompt
    from alphaspace.serve.app import read_prompt

    engine = VLLMEngine(checkpoint, f"{vllm.base}/v1", "tiny", max_new_tokens=MAX_NEW_TOKENS)
    assert engine.context == CONTEXT
    front = Threaded(create_app(None, ServeSettings(model_name="big"), engine))
    try:
        batch = episodes(4, seed=31)
        through_vllm = ChatAPIPolicy("big", api_base=f"{front.base}/v1", encoding="compact", prompt_style="model")
        local = ChatAPIPolicy("tiny", api_base=f"{decoder.base}/v1", encoding="compact", prompt_style="model")
        vllm.app.state.asked.clear()
        assert through_vllm.answer_batch(batch) == local.answer_batch(batch)
        asked = {body["prompt"]: body for body in vllm.app.state.asked}
        assert len(asked) == len(batch)
        for scene, task in batch:
            prompt = tokens.encode_prompt(scene, task.instruction, "compact")
            ids = policy.chat_prompt_ids(prompt)
            body = asked[render_prompt(policy.tokenizer, prompt)]  # the checkpoint's template has no prefill
            assert body["max_tokens"] == CONTEXT - len(ids)
            read, instruction, _ = read_prompt(prompt)  # the scene as the server reads it from the prompt
            lines, point = tokens.scene_lines(read), tokens.named_point_line(instruction)
            budget = MAX_NEW_TOKENS - steps_reserve()  # the local engine's reasoning budget
            lark = grounded_lark(policy.tokenizer, lines, point, instruction, reasoning_budget=budget)
            assert body["structured_outputs"] == {"grammar": lark}
        scene, task = batch[0]
        front.post("/v1/plan", {"scene": scene.to_dict(), "instruction": task.instruction, "max_tokens": 9})
        assert vllm.app.state.asked[-1]["max_tokens"] == 9  # a client's smaller limit stands
    finally:
        front.stop()


def test_the_limit_is_the_context_left_after_the_prompt(checkpoint, policy):
    engine = VLLMEngine(checkpoint, "http://127.0.0.1:9/v1", "tiny", max_new_tokens=MAX_NEW_TOKENS, check=False)
    scene, task = episodes(1, seed=5)[0]
    prompt = tokens.encode_prompt(scene, task.instruction, "compact")
    used = len(policy.chat_prompt_ids(prompt))
    assert engine.request(prompt, scene, task.instruction, False)[2] == CONTEXT - used
    assert engine.request(prompt, scene, task.instruction, False, max_tokens=50)[2] == 50
    engine.context = used  # no room left for an answer
    with pytest.raises(RequestError, match=f"the prompt is {used} tokens"):
        engine.request(prompt, scene, task.instruction, False)


def test_the_start_up_check_refuses_another_tokenizer_model_or_no_server(checkpoint, policy, decoder):
    from transformers import AutoTokenizer

    # What vLLM loads from a Qwen2 checkpoint's folder: Qwen2's tokenizer around our vocabulary.
    qwen2 = AutoTokenizer.from_pretrained(str(checkpoint))
    wrong = Threaded(fake_vllm(qwen2, "tiny", decoder))
    try:
        with pytest.raises(EngineError, match=r"another tokenizer.*--tokenizer") as refused:
            VLLMEngine(checkpoint, f"{wrong.base}/v1", "tiny")
        assert f"make vllm CHECKPOINT={checkpoint}" in str(refused.value)
    finally:
        wrong.stop()
    shorter = Threaded(fake_vllm(policy.tokenizer, "tiny", decoder, context=512))
    try:
        with pytest.raises(EngineError, match=r"model 'other'.*--vllm-model"):
            VLLMEngine(checkpoint, f"{shorter.base}/v1", "other")
        assert VLLMEngine(checkpoint, f"{shorter.base}/v1/", "tiny").context == 512  # vLLM's --max-model-len
    finally:
        shorter.stop()
    with pytest.raises(EngineError, match=r"no vLLM server answers at http://127\.0\.0\.1:9"):
        VLLMEngine(checkpoint, "http://127.0.0.1:9/v1", "tiny")  # nothing listens there


def test_a_vllm_server_gone_after_start_up_gives_a_502(checkpoint, policy, decoder):
    gone = Threaded(fake_vllm(policy.tokenizer, "tiny", decoder))
    engine = VLLMEngine(checkpoint, f"{gone.base}/v1", "tiny")
    gone.stop()
    front = Threaded(create_app(None, ServeSettings(model_name="big"), engine))
    try:
        scene, task = episodes(1, seed=30)[0]
        status, reply = front.post("/v1/plan", {"scene": scene.to_dict(), "instruction": task.instruction})
        assert status == 502 and "vLLM" in reply["error"]["message"]
    finally:
        front.stop()


# ---------------------------------------------------------------------------------------------
# A real vLLM server, from .venv-vllm (make vllm-env); CI has none, so these are skipped there.

real_vllm = pytest.mark.skipif(
    not (VLLM_VENV / ".installed").is_file(),
    reason=f"no vLLM environment at {VLLM_VENV} (build it with make vllm-env, ~2 min and 3.5 GB)",
)


def vllm_checkpoint(folder: Path) -> Path:
    """$ALPHASPACE_VLLM_CHECKPOINT (a trained checkpoint), else a random one of the demo's shape (vLLM's
    CPU attention wants the demo's head size, 32)."""
    given = os.environ.get("ALPHASPACE_VLLM_CHECKPOINT")
    if given:
        return Path(given)
    shape = {"hidden_size": 128, "intermediate_size": 512, "num_hidden_layers": 3, "num_attention_heads": 4}
    return tiny_checkpoint(folder / "demo-shaped", num_key_value_heads=4, **shape)


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    """A vLLM server started as `make vllm` starts it, and the checkpoint it serves."""
    checkpoint = vllm_checkpoint(tmp_path_factory.mktemp("vllm"))
    port = free_port()
    log = tmp_path_factory.mktemp("vllm-log") / "vllm.log"
    with log.open("w") as out:
        process = subprocess.Popen(
            [str(REPO / "scripts" / "vllm_serve.sh"), str(checkpoint), str(port)],
            cwd=REPO,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its engine's processes go with it
        )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 600
    try:
        while True:
            if process.poll() is not None:
                pytest.fail(f"vLLM exited with {process.returncode} while starting:\n{log.read_text()[-3000:]}")
            try:
                with urllib.request.urlopen(f"{base}/health", timeout=5):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    pytest.fail(f"vLLM did not start in 600 s:\n{log.read_text()[-3000:]}")
                time.sleep(2)
        yield checkpoint, f"{base}/v1"
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)


async def _answers(engine, suite) -> list:
    return await asyncio.gather(
        *[
            engine.complete(
                tokens.encode_prompt(e.scene, e.task.instruction, engine.encoding), e.scene, e.task.instruction
            )
            for e in suite
        ]
    )


@real_vllm
def test_real_vllm_decodes_greedily_as_the_local_decoder_without_a_grammar(real):
    """The prompt ids, the model's numbers and greedy decoding agree: 200 unconstrained tokens each."""
    from openai import OpenAI

    from alphaspace.evaluation.suites import load_suite

    checkpoint, base = real
    engine = VLLMEngine(checkpoint, base)  # the start-up check passes: the script gives the right tokenizer
    local = ModelPolicy(checkpoint, constrained=False, max_new_tokens=200)
    suite = load_suite("eb-spatial-24").episodes
    prompts = [tokens.encode_prompt(e.scene, e.task.instruction, engine.encoding) for e in suite]
    ids = local.generate_ids([local.chat_prompt_ids(p) for p in prompts], [None] * len(suite))
    expected = [local.tokenizer.decode(row, skip_special_tokens=True) for row in ids]
    client = OpenAI(base_url=base, api_key="EMPTY", max_retries=0)
    got = []
    for prompt, episode in zip(prompts, suite, strict=True):
        text = engine.request(prompt, episode.scene, episode.task.instruction, False, grammar=False)[0]
        reply = client.completions.create(model=engine.model, prompt=text, max_tokens=200, temperature=0)
        got.append(reply.choices[0].text)
    assert [k for k in range(len(suite)) if got[k] != expected[k]] == []


def _export_differs(policy, engine, episode) -> str | None:
    """Why vLLM's answer under the Lark export differs from our decoder's, where the grammars do: at
    the first token where the two answers' ids part (the same text may be spelt in other tokens),
    vLLM's token is one our grammar refuses, or ours one the export's mask leaves out. None where
    neither holds (then the difference is not the grammar's)."""
    import llguidance
    import llguidance.hf

    scene, instruction = episode.scene, episode.task.instruction
    prompt = tokens.encode_prompt(scene, instruction, engine.encoding)
    text, lark, limit = engine.request(prompt, scene, instruction, False)
    body = {"model": engine.model, "prompt": text, "max_tokens": limit, "temperature": 0}
    body |= {"structured_outputs": {"grammar": lark}, "return_token_ids": True}
    asked = urllib.request.Request(
        f"{engine.base_url}/completions", json.dumps(body).encode(), {"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(asked, timeout=600) as reply:
        theirs = json.loads(reply.read())["choices"][0]["token_ids"]
    grammar = policy.grammar_for(scene, episode.task)
    ours = policy.generate_ids([policy.chat_prompt_ids(prompt)], [grammar], [limit])[0]
    tokenizer = policy.tokenizer
    matcher = llguidance.LLMatcher(
        llguidance.hf.from_tokenizer(tokenizer), llguidance.LLMatcher.grammar_from_lark(lark), log_level=0
    )
    state = grammar.start
    for k, (mine, other) in enumerate(zip(ours, theirs, strict=False)):
        if mine != other:
            words = f"ours {tokenizer.decode([mine])!r}, vLLM's {tokenizer.decode([other])!r}"
            if other not in grammar.allowed(state):
                return f"token {k}: {words}, which our grammar refuses"
            if not matcher.compute_logit_bias()[mine]:
                return f"token {k}: {words}; the export's mask leaves ours out"
            return None
        state = grammar.advance(state, mine)
        matcher.consume_token(mine)
    return None


@real_vllm
def test_real_vllm_gives_the_local_decoders_answers_on_eb_spatial_24(real):
    """`serve --vllm-base`'s engine against vLLM with our Lark grammar, and our own engine: the same
    answer on each of eb-spatial-24's episodes. Where they differ only because the Lark export is not
    our grammar (``decoding.lark``'s docstring says where), it is an expected failure that names them."""
    from alphaspace.evaluation.suites import load_suite

    checkpoint, base = real
    suite = load_suite("eb-spatial-24").episodes
    policy = ModelPolicy(checkpoint)
    local = LocalEngine(policy)
    try:
        expected = asyncio.run(_answers(local, suite))
    finally:
        local.close()
    got = asyncio.run(_answers(VLLMEngine(checkpoint, base), suite))
    print(f"eb-spatial-24: {sum(g.text == e.text for g, e in zip(got, expected, strict=True))}/{len(suite)} the same")
    assert all(c.finish_reason in ("stop", "length") for c in got)
    differ = [k for k in range(len(suite)) if got[k].text != expected[k].text]
    if not differ:
        return
    engine = VLLMEngine(checkpoint, base)
    reasons = {k: _export_differs(policy, engine, suite[k]) for k in differ}
    other = [k for k, reason in reasons.items() if reason is None]
    assert other == [], f"episodes {other} differ, and not because of the grammar export"
    listed = "; ".join(f"episode {k}: {reason}" for k, reason in reasons.items())
    pytest.xfail(f"{len(differ)}/{len(suite)} answers differ, each at the Lark export (decoding.lark): {listed}")
