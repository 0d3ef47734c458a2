"""The success conditions and the kinds that compose them, on hand-made final poses (no physics)."""

import math
import subprocess
import sys

from alphaspace.tasks import Task
from alphaspace.tasks import conditions as c
from alphaspace.tasks.conditions import ObjectPose
from alphaspace.tasks.kinds import get_kind, judge
from alphaspace.world import Scene, SceneObject

object_in_container = get_kind("place").success
object_on_target = get_kind("stack").success
object_at_cell = get_kind("move").success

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


def test_each_kind_composes_its_success_from_conditions_in_order():
    place, stack, move = Task("place", 0, 1), Task("stack", 0, 2), Task("move", 0, target_cell=(40, 40))
    assert [type(x) for x in get_kind("place").conditions(SCENE, place)] == [
        c.Upright,
        c.Released,
        c.InsideWalls,
        c.RestsIn,
    ]
    assert [type(x) for x in get_kind("stack").conditions(SCENE, stack)] == [
        c.StandsOnTable,
        c.Released,
        c.RestsOnAlone,
        c.FlatOnTop,
    ]
    assert [type(x) for x in get_kind("move").conditions(SCENE, move)] == [c.AloneOnTable, c.Upright, c.AtPoint]
    # The first condition that fails gives the reason: held and tipped over, the tipping is said.
    held = ObjectPose("red cube", (61, 58, 1), UPRIGHT, (1, "robot"))
    toppled_box = ObjectPose("blue container", (60, 60, 0), FALLEN, ("table",))
    assert c.all_hold(SCENE, poses(o0=held, o1=toppled_box), get_kind("place").conditions(SCENE, place), "ok") == (
        False,
        "the blue container tipped over (90 degrees)",
    )


def test_a_verdict_needs_no_simulator():
    """The conditions, the kinds' verdicts and the kinematic checker import neither MuJoCo nor the
    simulator: an oracle plan is judged kinematically with neither loaded."""
    code = """
import random, sys
from alphaspace import planner
from alphaspace.judging import kinematic_execute
from alphaspace.tasks import sample_episode
from alphaspace.world import get_profile
scene, task = sample_episode(random.Random(3), "place", get_profile("default"))
assert kinematic_execute(scene, task, planner.plan(scene, task)).success
assert "mujoco" not in sys.modules and "alphaspace.sim" not in sys.modules
"""
    subprocess.run([sys.executable, "-c", code], check=True)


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


def test_place_needs_the_container_upright():
    """The cube inside a container that tipped over: only ``Upright`` fails, and says so. No plan
    tips a container in the kinematic judge (it moves only what the gripper holds)."""
    inside = ObjectPose("red cube", (60, 60, 1), UPRIGHT, (1,))
    toppled_box = ObjectPose("blue container", (60, 60, 0), FALLEN, ("table",))
    verdict = object_in_container(SCENE, Task("place", 0, 1), poses(o0=inside, o1=toppled_box))
    assert verdict == (False, "the blue container tipped over (90 degrees)")


def test_place_rests_in_the_container_not_on_the_table():
    """Inside the walls and touching the container, the cube must not touch the table as well (the
    kinematic judge's poses touch one thing only, so only a pose shows it)."""
    inside_on_table = ObjectPose("red cube", (60, 60, 0), UPRIGHT, (1, "table"))
    verdict = object_in_container(SCENE, Task("place", 0, 1), poses(o0=inside_on_table))
    assert verdict == (False, "the red cube does not rest in the blue container (touching [1, 'table'])")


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


def test_stack_needs_the_object_flat_on_the_top():
    """Resting on the cylinder alone, the cube must lie flat on its top: not 3 units above it, not
    on its side, its centre not 4 units off. Only ``FlatOnTop`` fails in each; no plan leaves an
    object resting on another but not flat on its top in the kinematic judge."""
    task = Task("stack", 0, 2)
    above = ObjectPose("red cube", (30, 70, 13), UPRIGHT, (2,))
    on_its_side = ObjectPose("red cube", (30, 70, 10), FALLEN, (2,))
    off_centre = ObjectPose("red cube", (34, 70, 10), UPRIGHT, (2,))
    not_flat = "the red cube is not flat on the green cylinder's top"
    assert object_on_target(SCENE, task, poses(o0=above)) == (False, f"{not_flat} (gap 3.0, tilt 0)")
    assert object_on_target(SCENE, task, poses(o0=on_its_side)) == (False, f"{not_flat} (gap 0.0, tilt 90)")
    assert object_on_target(SCENE, task, poses(o0=off_centre)) == (
        False,
        "the red cube's centre is 4.0 units off the green cylinder's top",
    )


def test_stack_rests_on_the_target_alone():
    """Flat on the cylinder's top but touching the star too, the cube does not rest on the cylinder
    alone (the kinematic judge's poses touch one thing only, so only a pose shows it)."""
    also_on_star = ObjectPose("red cube", (30, 70, 10), UPRIGHT, (2, 3))
    assert object_on_target(SCENE, Task("stack", 0, 2), poses(o0=also_on_star)) == (
        False,
        "the red cube also rests on [3], not on the green cylinder alone",
    )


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
