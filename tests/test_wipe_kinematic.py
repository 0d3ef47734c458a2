"""The kinematic judge's wipe (``judging.kinematic``): the oracle's sweep wipes the target area; a
sweep beside the area or held above contact wipes nothing and fails; the spots a step reports are
those its sponge's underside covered; the areas are flush with the table (no collision, nothing lands
on them) and the sponge dragged at the grasp height does not enter the table."""

import math
import random

import pytest

from alphaspace.judging import KinematicEpisode, kinematic_execute
from alphaspace.planner import plan
from alphaspace.shapes import dirt_spots
from alphaspace.tasks import Task, sample_episode, sample_spatial_episode
from alphaspace.tasks.conditions import TABLE
from alphaspace.world import (
    CLOSED,
    DIRT_LEFT,
    DIRT_SPOTS,
    GRID_SIZE,
    OPEN,
    SPONGE,
    SPONGE_SIZE,
    Action,
    Plan,
    Scene,
    SceneObject,
    get_profile,
)

SEEDS = range(30)
COLLIDED = "collided"


def episodes() -> list[tuple[Scene, Task]]:
    """30 sampled wipe episodes and 30 EB-like ones (the sponge and two areas of one outline)."""
    profile = get_profile("default")
    drawn = [sample_episode(random.Random(seed), "wipe", profile, references=0.5) for seed in SEEDS]
    drawn += [sample_spatial_episode(random.Random(seed), "wipe", profile, eb_wording=True) for seed in SEEDS]
    return drawn


EPISODES = episodes()


def gone(outcome) -> set[int]:
    return set().union(*(step.wiped for step in outcome.steps))


def test_the_oracle_wipes_every_sampled_area():
    for scene, task in EPISODES:
        outcome = kinematic_execute(scene, task, plan(scene, task))
        assert outcome.success, outcome.describe()
        assert outcome.statuses() == ["reached"] * 7, outcome.describe()
        assert DIRT_SPOTS - len(gone(outcome)) <= DIRT_LEFT
        # each spot is reported once, by the step that wiped it first, and only the sweep wipes
        reported = [spot for step in outcome.steps for spot in step.wiped]
        assert len(reported) == len(set(reported))
        assert all(not step.wiped for step in outcome.steps[:5])
        assert outcome.steps[6].wiped and "dirt spot" in outcome.steps[6].message
        for step in outcome.steps:
            assert list(step.wiped) == sorted(step.wiped)
            assert all(0 <= spot < DIRT_SPOTS for spot in step.wiped)
            assert ("Wiped" in step.message) == bool(step.wiped)


def shifted(action: Action, dx: int, dy: int, dz: int = 0) -> Action:
    return Action(action.x + dx, action.y + dy, action.z + dz, action.roll, action.pitch, action.yaw, action.gripper)


def test_a_sweep_beside_the_area_wipes_nothing():
    missed = 0
    for scene, task in EPISODES[len(SEEDS) :]:  # the sponge and two areas: nothing else to strike
        actions = list(plan(scene, task).actions)
        start, end = actions[-2], actions[-1]
        # 30 units across the sweep: beyond the area's outline and the sponge's reach either side
        length = math.hypot(end.x - start.x, end.y - start.y)
        across = (-(end.y - start.y) / length, (end.x - start.x) / length)
        for sign in (1, -1):
            dx, dy = round(sign * 30 * across[0]), round(sign * 30 * across[1])
            if all(0 <= a.x + dx < GRID_SIZE and 0 <= a.y + dy < GRID_SIZE for a in (start, end)):
                break
        else:
            continue
        actions[-2:] = [shifted(start, dx, dy), shifted(end, dx, dy)]
        outcome = kinematic_execute(scene, task, Plan(tuple(actions), ""))
        assert not outcome.success, outcome.describe()
        assert f"{DIRT_SPOTS} of the {DIRT_SPOTS} spots remain" in outcome.reason
        assert not gone(outcome)
        assert COLLIDED not in outcome.statuses()
        missed += 1
    assert missed >= 20


def test_a_sweep_above_contact_wipes_nothing():
    for scene, task in EPISODES[::3]:
        actions = list(plan(scene, task).actions)
        actions[-2:] = [shifted(action, 0, 0, 3) for action in actions[-2:]]
        outcome = kinematic_execute(scene, task, Plan(tuple(actions), ""))
        assert not outcome.success, outcome.describe()
        assert "spots remain" in outcome.reason
        assert not gone(outcome)
        assert all("Wiped" not in step.message for step in outcome.steps)


# An unturned rectangle (30 x 12, its long side along x) and the sponge (8 along x, 12 along y).
AREA = SceneObject("yellow", "rectangle area", 50, 50, 1)
SPONGE_OBJECT = SceneObject("blue", SPONGE, 50, 80, SPONGE_SIZE[2])
FLAT = Scene((SPONGE_OBJECT, AREA))
FLAT_TASK = Task("wipe", source=0, target=1, instruction="wipe the yellow rectangle area")


