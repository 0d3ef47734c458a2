"""The discrete action -> metric pose mapping, and damped-least-squares IK on the Panda."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from alphaspace.sim.mapping import action_pose, bin_to_degrees, cell_centre, euler_rotation, to_grid
from alphaspace.sim.robot import Kinematics
from alphaspace.sim.scene import build_model
from alphaspace.world import DEFAULT_ORIENTATION, UNIT_METRES, Scene, SceneObject


def test_rotation_bins_follow_eb_manipulation():
    assert bin_to_degrees(0) == -180
    assert bin_to_degrees(60) == 0
    assert bin_to_degrees(90) == 90
    assert bin_to_degrees(120) == 180


def test_default_orientation_is_top_down_closing_along_x():
    position, rotation = action_pose(0, 0, 0, *DEFAULT_ORIENTATION)
    assert np.allclose(rotation[:, 2], [0, 0, -1])  # fingers point down
    assert np.allclose(np.abs(rotation[:, 1]), [1, 0, 0])  # fingers close along the table's x
    assert np.allclose(position, [0.5 * UNIT_METRES, 0.5 * UNIT_METRES, 0])


def test_euler_is_extrinsic_xyz():
    # A yaw alone turns the x axis toward y; a roll alone turns y toward z.
    assert np.allclose(euler_rotation(0, 0, 90) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(euler_rotation(90, 0, 0) @ [0, 1, 0], [0, 0, 1])
    combined = euler_rotation(10, 20, 30)
    assert np.allclose(combined, euler_rotation(0, 0, 30) @ euler_rotation(0, 20, 0) @ euler_rotation(10, 0, 0))


def test_table_spans_the_grid():
    assert cell_centre(0, 0) == pytest.approx((0.0025, 0.0025))
    assert cell_centre(99, 99) == pytest.approx((0.4975, 0.4975))
    position, _ = action_pose(10, 20, 40, *DEFAULT_ORIENTATION)
    assert position[2] == pytest.approx(0.2)


@given(st.integers(0, 99), st.integers(0, 99), st.integers(0, 100))
def test_metres_and_grid_round_trip(x, y, z):
    position, _ = action_pose(x, y, z, *DEFAULT_ORIENTATION)
    assert to_grid(position) == pytest.approx((x, y, z))


@pytest.fixture(scope="module")
def kinematics():
    return Kinematics(build_model(Scene((SceneObject("red", "cube", 50, 50, 5),))))


def test_ik_reaches_top_down_poses_across_the_table(kinematics):
    from alphaspace.sim.execute import start_joints

    rng = np.random.default_rng(0)
    for _ in range(12):
        x, y, z = rng.integers(5, 95), rng.integers(5, 95), rng.integers(0, 60)
        position, rotation = action_pose(int(x), int(y), int(z), *DEFAULT_ORIENTATION)
        result = kinematics.solve(position, rotation, np.array(start_joints()), iterations=300)
        assert result.converged, (x, y, z, result.position_error)
        reached, reached_rotation = kinematics.tool_pose(result.joints)
        assert np.linalg.norm(reached - position) < 5e-4
        assert np.allclose(reached_rotation, rotation, atol=1e-2)
        assert np.all(result.joints >= kinematics.low) and np.all(result.joints <= kinematics.high)


def test_ik_reports_a_pose_out_of_reach(kinematics):
    from alphaspace.sim.execute import start_joints

    position, rotation = action_pose(50, 50, 0, *DEFAULT_ORIENTATION)
    result = kinematics.solve(position + np.array([1.2, 0, 0]), rotation, np.array(start_joints()), iterations=200)
    assert not result.converged
    assert result.position_error > 0.1


def test_moves_follow_a_straight_line():
    from alphaspace.sim.execute import Simulation

    simulation = Simulation(Scene((SceneObject("red", "cube", 80, 80, 5),)))
    start, _ = simulation.kinematics.tool_pose(simulation.commanded)
    goal, rotation = action_pose(70, 15, 10, *DEFAULT_ORIENTATION)
    path = simulation.plan_line(goal, rotation)
    assert path is not None and len(path) > 10
    direction = (goal - start) / np.linalg.norm(goal - start)
    for joints in path:
        point, point_rotation = simulation.kinematics.tool_pose(joints)
        offset = point - start
        assert np.linalg.norm(offset - offset.dot(direction) * direction) < 1e-3  # on the line
        assert np.allclose(point_rotation, rotation, atol=2e-2)  # pointing down all the way
    assert np.linalg.norm(simulation.kinematics.tool_pose(path[-1])[0] - goal) < 5e-4


def test_other_yaws_turn_the_closing_axis():
    _, rotation = action_pose(50, 50, 20, 0, 60, 60)  # yaw 0 degrees
    assert np.allclose(np.abs(rotation[:, 1]), [0, 1, 0])  # fingers now close along y
    assert np.allclose(rotation[:, 2], [0, 0, -1])
