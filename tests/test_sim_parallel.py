"""Parallel evaluation gives the same outcomes for any number of worker processes."""

import json
import os
import random

from alphaspace.planner import plan, published_plan
from alphaspace.sim import evaluate
from alphaspace.sim.parallel import CHUNK
from alphaspace.tasks import sample_episode
from alphaspace.world import get_profile


def test_identical_results_for_any_worker_count():
    """More episodes than one chunk, so that both workers judge some: the outcomes still come back in
    the episodes' order."""
    episodes = []
    kinds = ("place", "stack", "move")
    for seed in range(2 * CHUNK + 1):
        rng = random.Random(seed)
        scene, task = sample_episode(rng, kinds[seed % 3], get_profile("default"))
        episodes.append((scene, task, plan(scene, task) if seed % 2 == 0 else published_plan(scene, task, rng)))
    serial = [o.to_dict() for o in evaluate(episodes, workers=1)]
    processes: list[int] = []
    parallel = [o.to_dict() for o in evaluate(episodes, workers=2, processes=processes)]
    assert len(set(processes)) == 2 and os.getpid() not in processes
    assert serial == parallel
    assert len({json.dumps(o, sort_keys=True) for o in serial}) == len(serial)  # an order that can be told apart
    assert all(o["success"] for o in serial[0::2])
