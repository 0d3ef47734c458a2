"""The HTTP server over a ``ModelPolicy`` (or a vLLM server, ``serve.engines``): an OpenAI-compatible
chat API, our own plan endpoint, an EB-Manipulation adapter and the published server's API.

Endpoints (``create_app``):

* ``POST /v1/chat/completions`` (OpenAI's shape: ``messages``, ``max_tokens``, ``temperature``,
  ``stop``, ``stream``, ``seed``). The last user message is read in one of two ways:
  - **our prompt** (a ``<scene>`` or ``<desk>`` block, as ``tokens.encode_prompt`` writes it): the
    model reads it as it is (re-encoded only when it is in another encoding than the checkpoint's)
    and the reply is the model's answer text, ``<think>`` ... and the plan's steps;
  - **EB-Manipulation's text** (the instruction and ``{'object 1': [x, y, z], ...}``; follow-up
    turns with EB's feedback are read too, ``serve.eb``): the reply is EB's JSON,
    ``reasoning_and_reflection``, ``language_plan`` and ``executable_plan`` in EB's bins.
  System messages are not shown to the model (it was trained on one user turn).
* ``POST /v1/completions``: OpenAI's text completions of a prompt that is already the chat template's
  text around our prompt (what ``VLLMEngine`` sends a vLLM server).
* ``POST /v1/plan``: a scene (``Scene.to_dict``) and any instruction in; the plan, the reasoning, the
  kinematic checker's verdict on every step and, where the task is known (``task`` in the request,
  or the instruction read as one of our phrasings), whether the plan succeeds.
* ``POST /robot/task`` and ``GET /health``: the published server's shapes.
* ``GET /v1/models``.

Each request gets its own grammar (grounded in its scene, as ``ModelPolicy`` decodes) and joins the
answers decoding at the next step (``serve.batcher``). Bad requests get a 4xx and a message that says what
is wrong, in OpenAI's error shape under ``/v1`` and as ``{"error": str}`` under ``/robot``; an
overloaded server answers 503; nothing a client sends stops the server.
"""

from __future__ import annotations

import asyncio
import json
import time
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, StreamingResponse

from alphaspace import tokens
from alphaspace.errors import AlphaSpaceError, ParseError, RequestError
from alphaspace.serve import eb
from alphaspace.serve.engines import Completion, LocalEngine
from alphaspace.tasks.refusals import refusal_message
from alphaspace.world import Plan, Refusal, Scene

MAX_STOP_SEQUENCES = 4


@dataclass(frozen=True)
class ServeSettings:
    model_name: str = "alphaspace"
    max_batch: int = 32  # requests decoded together at most
    max_wait_ms: float = 50.0  # how long a first request waits at most for others on their way
    max_queue: int = 256  # requests waiting or decoding at most; more get a 503
    api_key: str | None = None  # when set, every request but /health needs it (Bearer)
    max_body_bytes: int = 1 << 20


@dataclass(frozen=True)
class Conversation:
    """What a chat request asks: the prompt the model reads, its scene and instruction, and for EB's
    text the observation (the reply is then EB's JSON)."""

    prompt: str
    scene: Scene | None
    instruction: str
    observation: eb.Observation | None = None
    eb_error: str = ""  # why EB-Manipulation's text could not be planned from (answered in EB's JSON)


def read_messages(messages: Any) -> list[dict[str, Any]]:
    """A chat request's messages as ``{"role", "content": their text, "images": how many image
    parts}`` (``RequestError`` 400 for a malformed list)."""
    if not isinstance(messages, list) or not messages:
        raise RequestError(400, "'messages' must be a non-empty list of {'role': ..., 'content': ...}")
    read = []
    for index, message in enumerate(messages):
        if not isinstance(message, dict) or not isinstance(message.get("role"), str):
            raise RequestError(400, f"messages[{index}] must be a mapping with a 'role' and a 'content'")
        content = message.get("content")
        images = (
            sum(1 for part in content if isinstance(part, dict) and part.get("type") == "image_url")
            if isinstance(content, list)
            else 0
        )
        read.append({"role": message["role"], "content": _text(content, index), "images": images})
    return read


