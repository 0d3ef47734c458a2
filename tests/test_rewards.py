"""The physics-verified reward: oracle plans score 1 on every term, one fault costs its terms, and a
worker that crashes or hangs scores that answer 0 without stopping the batch."""

from __future__ import annotations

import dataclasses
import json
import os
import random
import time

import pytest

from alphaspace import planner, tokens
from alphaspace.tasks import sample_episode
from alphaspace.train.rewards import TERMS, RewardFunctions, RewardPool, Scored, score_answer
from alphaspace.world import Plan, get_profile


def episode_items(count, seed=0):
    rng = random.Random(seed)
    items = []
    for k in range(count):
        scene, task = sample_episode(rng, ("place", "stack", "move")[k % 3], get_profile("default"))
        items.append((scene, task, planner.plan(scene, task)))
    return items


def as_row(scene, task, answer):
    return scene.to_json(), json.dumps(task.to_dict()), answer


def with_action(plan, index, **changes):
    actions = list(plan.actions)
    actions[index] = dataclasses.replace(actions[index], **changes)
    return Plan(tuple(actions), plan.reasoning)


def test_oracle_plans_score_one_on_every_term():
    for scene, task, plan in episode_items(9):
        scored = score_answer(*as_row(scene, task, tokens.encode_answer(plan)))
        assert scored.terms == dict.fromkeys(TERMS, 1.0), (task.instruction, scored)


def test_one_fault_costs_its_terms():
    scene, task, plan = episode_items(1, seed=3)[0]
    full = score_answer(*as_row(scene, task, tokens.encode_answer(plan))).terms

    def terms(faulty):
        return score_answer(*as_row(scene, task, tokens.encode_answer(faulty))).terms

    elsewhere = (plan.actions[0].x + 20) % 100
    missed = terms(Plan(tuple(dataclasses.replace(a, x=elsewhere) if k < 4 else a for k, a in enumerate(plan.actions))))
    assert missed["grasped"] == 0 and missed["success"] == 0 and missed["valid"] == 1
    kept = terms(with_action(plan, 6, gripper=0))  # never opens: still held at the end
    assert kept["placed"] == 0 and kept["success"] == 0 and kept["grasped"] == 1
    low = terms(with_action(plan, 3, z=plan.actions[2].z))  # "lifts" by nothing
    assert low["lifted"] == 0
    unparsed = score_answer(*as_row(scene, task, "<think>no plan</think>"))
    assert unparsed.terms == dict.fromkeys(TERMS, 0.0)
    for faulty in (missed, kept, low):
        assert sum(faulty.values()) < sum(full.values())


def test_physics_on_a_share_agrees_with_the_kinematic_checker_on_oracle_plans():
    pool = RewardPool(workers=0, physics_fraction=0.5, seed=1)
    rows = [as_row(s, t, tokens.encode_answer(p)) for s, t, p in episode_items(6, seed=5)]
    scored = pool.score(rows)
    assert 0 < pool.stats.physics < 6 and pool.stats.agreed == pool.stats.physics
    assert all(s.terms["success"] == 1.0 for s in scored)
    again = RewardPool(workers=0, physics_fraction=0.5, seed=1)
    assert [s.judge for s in again.score(rows)] == [s.judge for s in scored]  # the same share each run


def crashing_scorer(scene_json: str, task_json: str, answer: str, physics: bool) -> Scored:
    """Dies on one answer, hangs on another, scores the rest."""
    if "CRASH" in answer:
        os._exit(3)
    if "HANG" in answer:
        time.sleep(60)
    return score_answer(scene_json, task_json, answer, physics)


def test_a_crashed_or_hung_worker_scores_zero_and_the_batch_goes_on():
    rows = [as_row(s, t, tokens.encode_answer(p)) for s, t, p in episode_items(4, seed=7)]
    rows[1] = (*rows[1][:2], "CRASH")
    rows[2] = (*rows[2][:2], "HANG")
    pool = RewardPool(workers=2, timeout=8.0, scorer=crashing_scorer)
    try:
        scored = pool.score(rows)
        assert [s.judge for s in scored] == ["kinematic", "failed", "failed", "kinematic"]
        assert scored[0].terms["success"] == scored[3].terms["success"] == 1.0
        assert pool.stats.failed == 2
        assert pool.score(rows[:1])[0].terms["success"] == 1.0  # a fresh pool after the hang
    finally:
        pool.close()


def test_reward_functions_score_a_batch_once_and_give_each_term():
    calls = []

    class Counting(RewardPool):
        def score(self, items):
            calls.append(len(items))
            return super().score(items)

    rows = [as_row(s, t, tokens.encode_answer(p)) for s, t, p in episode_items(3, seed=9)]
    functions = RewardFunctions(Counting(workers=0)).functions()
    scenes, tasks, answers = zip(*rows, strict=True)
    completions = [[{"role": "assistant", "content": a}] for a in answers]
    values = {f.__name__: f(completions=completions, scene=list(scenes), task=list(tasks)) for f in functions}
    assert values == {f"reward_{t}": [1.0, 1.0, 1.0] for t in TERMS}
    assert calls == [3]
    with pytest.raises(ValueError, match="unknown reward"):
        RewardFunctions(RewardPool(workers=0), ["succes"])
