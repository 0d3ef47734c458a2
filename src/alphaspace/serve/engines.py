"""What decodes a served request: our own decoder in this process (``LocalEngine``), or a vLLM
server for a model this machine cannot run (``VLLMEngine``). Both take a prompt, its scene and its
instruction, and give the answer text; both decode under the scene's grounded grammar."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from alphaspace import tokens
from alphaspace.errors import CheckpointError, EngineError, RequestError
from alphaspace.serve.batcher import Batcher, Job
from alphaspace.world import Scene


@dataclass(frozen=True)
class Completion:
    text: str  # the answer, the chat template's prefill (e.g. "<think>") included
    prompt_tokens: int
    completion_tokens: int
    finish_reason: str  # stop | length


class LocalEngine:
    """A ``ModelPolicy`` behind the batcher: prompt checks, per-request grammars, decoding batched
    per step (``serve.batcher``)."""

    def __init__(self, policy: Any, max_batch: int = 32, max_wait_ms: float = 50.0, max_queue: int = 256) -> None:
        self.policy = policy
        self.encoding = policy.encoding
        self.context = int(getattr(policy.model.config, "max_position_embeddings", 0) or 1 << 30)
        self.batcher = Batcher(policy, max_batch, max_wait_ms, max_queue)

    def job(
        self,
        prompt: str,
        scene: Scene,
        instruction: str,
        max_tokens: int | None,
        temperature: float,
        seed: int | None,
        rendered: bool,
    ) -> Job:
        from alphaspace.decoding import Sampler

        if rendered:  # already the chat template's text (a /v1/completions prompt), prefill or not
            prefill = self.policy.prefill
            text = prompt if prompt.endswith(prefill) else prompt + prefill
            ids = list(self.policy.tokenizer(text, add_special_tokens=False)["input_ids"])
        else:
            ids = self.policy.chat_prompt_ids(prompt)
        room = self.context - len(ids)
        if room < 1:
            raise RequestError(400, f"the prompt is {len(ids)} tokens; the model's context is {self.context}")
        limit = min(max_tokens or self.policy.max_new_tokens, self.policy.max_new_tokens, room)
        sampler = Sampler(temperature, seed) if temperature > 0 else None
        return Job(ids, self.policy.grammar_for(scene, instruction), limit, sampler)

    async def complete(
        self,
        prompt: str,
        scene: Scene,
        instruction: str,
        max_tokens: int | None = None,
        temperature: float = 0.0,
        seed: int | None = None,
        rendered: bool = False,
    ) -> Completion:
        self.batcher.announce()  # the batch being gathered waits for this one
        try:
            job = await asyncio.to_thread(self.job, prompt, scene, instruction, max_tokens, temperature, seed, rendered)
        except BaseException:
            self.batcher.withdraw()
            raise
        future = self.batcher.submit(job, announced=True)
        try:
            ids = await asyncio.wrap_future(future)
        except asyncio.CancelledError:  # the client went away: do not decode for nobody
            job.abandon()
            raise
        finish = "length" if len(ids) >= job.limit else "stop"
        text = self.policy.decode(ids)  # the prefill, then what was generated
        if rendered and self.policy.prefill and prompt.endswith(self.policy.prefill):
            text = text[len(self.policy.prefill) :]  # a completion continues the prompt it was given
        return Completion(text, len(job.prompt), len(ids), finish)

    def close(self) -> None:
        self.batcher.close()


class VLLMEngine:
    """A vLLM OpenAI server (``make vllm CHECKPOINT=...``) that decodes; this process keeps the
    checkpoint's tokenizer, builds the prompt with its chat template and the scene's grounded grammar
    in Lark (``decoding.lark.grounded_lark``), and sends both to vLLM's ``/v1/completions`` as
    ``structured_outputs``. The chat template's prefill (``<think>``) is left for the model to write,
    as the grammar starts with it. Batching is vLLM's own.

    At start-up (``check=True``) it asks vLLM's ``/tokenize`` for the ids of a sample prompt and
    refuses a server whose ids differ from the checkpoint's tokenizer's (vLLM loads a Qwen2 checkpoint's
    tokenizer with Qwen2's own text splitting unless given ``--tokenizer CHECKPOINT/tokenizer``), and
    caps every answer at the context left after its prompt, as ``LocalEngine`` does."""

    def __init__(self, checkpoint: Path | str, base_url: str, model: str | None = None, api_key: str | None = None,
                 max_new_tokens: int = 1536, timeout: float = 120.0, check: bool = True) -> None:  # fmt: skip
        from openai import AsyncOpenAI

        from alphaspace.policies.model import chat_prefill
        from alphaspace.train.model import check_semantic_tokens, read_metadata
        from alphaspace.train.tokenizer import load_tokenizer

        path = Path(checkpoint)
        if not (path / "config.json").is_file():
            raise CheckpointError(f"{path} is not a model checkpoint (no config.json)")
        metadata = read_metadata(path)
        mismatch = tokens.format_mismatch(metadata.get("format_version"))
        if mismatch:
            raise CheckpointError(f"{path} was trained on {mismatch}: retrain it on a new dataset")
        self.checkpoint = path
        self.tokenizer = load_tokenizer(path)
        check_semantic_tokens(self.tokenizer, f"checkpoint {path}")
        self.encoding = metadata.get("encoding") or "compact"
        self.model = model or path.resolve().name
        self.max_new_tokens = max_new_tokens
        self.prefill = chat_prefill(self.tokenizer)
        self.context = checkpoint_context(path)
        self.base_url = base_url.rstrip("/")
        self.api_key = api_key or "EMPTY"
        self.timeout = timeout
        self.client = AsyncOpenAI(base_url=self.base_url, api_key=self.api_key, timeout=timeout, max_retries=0)
        if check:
            self.check_server()

    def prompt_ids(self, text: str) -> list[int]:
        return list(self.tokenizer(text, add_special_tokens=False)["input_ids"])

    def sample_prompt(self) -> str:
        """The text of a fixed spatial episode's request as vLLM is sent it: what the start-up check
        tokenizes on both sides."""
        import random

        from alphaspace.tasks import sample_spatial_episode
        from alphaspace.world import get_profile

        scene, task = sample_spatial_episode(random.Random(0), "stack", get_profile("default"))
        prompt = tokens.encode_prompt(scene, task.instruction, self.encoding)
        return self.request(prompt, scene, task.instruction, rendered=False, grammar=False)[0]

    def check_server(self) -> None:
        """Refuse a vLLM server that does not answer, does not serve ``self.model``, or tokenizes the
        sample prompt into other ids than the checkpoint's tokenizer; take its context if shorter."""
        import json
        import urllib.error
        import urllib.request

        root = self.base_url.removesuffix("/v1")
        text = self.sample_prompt()
        start = f"make vllm CHECKPOINT={self.checkpoint}"
        asked = urllib.request.Request(
            f"{root}/tokenize",
            data=json.dumps({"model": self.model, "prompt": text}).encode(),  # special tokens as completions add
            headers={"Content-Type": "application/json", "Authorization": f"Bearer {self.api_key}"},
        )
        try:
            with urllib.request.urlopen(asked, timeout=self.timeout) as reply:
                body = json.loads(reply.read())
        except urllib.error.HTTPError as error:
            raise EngineError(
                f"the vLLM server at {root} refused /tokenize for model {self.model!r} "
                f"(HTTP {error.code}: {error.read()[:300].decode(errors='replace')}); pass --vllm-model the "
                f"name it serves (its --served-model-name), or start it with {start}"
            ) from None
        except (OSError, ValueError) as error:  # refused, timed out, or not JSON: no vLLM there
            raise EngineError(
                f"no vLLM server answers at {root} ({type(error).__name__}: {error}): start it first ({start})"
            ) from None
        if not isinstance(body, dict) or not isinstance(body.get("tokens"), list):
            raise EngineError(f"{root}/tokenize answered without token ids ({str(body)[:200]}): is it a vLLM server?")
        theirs, ours = [int(i) for i in body["tokens"]], self.prompt_ids(text)
        if theirs != ours:
            pairs = zip(theirs, ours, strict=False)
            at = next((i for i, (a, b) in enumerate(pairs) if a != b), min(len(theirs), len(ours)))
            tokenizer = self.checkpoint / "tokenizer"
            fix = (
                f"--tokenizer {tokenizer}"
                if (tokenizer / "tokenizer.json").is_file()
                else "--tokenizer set to a folder holding only the checkpoint's tokenizer files"
            )
            raise EngineError(
                f"the vLLM server at {root} tokenizes a sample prompt into {len(theirs)} tokens, the checkpoint "
                f"{self.checkpoint} into {len(ours)} (first difference at token {at}): vLLM loaded another "
                f"tokenizer (for a Qwen2 checkpoint, Qwen2's text splitting); restart it with {fix} ({start} does)"
            )
        served = body.get("max_model_len")
        if isinstance(served, int) and 0 < served < self.context:
            self.context = served

    def request(
        self,
        prompt: str,
        scene: Scene,
        instruction: str,
        rendered: bool,
        max_tokens: int | None = None,
        grammar: bool = True,
    ) -> tuple[str, str, int]:
        """The prompt text vLLM continues, the grammar it decodes under (the grounded one of the
        instruction's plan schema, ``policies.model.schema_for``; "" with ``grammar=False``) and its
        token limit: ``max_tokens``, at most ``max_new_tokens`` and the context left after the prompt,
        counted after the prefill as ``LocalEngine`` counts it (the model writes the prefill here)."""
        from alphaspace.decoding.lark import answer_lark, grounded_lark
        from alphaspace.policies.model import render_prompt, schema_for, steps_reserve

        text = prompt if rendered else render_prompt(self.tokenizer, prompt)
        if self.prefill and text.endswith(self.prefill):
            text = text[: -len(self.prefill)]
        with_prefill = len(self.prompt_ids(text + self.prefill))
        room = self.context - with_prefill
        if room < 1:
            raise RequestError(400, f"the prompt is {with_prefill} tokens; the model's context is {self.context}")
        limit = min(max_tokens or self.max_new_tokens, self.max_new_tokens, room)
        limit += with_prefill - len(self.prompt_ids(text))  # the prefill's tokens, which vLLM counts
        if not grammar:
            return text, "", limit
        schema = schema_for(instruction, scene)
        if not schema.grounds:  # as the local engine: the answer grammar of its step count
            return text, answer_lark(self.tokenizer, schema.count), limit
        lines = tokens.scene_lines(scene)
        point = tokens.named_point_line(instruction)
        budget = max(1, self.max_new_tokens - steps_reserve(True, schema.count, schema))  # the local engine's
        lark = grounded_lark(self.tokenizer, lines, point, instruction, schema.count, schema, reasoning_budget=budget)
        return text, lark, limit

    async def complete(
        self,
        prompt: str,
        scene: Scene,
        instruction: str,
        max_tokens: int | None = None,
        temperature: float = 0.0,
        seed: int | None = None,
        rendered: bool = False,
    ) -> Completion:
        import openai

        text, grammar, limit = await asyncio.to_thread(self.request, prompt, scene, instruction, rendered, max_tokens)
        try:
            reply = await self.client.completions.create(
                model=self.model,
                prompt=text,
                max_tokens=limit,
                temperature=temperature,
                seed=seed,
                extra_body={"structured_outputs": {"grammar": grammar}},
            )
        except openai.APIStatusError as error:
            raise RequestError(error.status_code if error.status_code < 500 else 502, f"vLLM: {error}") from None
        except openai.OpenAIError as error:
            raise RequestError(502, f"vLLM did not answer: {type(error).__name__}: {error}") from None
        choice = reply.choices[0]
        usage = reply.usage
        finish = "length" if choice.finish_reason == "length" else "stop"
        prompt_tokens = usage.prompt_tokens if usage else 0
        return Completion(choice.text, prompt_tokens, usage.completion_tokens if usage else 0, finish)

    def close(self) -> None:
        pass


def checkpoint_context(path: Path) -> int:
    """The model's context length in tokens: its config's ``max_position_embeddings``, as
    ``LocalEngine`` reads it (none: no limit here, the server's own applies)."""
    import json

    config = json.loads((path / "config.json").read_text())
    return int(config.get("max_position_embeddings") or 1 << 30)
