"""The oracle: the planner's exact plan, and its refusal of a request that cannot be done."""

from __future__ import annotations

from collections.abc import Sequence

from alphaspace import planner
from alphaspace.policies.base import EpisodeLike
from alphaspace.tasks import Impossible, Task
from alphaspace.world import Plan, Refusal, Scene


class OraclePolicy:
    name = "oracle"

    def plan(self, scene: Scene, task: Task | Impossible) -> Plan | Refusal:
        return planner.refuse(scene, task) if isinstance(task, Impossible) else planner.plan(scene, task)

    def plan_batch(self, episodes: Sequence[EpisodeLike]) -> list[Plan | Refusal]:
        return [self.plan(scene, task) for scene, task in episodes]
