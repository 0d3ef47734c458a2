"""Baseline policies and the common way to ask any policy for answers.

* ``RandomPolicy``: the floor. Well-formed, in-range, random answers (seeded by the episode, so the
  same episode gets the same answer on any worker).
* ``ChatAPIPolicy``: any OpenAI-compatible chat endpoint (OpenAI, a proxy to Claude, a vLLM server).
  It sends the prompt a model gets plus the output-format instructions and parses the reply like any
  other answer.

``respond(policy, episodes)`` returns one ``Response`` per episode: the raw answer, the parsed plan,
or the reason there is none (``format`` for an answer that does not parse, ``timeout``, ``api-error``).
"""

from __future__ import annotations

import hashlib
import os
import random
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from alphaspace import tokens
from alphaspace.errors import ParseError, PolicyError
from alphaspace.tasks import Task
from alphaspace.world import GRID_SIZE, MAX_ROTATION, MAX_Z, Action, Plan, Scene

Episode = tuple[Scene, Task]

FORMAT_INSTRUCTIONS = (
    "You plan a robot arm's pick-and-place on a tabletop described with semantic tokens. Think inside "
    "<think></think>, then write exactly seven lines and nothing else, one per step: "
    'Step k: ["<|row-col|>", "<|local-row-col|>", Z, Roll, Pitch, Yaw, Gripper]. '
    "<|row-col|> is the coarse cell (0-24 each) and <|local-row-col|> the local cell (0-3 each) of the "
    "gripper's target, fine x = 4*row + local row, fine y = 4*col + local col. Z (0-100) is the gripper "
    "tip's height above the table in grid units; Roll, Pitch, Yaw are 0-120 in 3-degree steps "
    "(0, 60, 90 points the gripper straight down); Gripper is 1 open, 0 closed. The seven steps: move "
    "above the object with the gripper open, lower to grasp, close, lift clear of every object, move "
    "above the destination, lower until the object sits just above its resting place, open."
)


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


def respond(policy: Any, episodes: Sequence[Episode]) -> list[Response]:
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


def episode_digest(scene: Scene, task: Task) -> int:
    return int.from_bytes(hashlib.blake2b((scene.to_json() + task.instruction).encode(), digest_size=8).digest(), "big")


class RandomPolicy:
    """Seven uniformly random in-range actions per episode."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.name = "random"

    def _plan(self, scene: Scene, task: Task) -> Plan:
        rng = random.Random(episode_digest(scene, task) ^ self.seed)
        actions = tuple(
            Action(
                rng.randrange(GRID_SIZE),
                rng.randrange(GRID_SIZE),
                rng.randint(0, MAX_Z),
                rng.randint(0, MAX_ROTATION),
                rng.randint(0, MAX_ROTATION),
                rng.randint(0, MAX_ROTATION),
                rng.randint(0, 1),
            )
            for _ in range(tokens.STEP_COUNT)
        )
        return Plan(actions, "Random actions.")

    def answer_batch(self, episodes: Sequence[Episode]) -> list[str]:
        return [tokens.encode_answer(self._plan(scene, task)) for scene, task in episodes]

    def plan(self, scene: Scene, task: Task) -> Plan:
        return self._plan(scene, task)

    def plan_batch(self, episodes: Sequence[Episode]) -> list[Plan]:
        return [self._plan(scene, task) for scene, task in episodes]


_FENCE = re.compile(r"^\s*```[a-z]*\n(.*?)\n```\s*$", re.DOTALL)


class ChatAPIPolicy:
    """An OpenAI-compatible chat completions endpoint.

    ``api_base`` is e.g. ``https://api.openai.com/v1`` or ``http://localhost:8000/v1`` (vLLM); the key
    is read from the environment variable ``api_key_env`` (a local server may need none). Greedy
    (temperature 0). A reply wrapped in one Markdown code fence is unwrapped before parsing.
    """

    def __init__(
        self,
        model: str,
        api_base: str | None = None,
        api_key_env: str = "OPENAI_API_KEY",
        encoding: str = "desk",
        timeout: float = 60.0,
        max_retries: int = 2,
        max_tokens: int = 2048,
    ) -> None:
        from openai import OpenAI

        if encoding not in tokens.ENCODINGS:
            raise ValueError(f"encoding must be one of {', '.join(tokens.ENCODINGS)}, got {encoding!r}")
        self.name = f"api:{model}"
        self.model = model
        self.encoding = encoding
        self.max_tokens = max_tokens
        self.client = OpenAI(
            base_url=api_base,
            api_key=os.environ.get(api_key_env) or "EMPTY",
            timeout=timeout,
            max_retries=max_retries,
        )

    def messages(self, scene: Scene, task: Task) -> list[dict[str, str]]:
        return [
            {"role": "system", "content": FORMAT_INSTRUCTIONS},
            {"role": "user", "content": tokens.encode_prompt(scene, task.instruction, self.encoding)},
        ]

    def answer(self, scene: Scene, task: Task) -> str:
        import openai

        try:
            reply = self.client.chat.completions.create(
                model=self.model, messages=self.messages(scene, task), temperature=0, max_tokens=self.max_tokens
            )
        except openai.APITimeoutError as error:
            raise PolicyError("timeout", f"the API did not answer in time: {error}") from None
        except openai.OpenAIError as error:
            raise PolicyError("api-error", f"{type(error).__name__}: {error}") from None
        try:
            content = reply.choices[0].message.content or ""
        except (AttributeError, IndexError, TypeError):
            raise PolicyError("api-error", f"the API's reply has no message: {reply!r}") from None
        fenced = _FENCE.match(content)
        return fenced.group(1) if fenced else content

    def answer_batch(self, episodes: Sequence[Episode]) -> list[str | PolicyError]:
        results: list[str | PolicyError] = []
        for scene, task in episodes:
            try:
                results.append(self.answer(scene, task))
            except PolicyError as error:
                results.append(error)
        return results

    def plan(self, scene: Scene, task: Task) -> Plan:
        return tokens.parse_answer(self.answer(scene, task))

    def plan_batch(self, episodes: Sequence[Episode]) -> list[Plan]:
        return [self.plan(scene, task) for scene, task in episodes]