def read_conversation(messages: Any, encoding: str) -> Conversation:
    """The prompt, scene and instruction a chat request's messages hold (``RequestError`` 400 when
    they hold none)."""
    read = read_messages(messages)
    users = [m["content"] for m in read if m["role"] == "user"]
    if not users:
        raise RequestError(400, "the messages hold no user message")
    ours = read_prompt(users[-1])
    if ours is not None:
        scene, instruction, written = ours
        prompt = users[-1] if written == encoding else tokens.encode_prompt(scene, instruction, encoding)
        return Conversation(prompt, scene, instruction)
    try:
        observation = eb.read_eb_messages(read)
    except RequestError as error:  # EB's content: EB ends its whole run on a 4xx, so the reason goes in its JSON
        return Conversation("", None, "", eb_error=str(error))
    if observation is None:
        raise RequestError(
            400,
            "no scene in the messages: expected our prompt (a <scene> or <desk> block) or EB-Manipulation's "
            "objects, {'object 1': [x, y, z], ...}",
        )
    try:
        prompt = tokens.encode_prompt(observation.scene, observation.instruction, encoding)
    except AlphaSpaceError as error:  # a scene this checkpoint's prompt cannot write (a sorter in a desk prompt)
        return Conversation("", None, "", eb_error=str(error))
    return Conversation(prompt, observation.scene, observation.instruction, observation)


def read_prompt(text: str) -> tuple[Scene, str, str] | None:
    """(scene, instruction, encoding) of our prompt in ``text`` (a ``<scene>`` or ``<desk>`` block);
    None when it holds neither."""
    for start, encoding, decode in (
        ("<scene>", "compact", tokens.decode_compact),
        ("<desk>", "desk", tokens.decode_desk),
    ):
        if start in text:
            try:
                scene, instruction = decode(text)
            except (ParseError, ValueError) as error:
                raise RequestError(400, f"the prompt's scene does not parse: {error}") from None
            return scene, instruction, encoding
    return None


def _text(content: Any, index: int) -> str:
    if isinstance(content, str):
        return content
    if isinstance(content, list):  # OpenAI's content parts: the text ones, joined
        parts = [p.get("text", "") for p in content if isinstance(p, dict) and p.get("type") == "text"]
        return "\n".join(str(p) for p in parts)
    if content is None:
        return ""
    raise RequestError(400, f"messages[{index}].content must be a string or a list of text parts")


def cut_at_stop(text: str, stop: list[str]) -> tuple[str, bool]:
    """``text`` up to the first stop sequence, and whether one was found."""
    cuts = [text.find(s) for s in stop if s and s in text]
    return (text[: min(cuts)], True) if cuts else (text, False)


def _number(body: dict[str, Any], name: str, low: float, high: float, default: Any, integer: bool = False) -> Any:
    value = body.get(name)
    if value is None:
        return default
    kind = int if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kind) or not low <= value <= high:
        raise RequestError(400, f"'{name}' must be {'an integer' if integer else 'a number'} in [{low}, {high}]")
    return value


def _stop(body: dict[str, Any]) -> list[str]:
    stop = body.get("stop")
    if stop is None:
        return []
    stops = [stop] if isinstance(stop, str) else stop
    if not isinstance(stops, list) or len(stops) > MAX_STOP_SEQUENCES or not all(isinstance(s, str) for s in stops):
        raise RequestError(400, f"'stop' must be a string or a list of at most {MAX_STOP_SEQUENCES} strings")
    return stops


