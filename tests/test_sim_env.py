"""The Gymnasium environment alphaspace/Manipulation-v0."""

import gymnasium
import numpy as np
import pytest

import alphaspace.sim  # noqa: F401  (registers the environment)
from alphaspace.planner import plan


def test_reset_is_seeded_and_observations_fit_the_space():
    env = gymnasium.make("alphaspace/Manipulation-v0", kind="move")
    first, info = env.reset(seed=7)
    again, _ = env.reset(seed=7)
    assert first["prompt"] == again["prompt"] and "<desk>" in first["prompt"]
    assert np.array_equal(first["task"], again["task"])
    assert env.observation_space.contains(first)
    assert info["instruction"] in first["prompt"]
    other, _ = env.reset(seed=8)
    assert other["prompt"] != first["prompt"]
    env.close()


def test_the_hard_profile_keeps_every_object_in_the_observation():
    env = gymnasium.make("alphaspace/Manipulation-v0", kind="stack", profile="hard")
    observation, _ = env.reset(seed=3)
    scene = env.unwrapped.scene
    assert len(scene.objects) >= 8 and env.observation_space.contains(observation)
    present = observation["objects"][:, 0]
    assert present.sum() == len(scene.objects) and present[: len(scene.objects)].all()
    heights = [obj.height for obj in scene.objects]
    assert observation["objects"][: len(scene.objects), 6].tolist() == heights
    env.close()


def test_oracle_actions_earn_the_reward():
    env = gymnasium.make("alphaspace/Manipulation-v0", kind="place")
    env.reset(seed=3)
    inner = env.unwrapped
    rewards, terminated = [], False
    for action in plan(inner.scene, inner.task).actions:
        observation, reward, terminated, truncated, info = env.step(np.array(action.to_list()))
        rewards.append(reward)
        assert not truncated
    assert rewards == [0.0] * 6 + [1.0] and terminated, info
    assert info["check"] == "object_in_container"
    source = inner.task.source
    container = inner.scene.objects[inner.task.target]
    assert observation["objects"][source][3:5] == pytest.approx((container.x, container.y), abs=7)


def test_bad_actions_and_truncation():
    env = gymnasium.make("alphaspace/Manipulation-v0", kind="stack", max_steps=2)
    env.reset(seed=1)
    _, reward, terminated, truncated, info = env.step(np.array([120, 5, 5, 0, 60, 90, 1]))
    assert info["status"] == "outside-workspace" and reward == 0 and not terminated and not truncated
    _, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert truncated and not terminated
