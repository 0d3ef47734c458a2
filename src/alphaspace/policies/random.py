"""``RandomPolicy``: the floor. Well-formed, in-range, random answers (seeded by the episode, so the
same episode gets the same answer on any worker)."""

from __future__ import annotations

import hashlib
import random
from collections.abc import Sequence

from alphaspace import tokens
from alphaspace.policies.base import EpisodeLike
from alphaspace.tasks import Task
from alphaspace.tasks.kinds import get_kind
from alphaspace.world import GRID_SIZE, MAX_ROTATION, MAX_Z, Action, Plan, Scene


def episode_digest(scene: Scene, task: Task) -> int:
    return int.from_bytes(hashlib.blake2b((scene.to_json() + task.instruction).encode(), digest_size=8).digest(), "big")


class RandomPolicy:
    """Uniformly random in-range actions per episode, as many as the task's kind plans (``TaskKind.steps``;
    a count drawn from it when it allows several)."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.name = "random"

    def _plan(self, scene: Scene, task: Task) -> Plan:
        rng = random.Random(episode_digest(scene, task) ^ self.seed)
        steps = get_kind(task.kind).steps
        # A single count draws nothing, so a seven-step kind's random answers stay what they were.
        count = steps[0] if len(steps) == 1 else rng.choice(steps)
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
            for _ in range(count)
        )
        return Plan(actions, "Random actions.")

    def answer_batch(self, episodes: Sequence[EpisodeLike]) -> list[str]:
        return [tokens.encode_answer(self._plan(scene, task)) for scene, task in episodes]

    def plan(self, scene: Scene, task: Task) -> Plan:
        return self._plan(scene, task)

    def plan_batch(self, episodes: Sequence[EpisodeLike]) -> list[Plan]:
        return [self._plan(scene, task) for scene, task in episodes]
