"""Physics execution on the simulated Panda: oracle plans succeed, the judge says no to wrong plans,
and bad input becomes feedback, never a crash."""

import mujoco
import pytest

from alphaspace.planner import plan
from alphaspace.sim import execute
from alphaspace.sim.execute import Simulation
from alphaspace.sim.robot import SimulationError
from alphaspace.sim.scene import build_model, build_spec
from alphaspace.tasks import Task
from alphaspace.world import OPEN, SHAPE_GEOMETRY, SHAPES, UNIT_METRES, Action, Plan, Scene, SceneObject

SCENE = Scene(
    (
        SceneObject("red", "cube", 30, 30, 6),
        SceneObject("blue", "container", 30, 72, 6),
        SceneObject("green", "cylinder", 75, 50, 8),
        SceneObject("gray", "star", 75, 20, 5),
    )
)
PLACE = Task("place", 0, 1, instruction="Put the red cube into the blue container")
STACK = Task("stack", 0, 2, instruction="Stack the red cube on top of the green cylinder")
MOVE = Task("move", 0, target_cell=(55, 40), instruction="Move the red cube to [55, 40]")


@pytest.mark.parametrize("task", [PLACE, STACK, MOVE], ids=lambda t: t.kind)
def test_oracle_plans_succeed_in_physics(task):
    outcome = execute(SCENE, task, plan(SCENE, task))
    assert outcome.success, outcome.describe()
    assert outcome.statuses() == ["reached"] * 7
    assert "Grasped the red cube" in outcome.steps[2].message
    assert (
        outcome.check
        == {"place": "object_in_container", "stack": "object_on_target", "move": "object_at_cell"}[task.kind]
    )


def _with(plan_, **changes):
    return Plan(tuple(Action(**{**a.__dict__, **changes}) for a in plan_.actions))


def test_a_plan_that_never_closes_the_gripper_fails():
    outcome = execute(SCENE, PLACE, _with(plan(SCENE, PLACE), gripper=OPEN))
    assert not outcome.success
    assert "not inside" in outcome.reason
    assert outcome.final_poses[0].position == pytest.approx((30, 30, 0), abs=0.5)  # never moved


def test_a_release_beside_the_container_fails():
    oracle = plan(SCENE, PLACE).actions
    beside = [*oracle[:4], *(Action(55, 72, a.z, a.roll, a.pitch, a.yaw, a.gripper) for a in oracle[4:])]
    outcome = execute(SCENE, PLACE, Plan(tuple(beside)))
    assert not outcome.success, outcome.describe()
    assert outcome.final_poses[0].touching == ("table",)


def test_stacking_on_the_wrong_object_fails():
    wrong = plan(SCENE, Task("stack", 0, 3))  # onto the star
    outcome = execute(SCENE, STACK, wrong)
    assert not outcome.success
    assert 3 in outcome.final_poses[0].touching
    assert "does not touch the green cylinder" in outcome.reason


def test_grasps_hold_by_friction_only():
    model = build_model(SCENE)
    # The only equality constraint is the Menagerie's coupling of the two fingers: no welds.
    assert model.neq == 1 and model.eq_type[0] == mujoco.mjtEq.mjEQ_JOINT
    simulation = Simulation(SCENE)
    for number, action in enumerate(plan(SCENE, MOVE).actions[:4], start=1):
        simulation.step(action, number)
    assert simulation.held == 0
    lifted = simulation.data.xpos[simulation.object_bodies[0]][2] / UNIT_METRES
    assert lifted > 5  # carried up by the fingers' contact forces


def test_collisions_and_unreachable_poses_are_feedback():
    steps = [
        [75, 50, 20, 0, 60, 90, 0],  # close the gripper above the cylinder
        [75, 50, 2, 0, 60, 90, 0],  # push down onto it
        [40, 40, 0, 60, 60, 90, 1],  # roll 0: fingers pointing up at the table top
    ]
    outcome = execute(SCENE, PLACE, steps)
    assert outcome.statuses() == ["reached", "collided", "unreachable"]
    assert outcome.steps[1].message == "Collided with the green cylinder."
    assert outcome.steps[2].message == "Could not find a path."
    assert not outcome.success


