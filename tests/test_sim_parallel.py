"""Parallel evaluation gives the same outcomes for any number of worker processes."""

import random

from alphaspace.planner import plan, published_plan
from alphaspace.sim import evaluate
from alphaspace.tasks import sample_episode
from alphaspace.world import get_profile


def test_identical_results_for_any_worker_count():
    episodes = []
    for seed, kind in enumerate(("place", "stack", "move", "stack")):
        rng = random.Random(seed)
        scene, task = sample_episode(rng, kind, get_profile("default"))
        episodes.append((scene, task, plan(scene, task) if seed % 2 == 0 else published_plan(scene, task, rng)))
    serial = [o.to_dict() for o in evaluate(episodes, workers=1)]
    parallel = [o.to_dict() for o in evaluate(episodes, workers=2)]
    assert serial == parallel
    assert [o["success"] for o in serial][0::2] == [True, True]