def create_app(policy: Any, settings: ServeSettings = ServeSettings(), engine: Any = None) -> FastAPI:
    """The FastAPI application serving ``policy`` (a ``ModelPolicy``) with our decoder, or ``engine``
    (``serve.engines.VLLMEngine``) when given."""
    if engine is None:
        engine = LocalEngine(policy, settings.max_batch, settings.max_wait_ms, settings.max_queue)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        yield
        await asyncio.to_thread(engine.close)  # what is in flight was answered; stop the model's thread

    app = FastAPI(title="alphaspace", lifespan=lifespan)
    app.state.engine = engine

    def openai_error(status: int, message: str) -> JSONResponse:
        kinds = {401: "authentication_error", 404: "not_found_error", 503: "overloaded_error"}
        code = {404: "model_not_found", 413: "request_too_large"}.get(status)
        body = {"message": message, "type": kinds.get(status, "invalid_request_error"), "param": None, "code": code}
        return JSONResponse({"error": body}, status_code=status)

    def error_response(request: Request, status: int, message: str) -> JSONResponse:
        if request.url.path.startswith("/v1"):
            return openai_error(status, message)
        return JSONResponse({"error": message}, status_code=status)

    @app.middleware("http")
    async def require_key(request: Request, call_next: Any) -> Any:
        if settings.api_key and request.url.path != "/health":
            header = request.headers.get("authorization", "")
            if header != f"Bearer {settings.api_key}" and request.headers.get("x-api-key") != settings.api_key:
                return error_response(request, 401, "missing or wrong API key (Authorization: Bearer <key>)")
        return await call_next(request)

    @app.exception_handler(RequestError)
    async def request_error(request: Request, error: RequestError) -> JSONResponse:
        return error_response(request, error.status, str(error))

    @app.exception_handler(AlphaSpaceError)
    async def rule_error(request: Request, error: AlphaSpaceError) -> JSONResponse:
        # a scene or task that breaks the rules (SceneError, TaskError, ...)
        return error_response(request, 400, str(error))

    async def read_body(request: Request) -> Any:
        raw = await request.body()
        if len(raw) > settings.max_body_bytes:
            raise RequestError(413, f"the body is {len(raw)} bytes; at most {settings.max_body_bytes}")
        try:
            body = json.loads(raw)
        except (ValueError, UnicodeDecodeError) as error:
            raise RequestError(400, f"the body is not JSON: {error}") from None
        if not isinstance(body, dict):
            raise RequestError(400, "the body must be a JSON object")
        return body

    def check_model(body: dict[str, Any]) -> None:
        model = body.get("model")
        if model is not None and model != settings.model_name:
            raise RequestError(404, f"unknown model {model!r}; this server serves {settings.model_name!r}")

    def sampling(body: dict[str, Any]) -> dict[str, Any]:
        limit = "max_completion_tokens" if body.get("max_completion_tokens") is not None else "max_tokens"
        return {
            "max_tokens": _number(body, limit, 1, 1 << 20, None, integer=True),
            "temperature": float(_number(body, "temperature", 0, 2, 0.0)),
            "seed": _number(body, "seed", -(1 << 63), (1 << 63) - 1, None, integer=True),
        }

    @app.get("/health")
    async def health() -> dict[str, str]:
        return {"status": "healthy"}

    @app.get("/v1/models")
    async def models() -> dict[str, Any]:
        card = {"id": settings.model_name, "object": "model", "created": 0, "owned_by": "alphaspace"}
        return {"object": "list", "data": [card]}

    @app.post("/v1/chat/completions")
    async def chat(request: Request) -> Any:
        body = await read_body(request)
        check_model(body)
        if body.get("n", 1) != 1:
            raise RequestError(400, "'n' must be 1")
        stop, options = _stop(body), sampling(body)
        conversation = read_conversation(body.get("messages"), engine.encoding)
        asked = conversation
        if conversation.eb_error:
            completion = Completion(eb.eb_answer(None, None, conversation.eb_error), 0, 0, "stop")
        else:
            completion = await engine.complete(asked.prompt, asked.scene, asked.instruction, **options)
        content = completion.text
        if conversation.observation is not None:
            content = await asyncio.to_thread(_eb_reply, conversation.observation, completion.text)
        content, stopped = cut_at_stop(content, stop)
        finish = "stop" if stopped else completion.finish_reason
        reply_id, created = f"chatcmpl-{uuid.uuid4().hex}", int(time.time())
        usage = _usage(completion)
        if body.get("stream"):
            return StreamingResponse(
                _chunks(reply_id, created, settings.model_name, content, finish), media_type="text/event-stream"
            )
        choice = {"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": finish}
        return {
            "id": reply_id,
            "object": "chat.completion",
            "created": created,
            "model": settings.model_name,
            "choices": [choice],
            "usage": usage,
        }

    @app.post("/v1/completions")
    async def completions(request: Request) -> Any:
        """OpenAI's text completions: ``prompt`` is the chat template's text around our prompt (what
        ``VLLMEngine`` sends), continued as it is."""
        body = await read_body(request)
        check_model(body)
        if body.get("stream"):
            raise RequestError(400, "'stream' is not served on /v1/completions; use /v1/chat/completions")
        prompt = body.get("prompt")
        if not isinstance(prompt, str):
            raise RequestError(400, "'prompt' must be one string")
        ours = read_prompt(prompt)
        if ours is None:
            raise RequestError(400, "no scene in the prompt: expected our prompt (a <scene> or <desk> block)")
        scene, instruction, written = ours
        if written != engine.encoding:
            raise RequestError(400, f"the prompt is in the {written} encoding; the model reads {engine.encoding}")
        completion = await engine.complete(prompt, scene, instruction, **sampling(body), rendered=True)
        text, stopped = cut_at_stop(completion.text, _stop(body))
        choice = {
            "index": 0,
            "text": text,
            "logprobs": None,
            "finish_reason": "stop" if stopped else completion.finish_reason,
        }
        return {
            "id": f"cmpl-{uuid.uuid4().hex}",
            "object": "text_completion",
            "created": int(time.time()),
            "model": settings.model_name,
            "choices": [choice],
            "usage": _usage(completion),
        }

    @app.post("/v1/plan")
    async def plan(request: Request) -> Any:
        body = await read_body(request)
        check_model(body)
        instruction = body.get("instruction")
        if not isinstance(instruction, str) or not instruction.strip():
            raise RequestError(400, "'instruction' must be a non-empty string")
        scene = Scene.from_dict(body.get("scene"))  # SceneError -> 400
        prompt = tokens.encode_prompt(scene, instruction, engine.encoding)
        completion = await engine.complete(prompt, scene, instruction, **sampling(body))
        return await asyncio.to_thread(_plan_reply, scene, instruction, body.get("task"), completion)

    @app.post("/robot/task")
    async def robot_task(request: Request) -> Any:
        body = await read_body(request)
        observation = eb.read_published(body)
        z_mode = str(body.get("z", "eb"))
        prompt = tokens.encode_prompt(observation.scene, observation.instruction, engine.encoding)
        completion = await engine.complete(prompt, observation.scene, observation.instruction)
        try:
            answer = tokens.parse_reply(completion.text)
        except ParseError as error:
            return JSONResponse({"error": f"the answer does not parse: {error}", "raw_output": completion.text}, 422)
        if isinstance(answer, Refusal):
            return {
                "actions": [],
                "refusal": refusal_data(answer, observation.instruction),
                "raw_output": completion.text,
            }
        actions = [eb.to_eb_action(action.to_list(), z_mode) for action in answer.actions]
        return {"actions": actions, "refusal": None, "raw_output": completion.text}

    return app


