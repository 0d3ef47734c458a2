"""The named success checks, on hand-made final poses (no physics)."""

import math

from alphaspace.sim.checks import CHECKS, ObjectPose, judge, object_at_cell, object_in_container, object_on_target
from alphaspace.tasks import Task
from alphaspace.world import Scene, SceneObject

UPRIGHT = (1.0, 0.0, 0.0, 0.0)
FALLEN = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)
SCENE = Scene(
    (
        SceneObject("red", "cube", 20, 20, 6),
        SceneObject("blue", "container", 60, 60, 8),
        SceneObject("green", "cylinder", 30, 70, 10),
        SceneObject("gray", "star", 80, 20, 5),
    )
)


def poses(**changes):
    base = {
        0: ObjectPose("red cube", (20, 20, 0), UPRIGHT, ("table",)),
        1: ObjectPose("blue container", (60, 60, 0), UPRIGHT, ("table",)),
        2: ObjectPose("green cylinder", (30, 70, 0), UPRIGHT, ("table",)),
        3: ObjectPose("gray star", (80, 20, 0), UPRIGHT, ("table",)),
    }
    for key, pose in changes.items():
        base[int(key[1:])] = pose
    return [base[i] for i in range(4)]


def test_each_kind_has_its_own_named_check():
    from alphaspace.tasks.kinds import get_kind

    expected = {"place": object_in_container, "stack": object_on_target, "move": object_at_cell}
    for name, check in expected.items():
        assert CHECKS[get_kind(name).check_name] is check


def test_place_inside_the_walls():
    task = Task("place", 0, 1)
    inside = ObjectPose("red cube", (61, 58, 1), UPRIGHT, (1,))
    assert object_in_container(SCENE, task, poses(o0=inside))[0]
    assert judge(SCENE, task, poses(o0=inside))[:2] == (True, "object_in_container")


def test_place_says_no():
    task = Task("place", 0, 1)
    beside = ObjectPose("red cube", (75, 60, 0), UPRIGHT, ("table",))
    held = ObjectPose("red cube", (60, 60, 3), UPRIGHT, ("robot",))
    on_rim = ObjectPose("red cube", (60, 60, 9), UPRIGHT, (1,))
    toppled_box = ObjectPose("blue container", (60, 60, 0), FALLEN, ("table",))
    inside = ObjectPose("red cube", (60, 60, 1), UPRIGHT, (1,))
    assert not object_in_container(SCENE, task, poses(o0=beside))[0]
    assert not object_in_container(SCENE, task, poses(o0=held))[0]
    assert not object_in_container(SCENE, task, poses(o0=on_rim))[0]
    assert not object_in_container(SCENE, task, poses(o0=inside, o1=toppled_box))[0]


def test_stack_on_the_target_top():
    task = Task("stack", 0, 2)
    on_top = ObjectPose("red cube", (30.5, 69.5, 10.1), UPRIGHT, (2,))
    ok, reason = object_on_target(SCENE, task, poses(o0=on_top))
    assert ok, reason


def test_stack_says_no():
    task = Task("stack", 0, 2)
    on_table = ObjectPose("red cube", (30, 78, 0), UPRIGHT, ("table",))
    on_other = ObjectPose("red cube", (80, 20, 5), UPRIGHT, (3,))
    leaning = ObjectPose("red cube", (30, 74, 6), FALLEN, (2, "table"))
    still_held = ObjectPose("red cube", (30, 70, 11), UPRIGHT, (2, "robot"))
    fallen_target = ObjectPose("green cylinder", (30, 70, 0), FALLEN, ("table",))
    on_top = ObjectPose("red cube", (30, 70, 10), UPRIGHT, (2,))
    for pose in (on_table, on_other, leaning, still_held):
        assert not object_on_target(SCENE, task, poses(o0=pose))[0]
    assert not object_on_target(SCENE, task, poses(o0=on_top, o2=fallen_target))[0]


def test_move_within_tolerance():
    task = Task("move", 0, target_cell=(50, 10))
    near = ObjectPose("red cube", (51.2, 10.9, 0), UPRIGHT, ("table",))
    far = ObjectPose("red cube", (53, 10, 0), UPRIGHT, ("table",))
    fallen = ObjectPose("red cube", (50, 10, 0), FALLEN, ("table",))
    on_object = ObjectPose("red cube", (50, 10, 5), UPRIGHT, (3,))
    assert object_at_cell(SCENE, task, poses(o0=near))[0]
    assert not object_at_cell(SCENE, task, poses(o0=far))[0]
    assert not object_at_cell(SCENE, task, poses(o0=fallen))[0]
    assert not object_at_cell(SCENE, task, poses(o0=on_object))[0]


def test_pose_tilt():
    assert ObjectPose("x", (0, 0, 0), UPRIGHT, ()).tilt == 0
    assert round(ObjectPose("x", (0, 0, 0), FALLEN, ()).tilt) == 90
