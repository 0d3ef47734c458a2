"""The kinematic checker: same interface as physics, and the same verdicts on oracle plans."""

import random

import pytest

from alphaspace.judging import kinematic_execute
from alphaspace.planner import plan
from alphaspace.sim import execute
from alphaspace.tasks import Task, sample_episode
from alphaspace.world import OPEN, Action, Plan, get_profile

EPISODES = [
    sample_episode(random.Random(seed), kind, get_profile("default"))
    for seed in (1, 2)
    for kind in ("place", "stack", "move")
]


@pytest.mark.parametrize("index", range(len(EPISODES)))
def test_kinematic_agrees_with_physics_on_oracle_plans(index):
    scene, task = EPISODES[index]
    oracle = plan(scene, task)
    physics, kinematic = execute(scene, task, oracle), kinematic_execute(scene, task, oracle)
    assert physics.success and kinematic.success, (physics.describe(), kinematic.describe())
    assert kinematic.check == physics.check and kinematic.judge == "kinematic"
    assert kinematic.statuses() == physics.statuses()
    for seen, expected in zip(kinematic.final_poses, physics.final_poses, strict=True):
        assert seen.position == pytest.approx(expected.position, abs=2.0)


def test_kinematic_says_no_as_physics_does():
    scene, task = EPISODES[0]  # a place
    oracle = plan(scene, task)
    never_closed = Plan(tuple(Action(**{**a.__dict__, "gripper": OPEN}) for a in oracle.actions))
    wrong_target = plan(scene, Task("move", task.source, target_cell=(task.target_cell or (50, 50))))
    for bad in (never_closed, wrong_target, Plan(())):
        assert not kinematic_execute(scene, task, bad).success


def test_kinematic_feedback_for_bad_steps():
    scene, task = EPISODES[2]
    outcome = kinematic_execute(scene, task, [[200, 0, 0, 0, 60, 90, 1], [1, 2], [10, 10, 10, 0, 0, 0, 1]])
    assert outcome.statuses() == ["outside-workspace", "invalid", "unreachable"]
