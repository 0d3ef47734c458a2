"""What every policy shares: the ``Policy`` protocol, the episodes it answers, and ``respond``, the
common way to ask any policy for answers.

``respond(policy, episodes)`` returns one ``Response`` per episode: the raw answer, the parsed plan
or refusal, or the reason there is neither (``format`` for an answer that does not parse,
``timeout``, ``api-error``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from alphaspace import tokens
from alphaspace.errors import ParseError, PolicyError
from alphaspace.tasks import Episode, Impossible, Task
from alphaspace.world import Plan, Refusal, Scene

# An episode (``tasks.Episode``) or a (scene, task) pair: both unpack as ``scene, task``.
EpisodeLike = Episode | tuple[Scene, Task | Impossible]
Request = tuple[Scene, "Task | str"]  # a task, or any instruction text (ModelPolicy)


def instruction_of(item: Task | Impossible | str) -> str:
    return item if isinstance(item, str) else item.instruction


@runtime_checkable
class Policy(Protocol):
    name: str

    def plan(self, scene: Scene, task: Task) -> Plan | Refusal: ...

    def plan_batch(self, episodes: Sequence[EpisodeLike]) -> list[Plan | Refusal]: ...


@dataclass(frozen=True)
class Response:
    answer: str
    plan: Plan | None
    error_kind: str | None = None  # format | timeout | api-error
    error: str = ""
    refusal: Refusal | None = None


def _response(answer: str, reply: Plan | Refusal) -> Response:
    if isinstance(reply, Refusal):
        return Response(answer, None, refusal=reply)
    return Response(answer, reply)


def _parse(answer: str) -> Response:
    try:
        return _response(answer, tokens.parse_reply(answer))
    except ParseError as error:
        return Response(answer, None, "format", str(error))


def respond(policy: Any, episodes: Sequence[EpisodeLike]) -> list[Response]:
    """Ask ``policy`` about every episode. A policy with ``answer_batch`` gives text, parsed here; one
    with only ``plan_batch`` (the oracle) gives plans, written out as its answer."""
    if hasattr(policy, "answer_batch"):
        results: list[Response] = []
        for answer in policy.answer_batch(episodes):
            if isinstance(answer, PolicyError):
                results.append(Response("", None, answer.kind, str(answer)))
            else:
                results.append(_parse(answer))
        return results
    return [_response(tokens.encode_answer(reply), reply) for reply in policy.plan_batch(episodes)]
