import random

import pytest

from alphaspace.errors import TaskError
from alphaspace.tasks import PHRASINGS, Task, object_name, parse_instruction, sample_episode
from alphaspace.world import Scene, SceneObject, get_profile


def test_episodes_hold_their_objects(episodes):
    for scene, task in episodes:
        task.check(scene)
        assert 4 <= len(scene.objects) <= 7
        source = scene.objects[task.source]
        assert not source.is_container
        if task.kind == "place":
            assert scene.objects[task.target].is_container
        elif task.kind == "stack":
            assert not scene.objects[task.target].is_container
        else:
            profile = get_profile(scene.profile)
            assert profile.is_free(scene, *task.target_cell, source.shape, task.source)


def test_unique_variant_has_no_repeated_shapes():
    rng = random.Random(3)
    for _ in range(100):
        scene, _ = sample_episode(rng, "stack", get_profile("default"), unique=True)
        shapes = [o.shape for o in scene.objects if not o.is_container]
        assert len(shapes) == len(set(shapes))


def test_instructions_round_trip_through_the_parser(episodes):
    for scene, task in episodes:
        parsed = parse_instruction(scene, task.instruction)
        assert (parsed.kind, parsed.source, parsed.target, parsed.target_cell) == (
            task.kind,
            task.source,
            task.target,
            task.target_cell,
        )


def test_all_phrasings_appear():
    rng = random.Random(0)
    seen = set()
    for _ in range(400):
        kind = rng.choice(list(PHRASINGS))
        _, task = sample_episode(rng, kind, get_profile("paper"))
        seen.add(task.instruction.split(" the ")[0])
    assert {"Pick up", "Stack", "Move", "Put", "Place"} <= seen


def test_shape_alone_only_when_unique():
    scene = Scene(
        (
            SceneObject("red", "cube", 10, 10, 5),
            SceneObject("blue", "cube", 40, 40, 5),
            SceneObject("red", "star", 70, 70, 5),
        )
    )
    assert object_name(scene, 0, shape_only=True) == "red cube"
    assert object_name(scene, 2, shape_only=True) == "star"
    with pytest.raises(TaskError, match="2 objects in the scene match 'cube'"):
        parse_instruction(scene, "Stack the cube on top of the star")
    assert parse_instruction(scene, "Stack the red cube and the star in sequence").target == 2


def test_task_errors():
    scene = Scene((SceneObject("red", "cube", 10, 10, 5), SceneObject("blue", "container", 60, 60, 5)))
    with pytest.raises(TaskError, match="unknown task kind 'throw'"):
        Task("throw", 0, 1)
    with pytest.raises(TaskError, match="stack target must not be a container"):
        Task("stack", 0, 1).check(scene)
    with pytest.raises(TaskError, match="source must be graspable"):
        Task("place", 1, 0).check(scene)
    with pytest.raises(TaskError, match="target cell"):
        Task("move", 0, target_cell=(100, 3)).check(scene)
    with pytest.raises(TaskError, match="not understood"):
        parse_instruction(scene, "Juggle the red cube")
    assert Task.from_dict(Task("move", 0, target_cell=(4, 5), instruction="x").to_dict()) == Task(
        "move", 0, target_cell=(4, 5), instruction="x"
    )
