"""The wipe in physics (``alphaspace.sim``): the sponge is a light box held by friction and dragged
along the table at the grasp height, the areas are patches nothing collides with, and the target
area's dirt spots go where the sponge's underside passes over them in contact with the table."""

import math
import random
from dataclasses import replace

import matplotlib.pyplot as plt
import pytest

from alphaspace.judging.outcome import REACHED
from alphaspace.planner import plan
from alphaspace.plot import draw_scene
from alphaspace.shapes import dirt_spots
from alphaspace.sim.execute import Simulation, execute
from alphaspace.sim.render import Camera
from alphaspace.sim.scene import build_model, object_body_name
from alphaspace.tasks import Task, sample_episode, sample_spatial_episode
from alphaspace.world import (
    AREAS,
    DIRT_LEFT,
    DIRT_SPOTS,
    SPONGE,
    SPONGE_SIZE,
    UNIT_METRES,
    Scene,
    SceneObject,
    area_ends,
    canonical_yaw,
    get_profile,
)

# A sponge and a rectangle area along x with room all round: the sweep runs from x 75 to x 45.
SPONGE_AT = SceneObject("green", SPONGE, 30, 30, 4)
RECTANGLE = SceneObject("yellow", "rectangle area", 60, 50, 1)
HAND_MADE = Scene((SPONGE_AT, RECTANGLE))
WIPE = Task("wipe", 0, 1, instruction="wipe the rectangle area")


def gone(outcome):
    return set().union(*(step.wiped for step in outcome.steps))


def sweep(z_above=0, y_offset=0):
    """The oracle's seven steps for the hand-made scene, the sweep ``z_above`` units higher and
    ``y_offset`` units aside."""
    actions = list(plan(HAND_MADE, WIPE).actions)
    for k in (4, 5, 6):
        actions[k] = replace(actions[k], y=actions[k].y + y_offset, z=actions[k].z + (z_above if k > 4 else 0))
    return actions


@pytest.mark.parametrize(
    "seed, spatial",
    [(2, False), (3, False), (4, False), (6, False), (0, True)],  # a rectangle, a disc, a star, two triangles
)
def test_the_oracle_wipes_every_outline(seed, spatial):
    profile = get_profile("default")
    if spatial:
        scene, task = sample_spatial_episode(random.Random(seed), "wipe", profile, eb_wording=True)
    else:
        scene, task = sample_episode(random.Random(seed), "wipe", profile, references=0.5)
    outcome = execute(scene, task, plan(scene, task))
    assert outcome.success, outcome.describe()
    assert outcome.statuses() == [REACHED] * 7  # the sponge meeting the table is no collision
    assert DIRT_SPOTS - len(gone(outcome)) <= DIRT_LEFT
    # only the two steps in contact wipe, and each says how many it wiped
    assert [bool(step.wiped) for step in outcome.steps] == [False] * 5 + [True] * 2
    for step in outcome.steps[5:]:
        assert list(step.wiped) == sorted(set(step.wiped)) and f"Wiped {len(step.wiped)} dirt spot" in step.message
    assert not set(outcome.steps[5].wiped) & set(outcome.steps[6].wiped)  # each spot counted once, first
    assert outcome.steps[-1].to_dict()["wiped"] == list(outcome.steps[-1].wiped)


def test_the_sponge_is_dragged_on_the_table_in_the_grasp():
    """A sweep of the whole rectangle (12 units wide, the sponge's length across it) at the grasp
    height: the sponge's underside stays on the table and its centre under the fingers all along,
    and it wipes every spot."""
    simulation = Simulation(HAND_MADE, dirt_area=1)
    body = simulation.object_bodies[0]
    steps = sweep()
    feedback = [simulation.step(action, k) for k, action in enumerate(steps[:6], 1)]
    trace = []
    sample = simulation._wipe

    def traced():
        sample()
        tool = simulation.tool_pose()[0]
        trace.append((simulation.data.xpos[body].copy(), tool))

    simulation._wipe = traced
    feedback.append(simulation.step(steps[6], 7))
    assert [f.status for f in feedback] == [REACHED] * 7
    assert simulation.held == 0 and simulation.wiped == set(range(DIRT_SPOTS))
    for sponge, tool in trace:
        assert sponge[2] < 0.5 * UNIT_METRES  # the underside within 2.5 mm of the table
        assert abs(sponge[0] - tool[0]) < 0.5 * UNIT_METRES and abs(sponge[1] - tool[1]) < 0.5 * UNIT_METRES
    end_x, end_y = area_ends(RECTANGLE)[1]  # the sponge arrived where the sweep ends
    assert abs(trace[-1][0][0] / UNIT_METRES - 0.5 - end_x) < 1 and abs(trace[-1][0][1] / UNIT_METRES - 0.5 - end_y) < 1


