import math
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from alphaspace.errors import ActionError, ConstraintError, SceneError
from alphaspace.world import (
    COLORS,
    GRASPABLE_SHAPES,
    SHAPE_GEOMETRY,
    SHAPES,
    Action,
    Cell,
    Scene,
    SceneObject,
    fine_to_cell,
    get_profile,
    place_objects,
)


@given(st.integers(0, 99), st.integers(0, 99))
def test_fine_cell_round_trip(x, y):
    cell = fine_to_cell(x, y)
    assert cell.fine == (x, y)
    assert (cell.coarse_row, cell.local_row) == (x // 4, x % 4)
    assert (cell.coarse_col, cell.local_col) == (y // 4, y % 4)


def test_cell_bounds():
    assert Cell(24, 24, 3, 3).fine == (99, 99)
    with pytest.raises(SceneError, match=r"coarse_row must be in \[0, 24\], got 25"):
        Cell(25, 0, 0, 0)
    with pytest.raises(SceneError, match="local_col"):
        Cell(0, 0, 0, 4)


def test_object_errors_name_the_value_and_range():
    with pytest.raises(SceneError, match="unknown colour 'pink'"):
        SceneObject("pink", "cube", 1, 1, 3)
    with pytest.raises(SceneError, match="unknown shape 'sphere'"):
        SceneObject("red", "sphere", 1, 1, 3)
    with pytest.raises(SceneError, match=r"x must be in \[0, 99\], got 100"):
        SceneObject("red", "cube", 100, 1, 3)
    with pytest.raises(SceneError, match=r"height of the red cube must be in \[1, 30\], got 31"):
        SceneObject("red", "cube", 1, 1, 31)
    with pytest.raises(SceneError, match="integer"):
        SceneObject("red", "cube", 1.5, 1, 3)


def test_scene_rejects_duplicates_and_round_trips_json():
    cube = SceneObject("red", "cube", 10, 10, 5)
    with pytest.raises(SceneError, match="both the red cube"):
        Scene((cube, SceneObject("red", "cube", 50, 50, 5)))
    scene = Scene((cube, SceneObject("blue", "container", 50, 50, 6)), "paper")
    assert Scene.from_json(scene.to_json()) == scene
    with pytest.raises(SceneError, match="lacks height"):
        Scene.from_dict({"objects": [{"color": "red", "shape": "cube", "x": 1, "y": 2}]})
    with pytest.raises(SceneError, match="does not parse"):
        Scene.from_json("{nope")


def test_action_ranges():
    assert Action(99, 0, 100, 120, 0, 60, 1).to_list() == [99, 0, 100, 120, 0, 60, 1]
    with pytest.raises(ActionError, match=r"z must be in \[0, 100\], got 101"):
        Action(0, 0, 101, 0, 60, 90, 1)
    with pytest.raises(ActionError, match=r"yaw must be in \[0, 120\], got 121"):
        Action(0, 0, 1, 0, 60, 121, 1)
    with pytest.raises(ActionError, match="gripper"):
        Action(0, 0, 1, 0, 60, 90, 2)
    with pytest.raises(ActionError, match="7 values"):
        Action.from_list([1, 2, 3])


@pytest.mark.parametrize("name", ["paper", "default"])
def test_sampled_scenes_meet_their_profile(name):
    profile = get_profile(name)
    rng = random.Random(5)
    for _ in range(200):
        identities = [(rng.choice(list(COLORS)), shape, 5) for shape in rng.sample(SHAPES, 5)]
        scene = place_objects(rng, identities, profile)
        assert profile.violations(scene) == []


def test_default_profile_leaves_room_for_the_fingers():
    profile = get_profile("default")
    for shape in GRASPABLE_SHAPES:
        assert SHAPE_GEOMETRY[shape].width < 16  # narrower than the open gripper
        for other in SHAPES:
            # the open fingers (11 units from the grasp centre) stay clear of the neighbour's footprint
            assert profile.required_distance(shape, other) >= 11 + SHAPE_GEOMETRY[other].radius
    assert get_profile("paper").required_distance("cube", "cube") == 4


def test_profile_reports_violations():
    profile = get_profile("default")
    scene = Scene(
        (
            SceneObject("red", "cube", 50, 50, 2),
            SceneObject("blue", "cube", 52, 50, 5),
            SceneObject("red", "star", 0, 0, 5),
        )
    )
    kinds = {message.split(":")[0] for message in profile.violations(scene)}
    assert kinds == {"object-count", "height", "spacing", "edge"}
    assert profile.violations(scene)[0].startswith("object-count: 3 objects, allowed [4, 7]")
    assert math.isclose(profile.required_distance("cube", "cube"), 18.75)  # finger reach 13.5 + 4.25 + 1


def test_too_many_objects_for_the_table():
    identities = [(color, shape, 5) for color in COLORS for shape in ("container", "cube")]
    with pytest.raises(ConstraintError, match=r"38 objects need about .* the table has about"):
        place_objects(random.Random(0), identities, get_profile("default"))
    crowded = [(color, "container", 5) for color in list(COLORS)[:5]]  # 12 cm boxes: at most 4 fit
    with pytest.raises(ConstraintError, match="could not place 5 objects under profile 'default'"):
        place_objects(random.Random(0), crowded, get_profile("default"), attempts=3)


def test_unknown_profile():
    with pytest.raises(SceneError, match="unknown profile 'huge'; allowed: paper, default"):
        get_profile("huge")