def _usage(completion: Completion) -> dict[str, int]:
    return {
        "prompt_tokens": completion.prompt_tokens,
        "completion_tokens": completion.completion_tokens,
        "total_tokens": completion.prompt_tokens + completion.completion_tokens,
    }


def refusal_data(refusal: Refusal, instruction: str) -> dict[str, Any]:
    """A refusal as the servers return it: its reason, a sentence for a person, its candidates."""
    return refusal.to_dict() | {"message": refusal_message(refusal, instruction)}


def _eb_reply(observation: eb.Observation, text: str) -> str:
    try:
        reply = tokens.parse_reply(text)
    except ParseError as error:
        return eb.eb_answer(observation, None, f"the answer does not parse: {error}")
    if isinstance(reply, Refusal):
        message = refusal_message(reply, observation.instruction)
        return eb.eb_answer(observation, None, refusal=f"Refused ({reply.reason}): {message}.")
    return eb.eb_answer(observation, reply)


def _plan_reply(scene: Scene, instruction: str, task_data: Any, completion: Completion) -> dict[str, Any]:
    """``/v1/plan``'s answer: the plan, and the kinematic checker's verdict on every step."""
    from alphaspace.judging.kinematic import kinematic_execute
    from alphaspace.tasks import Task, parse_instruction
    from alphaspace.tasks.language import plan_warnings

    task = None
    if task_data is not None:
        task = Task.from_dict(task_data)
        task.check(scene)
    else:
        try:
            task = parse_instruction(scene, instruction)
        except AlphaSpaceError:
            task = None  # a wording of its own: the steps are still checked, success is not told
    reply: dict[str, Any] = {
        "answer": completion.text,
        "finish_reason": completion.finish_reason,
        "usage": {"prompt_tokens": completion.prompt_tokens, "completion_tokens": completion.completion_tokens},
        "task": task.to_dict() if task else None,
    }
    try:
        answer = tokens.parse_reply(completion.text)
    except ParseError as error:
        return reply | {
            "plan": None,
            "refusal": None,
            "reasoning": "",
            "error": f"the answer does not parse: {error}",
            "steps": [],
        }
    if isinstance(answer, Refusal):
        told = {"success": False, "reason": "refused a task that can be done"} if task else {"success": None}
        refusal = refusal_data(answer, instruction)
        return (
            reply | {"plan": None, "refusal": refusal, "reasoning": answer.reasoning, "error": None, "steps": []} | told
        )
    source = tokens.picked_object(scene, answer)
    reply |= {"plan": answer.to_lists(), "refusal": None, "reasoning": answer.reasoning, "error": None}
    reply["warnings"] = plan_warnings(scene, instruction, source)
    judged = task or _stand_in(scene, answer)
    if judged is None:
        return reply | {"steps": [], "success": None}
    outcome = kinematic_execute(scene, judged, answer)
    reply["steps"] = [step.to_dict() for step in outcome.steps]
    if task is None:
        return reply | {"success": None, "check": None, "reason": "the task is not known: only the steps are checked"}
    return reply | {"success": outcome.success, "check": outcome.check, "reason": outcome.reason}


