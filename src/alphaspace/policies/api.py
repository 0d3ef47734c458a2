"""``ChatAPIPolicy``: any OpenAI-compatible chat endpoint (OpenAI, a proxy to Claude, a vLLM server,
``alphaspace serve``). It sends the prompt a model gets plus the output-format instructions
(``prompt_style="chat"``, for general chat models) or the prompt alone, exactly as ``ModelPolicy``
builds it (``prompt_style="model"``, for a served checkpoint), and parses the reply like any other
answer."""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

from alphaspace import tokens
from alphaspace.errors import PolicyError
from alphaspace.policies.base import EpisodeLike
from alphaspace.tasks import Task
from alphaspace.world import Plan, Refusal, Scene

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


PROMPT_STYLES = ("chat", "model")
_FENCE = re.compile(r"^\s*```[a-z]*\n(.*?)\n```\s*$", re.DOTALL)


class ChatAPIPolicy:
    """An OpenAI-compatible chat completions endpoint.

    ``api_base`` is e.g. ``https://api.openai.com/v1`` or ``http://localhost:8000/v1`` (vLLM); the key
    is read from the environment variable ``api_key_env`` (a local server may need none). Greedy
    (temperature 0). A reply wrapped in one Markdown code fence is unwrapped before parsing.
    ``concurrency``: requests in flight at once (a server that batches answers them together); the
    answers come back in the episodes' order.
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
        prompt_style: str = "chat",
        concurrency: int = 1,
    ) -> None:
        from openai import OpenAI

        if encoding not in tokens.ENCODINGS:
            raise ValueError(f"encoding must be one of {', '.join(tokens.ENCODINGS)}, got {encoding!r}")
        if prompt_style not in PROMPT_STYLES:
            raise ValueError(f"prompt_style must be one of {', '.join(PROMPT_STYLES)}, got {prompt_style!r}")
        if concurrency < 1:
            raise ValueError(f"concurrency must be at least 1, got {concurrency}")
        self.prompt_style = prompt_style
        self.concurrency = concurrency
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
        user = {"role": "user", "content": tokens.encode_prompt(scene, task.instruction, self.encoding)}
        if self.prompt_style == "model":
            return [user]
        return [{"role": "system", "content": FORMAT_INSTRUCTIONS}, user]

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

    def answer_batch(self, episodes: Sequence[EpisodeLike]) -> list[str | PolicyError]:
        def one(episode: EpisodeLike) -> str | PolicyError:
            scene, task = episode
            try:
                return self.answer(scene, task)
            except PolicyError as error:
                return error

        if self.concurrency == 1:
            return [one(episode) for episode in episodes]
        with ThreadPoolExecutor(self.concurrency) as pool:
            return list(pool.map(one, episodes))

    def plan(self, scene: Scene, task: Task) -> Plan | Refusal:
        return tokens.parse_reply(self.answer(scene, task))

    def plan_batch(self, episodes: Sequence[EpisodeLike]) -> list[Plan | Refusal]:
        return [self.plan(scene, task) for scene, task in episodes]
