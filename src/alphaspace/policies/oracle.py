"""The oracle: the planner's exact plan."""

from __future__ import annotations

from collections.abc import Sequence

from alphaspace import planner
from alphaspace.policies.base import EpisodeLike
from alphaspace.tasks import Task
from alphaspace.world import Plan, Scene


class OraclePolicy:
    name = "oracle"

    def plan(self, scene: Scene, task: Task) -> Plan:
        return planner.plan(scene, task)

    def plan_batch(self, episodes: Sequence[EpisodeLike]) -> list[Plan]:
        return [planner.plan(scene, task) for scene, task in episodes]