def _stand_in(scene: Scene, plan: Plan) -> Any:
    """A task to run the steps under when the instruction's task is not known: the steps' geometry
    does not depend on it (only the success check does, and it is not reported)."""
    from alphaspace.tasks import Task

    graspable = [i for i, o in enumerate(scene.objects) if not o.is_container]
    if not graspable:
        return None
    last = plan.actions[-1]
    return Task("move", graspable[0], target_cell=(last.x, last.y))


async def _chunks(reply_id: str, created: int, model: str, content: str, finish: str) -> AsyncIterator[str]:
    """The reply as OpenAI's stream: a role chunk, the content a line at a time, the finish, [DONE]."""

    def event(delta: dict[str, Any], finish_reason: str | None = None) -> str:
        chunk = {
            "id": reply_id,
            "object": "chat.completion.chunk",
            "created": created,
            "model": model,
            "choices": [{"index": 0, "delta": delta, "finish_reason": finish_reason}],
        }
        return f"data: {json.dumps(chunk)}\n\n"

    yield event({"role": "assistant", "content": ""})
    for line in content.splitlines(keepends=True):
        yield event({"content": line})
        await asyncio.sleep(0)  # let a disconnect be noticed between chunks
    yield event({}, finish)
    yield "data: [DONE]\n\n"