def test_a_sweep_above_contact_wipes_nothing():
    outcome = execute(HAND_MADE, WIPE, sweep(z_above=3))
    assert not outcome.success and not gone(outcome)
    assert f"{DIRT_SPOTS} of the {DIRT_SPOTS} spots remain" in outcome.reason
    assert execute(HAND_MADE, WIPE, sweep()).success  # the same sweep in contact


def test_a_sweep_beside_the_area_wipes_nothing():
    """The sweep 14 units aside: the sponge's 12-unit side passes 1 unit clear of the 12-unit-wide area."""
    outcome = execute(HAND_MADE, WIPE, sweep(y_offset=13 + 1))
    assert outcome.statuses() == [REACHED] * 7
    assert not outcome.success and not gone(outcome)


def test_the_sponge_is_a_light_box_and_the_areas_are_only_drawn():
    scene = Scene(
        (
            SPONGE_AT,
            *(
                SceneObject("red", area, 20 + 20 * k, 75, 1, yaw=canonical_yaw(area, 4 * k))
                for k, area in enumerate(AREAS)
            ),
        )
    )
    model = build_model(scene, visual=True, dirt_area=3)
    sponge = model.body(object_body_name(0))
    assert model.body_jntnum[sponge.id] == 1 and 0 < model.body_mass[sponge.id] < 0.01  # free, a few grams
    (geom,) = [g for g in range(model.ngeom) if model.geom_bodyid[g] == sponge.id]
    assert list(model.geom_size[geom] / UNIT_METRES) == pytest.approx([s / 2 for s in SPONGE_SIZE])
    for index in range(1, 5):
        body = model.body(object_body_name(index))
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body.id]
        assert model.body_jntnum[body.id] == 0 and geoms
        assert all(model.geom_contype[g] == model.geom_conaffinity[g] == 0 for g in geoms)
        turn = math.radians(scene.objects[index].degrees) / 2
        assert model.body_quat[body.id][3] == pytest.approx(math.sin(turn))  # turned by its yaw
        dots = [g for g in geoms if model.geom(g).name.startswith("dirt")]
        assert len(dots) == (DIRT_SPOTS if index == 3 else 0)


def test_a_moved_area_carries_its_dirt():
    simulation = Simulation(HAND_MADE, dirt_area=1)
    before = list(simulation.spots)
    simulation.move_object(1, 3.0, -2.0)
    assert simulation.spots == [(x + 3, y - 2) for x, y in before]
    moved = simulation.observe().scene.objects[1]
    assert (moved.x, moved.y, moved.yaw) == (63, 48, 0)


def test_a_rendered_wipe_hides_the_spots_it_wiped():
    frames, simulations = [], []

    def capture(simulation):
        if not simulations:
            simulations.append((simulation, Camera(simulation, "top", 96, 72)))
        frames.append(simulations[0][1].frame())

    outcome = execute(HAND_MADE, WIPE, sweep(), visual=True, on_frame=capture, frame_period=0.5)
    simulation, camera = simulations[0]
    camera.close()
    assert outcome.success and len(frames) >= 5 and frames[0].shape == (72, 96, 3)
    hidden = {k for k, geom in enumerate(simulation.dirt_geoms) if simulation.model.geom_rgba[geom, 3] == 0}
    assert hidden == gone(outcome) == set(range(DIRT_SPOTS))


def test_a_wipe_picture_draws_the_areas_the_sponge_and_the_dirt():
    figure, ax = plt.subplots()
    draw_scene(ax, HAND_MADE, WIPE)
    polygons = [patch for patch in ax.patches if type(patch).__name__ == "Polygon"]
    assert len(polygons) == 2  # the area and the sponge
    assert len(ax.collections[0].get_offsets()) == len(dirt_spots(RECTANGLE))
    plt.close(figure)
