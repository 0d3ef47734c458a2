"""What every policy shares: the ``Policy`` protocol, the episodes it answers, and ``respond``, the
common way to ask any policy for answers.

``respond(policy, episodes)`` returns one ``Response`` per episode: the raw answer, the parsed plan,
or the reason there is none (``format`` for an answer that does not parse, ``timeout``, ``api-error``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from alphaspace import tokens
from alphaspace.errors import ParseError, PolicyError
from alphaspace.tasks import Episode, Task
from alphaspace.world import Plan, Scene

# An episode (``tasks.Episode``) or a (scene, task) pair: both unpack as ``scene, task``.
EpisodeLike = Episode | tuple[Scene, Task]
Request = tuple[Scene, "Task | str"]  # a task, or any instruction text (ModelPolicy)


def instruction_of(item: Task | str) -> str:
    return item if isinstance(item, str) else item.instruction


@runtime_checkable
class Policy(Protocol):
    name: str

    def plan(self, scene: Scene, task: Task) -> Plan: ...

    def plan_batch(self, episodes: Sequence[EpisodeLike]) -> list[Plan]: ...


@dataclass(frozen=True)
class Response:
    answer: str
    plan: Plan | None
    error_kind: str | None = None  # format | timeout | api-error
    error: str = ""


def _parse(answer: str) -> Response:
    try:
        return Response(answer, tokens.parse_answer(answer))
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
    return [Response(tokens.encode_answer(plan), plan) for plan in policy.plan_batch(episodes)]
