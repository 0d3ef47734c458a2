import random
import re

import pytest

from alphaspace.errors import TaskError
from alphaspace.planner import plan
from alphaspace.tasks import Task, natural_phrase, parse_instruction, phrase, sample_episode
from alphaspace.tasks.language import REQUESTS, held_out_parts, kind_frames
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


def test_every_training_frame_and_request_appears():
    rng = random.Random(0)
    seen = set()
    for _ in range(1500):
        kind = rng.choice(list(kind_frames()))
        scene, task = sample_episode(rng, kind, get_profile("paper"))
        seen.update(task.family.split("/")[1:3])
        seen.update(natural_phrase(scene, task, rng, frames="natural").family.split("/")[1:3])
    held = held_out_parts()
    training = {name for table in (*kind_frames().values(), REQUESTS) for name in table if name not in held}
    assert training <= seen and not seen & held


def test_stack_in_sequence_names_the_base_first():
    scene = Scene((SceneObject("red", "cube", 10, 10, 5), SceneObject("blue", "star", 60, 60, 5)))
    task = parse_instruction(scene, "Stack the red cube and the blue star in sequence.")
    assert (task.kind, task.source, task.target) == ("stack", 1, 0)  # the star goes on the cube
    rng = random.Random(0)
    for _ in range(20):
        phrasing = phrase(scene, Task("stack", 1, 0), rng, frame="in-sequence", request="plain")
        assert re.fullmatch(
            r"Stack the (red cube|cube|red one) and the (blue star|star|blue one) in sequence\.", phrasing.text
        )
    actions = plan(scene, task).actions  # the oracle carries the star onto the cube
    assert (actions[0].x, actions[0].y) == (60, 60) and (actions[4].x, actions[4].y) == (10, 10)


def test_shape_alone_only_when_unique():
    scene = Scene(
        (
            SceneObject("red", "cube", 10, 10, 5),
            SceneObject("blue", "cube", 40, 40, 5),
            SceneObject("red", "star", 70, 70, 5),
        )
    )
    with pytest.raises(TaskError, match="2 objects in the scene match 'the cube'"):
        parse_instruction(scene, "Stack the cube on top of the star")
    assert parse_instruction(scene, "Stack the star and the red cube in sequence").target == 2
    assert parse_instruction(scene, "Put the blue one on the star").source == 1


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
    with pytest.raises(TaskError, match="'Juggle the red cube' matches none of our phrasings"):
        parse_instruction(scene, "Juggle the red cube")
    with pytest.raises(TaskError, match="no object in the scene match 'the purple cube'"):
        parse_instruction(scene, "Put the purple cube into the blue container")
    assert Task.from_dict(Task("move", 0, target_cell=(4, 5), instruction="x").to_dict()) == Task(
        "move", 0, target_cell=(4, 5), instruction="x"
    )