def wipe_plan(start: tuple[int, int], end: tuple[int, int], yaw: int = 90, z: int = 1) -> Plan:
    """Grasp the sponge at Z=1, lift it, lower it at ``start`` at ``yaw``, drag it to ``end``."""
    sx, sy = SPONGE_OBJECT.x, SPONGE_OBJECT.y
    return Plan(
        (
            Action(sx, sy, 12, 0, 60, 90, OPEN),
            Action(sx, sy, 1, 0, 60, 90, OPEN),
            Action(sx, sy, 1, 0, 60, 90, CLOSED),
            Action(sx, sy, 12, 0, 60, 90, CLOSED),
            Action(*start, 12, 0, 60, yaw, CLOSED),
            Action(*start, z, 0, 60, yaw, CLOSED),
            Action(*end, z, 0, 60, yaw, CLOSED),
        ),
        "",
    )


def under(spots, x0: float, x1: float, y: float, half_x: float, half_y: float) -> set[int]:
    """The spots a box ``2 half_x`` by ``2 half_y``, unturned, covers dragged from (x0, y) to (x1, y)."""
    low, high = min(x0, x1) - half_x, max(x0, x1) + half_x
    return {k for k, (px, py) in enumerate(spots) if low <= px <= high and abs(py - y) <= half_y}


def test_the_wiped_spots_are_those_the_sponge_covered():
    spots = dirt_spots(AREA)
    half_x, half_y = SPONGE_SIZE[0] / 2, SPONGE_SIZE[1] / 2
    # lowered at the area's right end 3 units off its axis, dragged to its centre: about a third
    outcome = kinematic_execute(FLAT, FLAT_TASK, wipe_plan((65, 53), (50, 53)))
    assert outcome.statuses() == ["reached"] * 7, outcome.describe()
    first, rest = set(outcome.steps[5].wiped), set(outcome.steps[6].wiped)
    assert first == under(spots, 65, 65, 53, half_x, half_y)
    assert first | rest == under(spots, 65, 50, 53, half_x, half_y)
    assert not first & rest
    count = len(first | rest)
    assert 5 < count < DIRT_SPOTS - DIRT_LEFT  # a part of the area: not enough
    assert not outcome.success
    assert f"{DIRT_SPOTS - count} of the {DIRT_SPOTS} spots remain" in outcome.reason
    assert outcome.steps[6].message == f"Reached [50, 53, 1]. Wiped {len(rest)} dirt spots."


def test_a_turned_sponge_wipes_its_turned_footprint():
    spots = dirt_spots(AREA)
    # yaw bin 60: the hand turned 90 degrees clockwise, the sponge's 12-unit side along x
    outcome = kinematic_execute(FLAT, FLAT_TASK, wipe_plan((62, 50), (38, 50), yaw=60))
    assert outcome.statuses() == ["reached"] * 7, outcome.describe()
    assert gone(outcome) == under(spots, 62, 38, 50, SPONGE_SIZE[1] / 2, SPONGE_SIZE[0] / 2)
    # bin 105: 45 degrees counter-clockwise; a spot is under it where its offset, turned back, is
    outcome = kinematic_execute(FLAT, FLAT_TASK, wipe_plan((50, 50), (50, 50), yaw=105))
    cos = sin = math.sqrt(0.5)
    expected = {
        k
        for k, (px, py) in enumerate(spots)
        if abs(cos * (px - 50) + sin * (py - 50)) <= SPONGE_SIZE[0] / 2
        and abs(cos * (py - 50) - sin * (px - 50)) <= SPONGE_SIZE[1] / 2
    }
    assert gone(outcome) == expected and expected


@pytest.mark.parametrize("z", [1, 2])
def test_the_sponge_drags_on_the_table_and_over_the_area(z):
    outcome = kinematic_execute(FLAT, FLAT_TASK, wipe_plan((65, 50), (35, 50), z=z))
    assert outcome.statuses() == ["reached"] * 7, outcome.describe()
    assert all("Collided" not in step.message for step in outcome.steps)
    assert outcome.success
    sponge, area = outcome.final_poses
    assert sponge.position == (35, 50, z - 1)  # its underside on the table at Z=1
    assert area.position == (AREA.x, AREA.y, 0.0)


def test_an_object_dropped_over_an_area_lands_on_the_table():
    actions = list(wipe_plan((50, 50), (50, 50), z=5).actions)
    actions.append(Action(50, 50, 5, 0, 60, 90, OPEN))
    outcome = kinematic_execute(FLAT, FLAT_TASK, Plan(tuple(actions), ""))
    assert outcome.statuses() == ["reached"] * 8, outcome.describe()
    sponge, area = outcome.final_poses
    assert sponge.position == (50, 50, 0.0)
    assert sponge.touching == (TABLE,)
    assert area.position == (AREA.x, AREA.y, 0.0)


def test_a_moved_area_carries_its_spots():
    spots = dirt_spots(AREA)
    episode = KinematicEpisode(FLAT, FLAT_TASK)
    episode.move_object(1, 0.0, -8.0)  # the area moves; the sweep along y=50 covers its top third
    for action in wipe_plan((65, 50), (35, 50)).actions:
        episode.step(action)
    outcome = episode.outcome()
    expected = {k for k, (px, py) in enumerate(spots) if py - 8 >= 44}
    assert gone(outcome) == expected and 5 < len(expected) < DIRT_SPOTS - DIRT_LEFT
    assert not outcome.success