def test_bad_actions_are_feedback_not_crashes():
    steps = [
        [150, 20, 10, 0, 60, 90, 1],
        [10, 10, 10.5, 0, 60, 90, 1],
        [1, 2, 3],
        [10, 10, 10, 0, 60, 90, 3],
        "not an action",
        *([[20, 50, 30, 0, 60, 90, 1]] * 12),
    ]
    outcome = execute(SCENE, MOVE, steps)
    statuses = outcome.statuses()
    assert statuses[:5] == ["outside-workspace", "invalid", "invalid", "invalid", "invalid"]
    assert statuses[5:15] == ["reached"] * 10
    assert statuses[15:] == ["skipped", "skipped"]
    assert not outcome.success
    assert outcome.sim_time < 20  # every action has bounded simulated time


def test_an_empty_plan_is_judged():
    outcome = execute(SCENE, STACK, [])
    assert not outcome.success and outcome.steps == ()


def test_scenes_build_with_a_body_per_object():
    objects = tuple(
        SceneObject("red", shape, 15 + 25 * (i % 3), 15 + 35 * (i // 3), 7) for i, shape in enumerate(SHAPES)
    )
    model = build_model(Scene(objects, "paper"))
    for index, obj in enumerate(objects):
        body = model.body(f"object{index}")
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body.id]
        pieces = {"cube": 1, "cylinder": 1, "triangular prism": 1, "star": 6, "moon": 8, "container": 5}
        assert len(geoms) == pieces[obj.shape], obj.shape
        assert model.body_mass[body.id] > 0
    cube = next(g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body("object0").id)
    assert model.geom_size[cube][0] == pytest.approx(SHAPE_GEOMETRY["cube"].width / 2 * UNIT_METRES)
    assert model.geom_size[cube][2] == pytest.approx(7 / 2 * UNIT_METRES)


def test_a_scene_that_cannot_be_built_is_a_clear_error():
    with pytest.raises(SimulationError, match="needs a Scene"):
        build_spec({"objects": []})  # type: ignore[arg-type]


def test_a_move_to_the_wrong_cell_fails():
    oracle = plan(SCENE, MOVE).actions
    off = [*oracle[:4], *(Action(a.x + 20, a.y, a.z, a.roll, a.pitch, a.yaw, a.gripper) for a in oracle[4:])]
    outcome = execute(SCENE, MOVE, Plan(tuple(off)))
    assert not outcome.success and outcome.statuses() == ["reached"] * 7
    assert outcome.check == "object_at_cell" and "stands 20.0 units from [55, 40]" in outcome.reason


def test_a_toppled_stack_fails():
    """Grasped by its bottom edge only, the cube is carried too low: it knocks the cylinder over."""
    oracle = plan(SCENE, STACK).actions
    low = [oracle[0], *(Action(a.x, a.y, 5, a.roll, a.pitch, a.yaw, a.gripper) for a in oracle[1:3]), *oracle[3:]]
    outcome = execute(SCENE, STACK, Plan(tuple(low)))
    assert not outcome.success and "collided" in outcome.statuses()
    assert "the green cylinder no longer stands on the table (tilt" in outcome.reason
    assert outcome.final_poses[2].tilt > 45


def test_an_object_that_leaves_the_closed_fingers_is_dropped():
    from alphaspace.judging.outcome import DROPPED
    from alphaspace.sim.scene import object_body_name

    simulation = Simulation(SCENE)
    oracle = plan(SCENE, MOVE).actions
    feedback = [simulation.step(list(a.__dict__.values()), k) for k, a in enumerate(oracle[:4], start=1)]
    assert [f.status for f in feedback] == ["reached"] * 4 and simulation.held == 0
    joint = simulation.model.body(object_body_name(0)).jntadr[0]
    address = simulation.model.jnt_qposadr[joint]
    simulation.data.qpos[address : address + 3] += (0.0, 0.15, 0.0)  # knocked out of the fingers
    mujoco.mj_forward(simulation.model, simulation.data)
    after = simulation.step(list(oracle[4].__dict__.values()), 5)
    assert after.status == DROPPED and "Dropped the red cube" in after.message
    assert simulation.held is None
