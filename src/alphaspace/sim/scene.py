"""Building a MuJoCo model from a ``Scene``: the table, the Panda beside it and one body per object
(free, but for a shape sorter and a wipe's areas, which are fixed to the table).

Sizes come from ``world.SHAPE_GEOMETRY`` and ``UNIT_METRES`` (1 unit = 5 mm); each body's frame sits at
the centre of its footprint on its bottom face, so its position is the object's grid cell and height 0,
and it is turned about the vertical by the object's yaw (counter-clockwise seen from above; at yaw 0,
the reference pose the shapes below are described in, its axes are the table's).

* cube: a box, 3 cm square (6 units), ``height`` tall.
* cylinder: 3 cm across (6 units).
* triangular prism: an equilateral triangle of 3.05 cm sides (6.1 units: ``triangle_outline`` of
  the shape's width), one side facing -x and the opposite corner +x, so the fingers press a face and
  an edge; 2.64 cm (5.3 units) along the closing axis, its centroid 4.4 mm (0.88 units) behind the
  body's origin along -x.
* star: five points of 1.3 cm outer radius, one pointing along +x; six convex pieces (the inner
  pentagon and five triangles); 2.35 cm (4.7 units) across the fingers' closing axis.
* moon: a crescent of 2 cm outer radius with its horns toward +y, centred on its centroid; eight
  convex pieces along the arc; 3.85 cm (7.7 units) across the closing axis.
* container: an open box, 12 cm square outside (24 units), 5 mm walls and a 5 mm floor, ``height`` tall.
  Containers are heavy (ceramic) so that the fingers brushing a wall do not carry them away.
* shape sorter: a box 14 cm square (28 units) and 6 cm tall (``SORTER_HEIGHT``, 12 units) with no
  floor (the table is its floor): four 5 mm walls its full height, and a 5 mm lid (``SORTER_LID``)
  inside them, its top at the box's top, built of the convex pieces of ``shapes.lid_pieces``: the
  square less four holes, one per quarter (``SORTER_LAYOUT``), each its shape's outline above grown
  by ``HOLE_CLEARANCE`` (3 mm) on every side (``shapes.hole_outline``): the cube's a 3.6 cm square
  and the cylinder's a 3.6 cm disc, both rounded off; the prism's triangle and the star's points
  3 mm wider all round. Under the lid stand 5.5 cm (11 units), room for objects at most 4 cm tall
  (``SORT_OBJECT_HEIGHTS``). The sorter is fixed to the table (no free joint): nothing the hand
  does moves it, and the simulator reads its pose like any other object's. The hand fits: at the
  release (``tasks.sort``) the object's bottom is 1 unit above the lid and the fingertips higher
  still, so the fingers never enter a hole; let go, the object drops through its hole 6.5 cm onto
  the table. A hole passes an object turned a few bins from the hole's yaw or 3 mm off its centre,
  no more (``shapes.hole_outline`` says how far, per shape).
* sponge (the wipe's tool): a box 4 cm along x (``SPONGE_SIZE``: 8 units, the fingers' closing axis
  at yaw 0), 6 cm across and 2 cm tall; light (``SPONGE_DENSITY``) and as grippy as the objects. Its
  frame is its underside's centre, the patch that wipes.
* area (rectangle, round, star, triangle: ``world.AREAS``): a patch on the table, drawn and nothing
  else: thin geoms of its colour that collide with nothing (contype and conaffinity 0), its outline
  ``shapes.area_outline`` turned by its yaw (a box, a cylinder, or thin convex meshes: the star's
  inner pentagon and five points, the triangle whole). Its body is fixed; a visual model of a wipe
  also draws the target area's dirt spots (``shapes.dirt_spots``) as small dark discs on it, named
  ``dirt_geom_name(k)``, which the simulator hides as the sponge wipes them.
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np

from alphaspace.shapes import (
    MOON_OUTER_RADIUS,
    STAR_OUTER_RADIUS,
    area_outline,
    dirt_spots,
    lid_pieces,
    moon_outline,
    star_outline,
    triangle_outline,
)
from alphaspace.sim.mapping import cell_centre
from alphaspace.sim.robot import TOOL_OFFSET, SimulationError, panda_spec
from alphaspace.world import (
    AREAS,
    CONTAINER,
    CONTAINER_FLOOR,
    CONTAINER_WALL,
    GRID_SIZE,
    SHAPE_GEOMETRY,
    SORTER,
    SORTER_LID,
    SORTER_WALL,
    SPONGE,
    SPONGE_SIZE,
    UNIT_METRES,
    Scene,
    SceneObject,
)

TABLE_SIZE = GRID_SIZE * UNIT_METRES  # 0.5 m
TABLE_THICKNESS = 0.04
# The Panda's base stands on a pedestal 0.275 m in front of the table's front edge, centred in y, its
# base level with the table top, facing +x: the whole table is then reachable top-down for Z 0-60.
BASE_POSITION = (-0.275, TABLE_SIZE / 2, 0.0)
OBJECT_DENSITY = 500.0  # kg/m3, wood
CONTAINER_DENSITY = 2500.0  # kg/m3, ceramic
OBJECT_FRICTION = (1.0, 0.01, 0.0001)
# Stiffer contacts than MuJoCo's default (time constant 0.02 s, here 2 time steps): a light object
# under a heavy one landing on it (a tall cube dropped onto a 1.5 cm puck) must not sink into the table
# and tip the stack; at 8 ms (4 ms steps) it sank 5 mm and 2% of oracle stacks fell.
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
TIMESTEP = 0.002
# Friction-only solver passes after the main solve; measured unnecessary with the firm grip below.
NOSLIP_ITERATIONS = 0
OBJECT_PREFIX = "object"
# A dry kitchen sponge: open-cell foam of about 60 kg/m3 (the 4 x 6 x 2 cm block weighs 2.9 g), its
# friction the objects'. Its weight is nothing to the grip: dragged at the grasp height it rubs on the
# table with what the arm's tracking presses into it (0.5 N on average, at most 9 N, measured),
# under what the two pads hold by friction (7.8 N of squeeze each, friction 1: about 16 N).
SPONGE_DENSITY = 60.0
AREA_THICKNESS = 0.0004  # m: a patch drawn 0.4 mm above the table top (so that it never flickers)
DIRT_RADIUS = 0.003  # m: a dirt spot's disc, 3 mm (0.6 units) in radius
DIRT_THICKNESS = 0.0003  # m above the area's top
DIRT_RGBA = [0.2, 0.13, 0.05, 1.0]  # dark brown
# Visual-only geoms: no contacts, no mass (a fixed body's patch weighs nothing).
VISUAL_ONLY = {"contype": 0, "conaffinity": 0, "density": 0.0, "group": 0}


def object_body_name(index: int) -> str:
    return f"{OBJECT_PREFIX}{index}"


def dirt_geom_name(spot: int) -> str:
    return f"dirt{spot}"


def rgba(color: tuple[int, int, int]) -> list[float]:
    return [color[0] / 255, color[1] / 255, color[2] / 255, 1.0]


def _prism(outline: list[tuple[float, float]], height: float) -> list[float]:
    """Vertices of a vertical prism over a convex outline (metres), bottom at z = 0."""
    return [v for x, y in outline for z in (0.0, height) for v in (x, y, z)]


def _add_object(spec: mujoco.MjSpec, index: int, obj: SceneObject, color: tuple[int, int, int]) -> None:
    x, y = cell_centre(obj.x, obj.y)
    height = obj.height * UNIT_METRES
    half_turn = math.radians(obj.degrees) / 2
    quaternion = [math.cos(half_turn), 0.0, 0.0, math.sin(half_turn)]
    body = spec.worldbody.add_body(name=object_body_name(index), pos=[x, y, 0.0], quat=quaternion)
    if obj.shape != SORTER and obj.shape not in AREAS:  # fixtures: nothing the hand does moves them
        body.add_freejoint(name=f"{object_body_name(index)}_free")
    colour = rgba(color)
    geometry = SHAPE_GEOMETRY[obj.shape]
    half_width = geometry.width * UNIT_METRES / 2
    common = {
        "rgba": colour,
        "friction": list(OBJECT_FRICTION),
        "condim": 4,
        "density": OBJECT_DENSITY,
        "solref": list(CONTACT_SOLREF),
        "solimp": list(CONTACT_SOLIMP),
        "contype": 1,
        "conaffinity": 3,
    }
    box, cylinder, mesh = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_MESH
    if obj.shape == "cube":
        body.add_geom(type=box, size=[half_width, half_width, height / 2], pos=[0, 0, height / 2], **common)
    elif obj.shape == "cylinder":
        body.add_geom(type=cylinder, size=[half_width, height / 2, 0], pos=[0, 0, height / 2], **common)
    elif obj.shape == CONTAINER:
        wall, floor = CONTAINER_WALL * UNIT_METRES, CONTAINER_FLOOR * UNIT_METRES
        heavy = {**common, "density": CONTAINER_DENSITY}
        body.add_geom(type=box, size=[half_width, half_width, floor / 2], pos=[0, 0, floor / 2], **heavy)
        wall_height = height - floor
        middle = floor + wall_height / 2
        for sign in (-1, 1):
            offset = sign * (half_width - wall / 2)
            body.add_geom(type=box, size=[wall / 2, half_width, wall_height / 2], pos=[offset, 0, middle], **heavy)
            body.add_geom(
                type=box, size=[half_width - wall, wall / 2, wall_height / 2], pos=[0, offset, middle], **heavy
            )
    elif obj.shape == SORTER:
        _add_sorter(spec, body, index, obj, common)
    elif obj.shape == SPONGE:
        size = [SPONGE_SIZE[0] * UNIT_METRES / 2, SPONGE_SIZE[1] * UNIT_METRES / 2, height / 2]
        body.add_geom(type=box, size=size, pos=[0, 0, height / 2], **{**common, "density": SPONGE_DENSITY})
    elif obj.shape in AREAS:
        _add_area(spec, body, index, obj, colour)
    else:
        if obj.shape == "triangular prism":
            outlines = [triangle_outline(geometry.width * UNIT_METRES)]
        elif obj.shape == "star":
            outlines = star_outline(STAR_OUTER_RADIUS)
        elif obj.shape == "moon":
            outlines = moon_outline(MOON_OUTER_RADIUS)
        else:  # pragma: no cover - world.SHAPES and this list move together
            raise SimulationError(f"no body for the shape {obj.shape!r}")
        for piece, outline in enumerate(outlines):
            name = f"{object_body_name(index)}_piece{piece}"
            spec.add_mesh(name=name, uservert=_prism(outline, height))
            body.add_geom(type=mesh, meshname=name, **common)


def _add_sorter(spec: mujoco.MjSpec, body: mujoco.MjsBody, index: int, sorter: SceneObject, common: dict) -> None:
    """A shape sorter's walls (four boxes, its full height) and its lid (``shapes.lid_pieces``, each
    a convex mesh ``SORTER_LID`` thick under the sorter's top), in the body's frame: no floor. Its
    height is the scene's (``SORTER_HEIGHT`` wherever a scene is sampled)."""
    box, mesh = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_MESH
    half_width, wall = SHAPE_GEOMETRY[SORTER].width * UNIT_METRES / 2, SORTER_WALL * UNIT_METRES
    height, lid = sorter.height * UNIT_METRES, SORTER_LID * UNIT_METRES
    for sign in (-1, 1):
        offset = sign * (half_width - wall / 2)
        body.add_geom(type=box, size=[wall / 2, half_width, height / 2], pos=[offset, 0, height / 2], **common)
        body.add_geom(type=box, size=[half_width - wall, wall / 2, height / 2], pos=[0, offset, height / 2], **common)
    for piece, outline in enumerate(lid_pieces(sorter)):
        name = f"{object_body_name(index)}_lid{piece}"
        corners = [(x * UNIT_METRES, y * UNIT_METRES) for x, y in outline]
        vertices = [v for x, y in corners for z in (height - lid, height) for v in (x, y, z)]
        spec.add_mesh(name=name, uservert=vertices)
        body.add_geom(type=mesh, meshname=name, **common)


def _add_area(spec: mujoco.MjSpec, body: mujoco.MjsBody, index: int, area: SceneObject, colour: list[float]) -> None:
    """An area's patch (``shapes.area_outline`` in the body's frame, which the yaw turns), visual only."""
    half = AREA_THICKNESS / 2
    style = {**VISUAL_ONLY, "rgba": colour}
    outline = [(x * UNIT_METRES, y * UNIT_METRES) for x, y in area_outline(area.shape)]
    if area.shape == "rectangle area":
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, size=[outline[2][0], outline[2][1], half], pos=[0, 0, half], **style
        )
        return
    if area.shape == "round area":
        radius = math.hypot(*outline[0])
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[radius, half, 0], pos=[0, 0, half], **style)
        return
    if area.shape == "star area":  # the inner pentagon, then one triangle per point (all convex)
        inner = outline[1::2]
        pieces = [inner, *([inner[k - 1], outline[2 * k], inner[k]] for k in range(5))]
    else:
        pieces = [outline]
    for piece, corners in enumerate(pieces):
        name = f"{object_body_name(index)}_patch{piece}"
        spec.add_mesh(name=name, uservert=_prism(corners, AREA_THICKNESS))
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, **style)


def _add_dirt(body: mujoco.MjsBody, area: SceneObject) -> None:
    """The target area's dirt spots as small dark discs on its patch, in its body's frame."""
    turn = -math.radians(area.degrees)
    for spot, (x, y) in enumerate(dirt_spots(area)):
        dx, dy = x - area.x, y - area.y
        local = (math.cos(turn) * dx - math.sin(turn) * dy, math.sin(turn) * dx + math.cos(turn) * dy)
        body.add_geom(
            name=dirt_geom_name(spot),
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[DIRT_RADIUS, DIRT_THICKNESS / 2, 0],
            pos=[local[0] * UNIT_METRES, local[1] * UNIT_METRES, AREA_THICKNESS + DIRT_THICKNESS / 2],
            rgba=DIRT_RGBA,
            **VISUAL_ONLY,
        )


@functools.lru_cache(maxsize=2)
def _base_spec(visual: bool) -> mujoco.MjSpec:
    """The Panda, the table, lights and cameras: everything but the objects."""
    spec = panda_spec(visual)
    spec.option.timestep = TIMESTEP
    # Several contact points between convex pieces (an edge on a finger pad is a line, not a point).
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_MULTICCD
    # Elliptic friction cones with a high impedance ratio make friction grasps slip far less.
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.noslip_iterations = NOSLIP_ITERATIONS
    spec.compiler.degree = False
    for geom in spec.geoms:  # the robot's geoms: as stiff as the objects', so a squeeze cannot sink in
        geom.solref = list(CONTACT_SOLREF)
        geom.solimp = list(CONTACT_SOLIMP)
    world = spec.worldbody
    # Place the robot: move its base body (link0) onto the pedestal.
    robot = spec.body("link0")
    robot.pos = list(BASE_POSITION)
    spec.body("hand").add_site(name="tool", pos=[0, 0, TOOL_OFFSET], size=[0.004, 0, 0], rgba=[1, 0, 0, 0])
    box = mujoco.mjtGeom.mjGEOM_BOX
    world.add_geom(
        name="table",
        type=box,
        size=[TABLE_SIZE / 2, TABLE_SIZE / 2, TABLE_THICKNESS / 2],
        pos=[TABLE_SIZE / 2, TABLE_SIZE / 2, -TABLE_THICKNESS / 2],
        rgba=[0.62, 0.5, 0.38, 1],
        friction=list(OBJECT_FRICTION),
        solref=list(CONTACT_SOLREF),
        solimp=list(CONTACT_SOLIMP),
        contype=1,
        conaffinity=3,
    )
    pedestal_height = 0.7 + BASE_POSITION[2]
    world.add_geom(
        name="pedestal",
        type=box,
        size=[0.1, 0.1, pedestal_height / 2],
        pos=[BASE_POSITION[0], BASE_POSITION[1], BASE_POSITION[2] - pedestal_height / 2],
        rgba=[0.3, 0.3, 0.32, 1],
        contype=0,
        conaffinity=0,
    )
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1], pos=[0, 0, -0.7], rgba=[0.35, 0.4, 0.45, 1]
    )
    directional = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    world.add_light(name="key", pos=[0.25, 0.25, 1.5], dir=[0.2, 0.1, -1], type=directional, diffuse=[0.5] * 3)
    world.add_light(name="fill", pos=[1.0, -0.5, 1.0], dir=[-0.6, 0.5, -0.6], type=directional, diffuse=[0.25] * 3)
    for light in spec.lights:
        light.castshadow = False  # shadows cost most of a CPU frame
    spec.visual.headlight.ambient = [0.25] * 3
    spec.visual.headlight.diffuse = [0.2] * 3
    centre = np.array([TABLE_SIZE / 2, TABLE_SIZE / 2, 0.0])
    _add_camera(spec, "front", eye=np.array([0.95, -0.3, 0.75]), target=np.array([0.12, 0.25, 0.08]))
    _add_camera(spec, "top", eye=centre + np.array([0, 0, 0.9]), target=centre, up=np.array([1.0, 0, 0]))
    return spec


def _add_camera(
    spec: mujoco.MjSpec, name: str, eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None
) -> None:
    forward = target - eye
    forward /= np.linalg.norm(forward)
    up = np.array([0, 0, 1.0]) if up is None else up
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    camera_up = np.cross(right, forward)
    # A MuJoCo camera looks along its -z axis with +y up: its frame is (right, up, -forward).
    matrix = np.column_stack((right, camera_up, -forward))
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, matrix.flatten())
    spec.worldbody.add_camera(name=name, pos=list(eye), quat=list(quat), fovy=45)


def build_spec(scene: Scene, visual: bool = False, dirt_area: int | None = None) -> mujoco.MjSpec:
    """An editable model of ``scene``: a copy of the robot and table, plus one body per object; with
    ``visual`` and ``dirt_area`` (a wipe's target), that area's dirt spots drawn on it."""
    if not isinstance(scene, Scene):
        raise SimulationError(f"build_spec needs a Scene, got {type(scene).__name__}")
    from alphaspace.world import COLORS

    spec = _base_spec(visual).copy()
    for index, obj in enumerate(scene.objects):
        _add_object(spec, index, obj, COLORS[obj.color])
    if visual and dirt_area is not None:
        area = scene.objects[dirt_area]
        if area.shape not in AREAS:
            raise SimulationError(f"dirt lies on an area, not on the {area.name}")
        _add_dirt(spec.body(object_body_name(dirt_area)), area)
    return spec


def build_model(scene: Scene, visual: bool = False, dirt_area: int | None = None) -> mujoco.MjModel:
    try:
        return build_spec(scene, visual, dirt_area).compile()
    except ValueError as error:  # MuJoCo reports compile failures as ValueError
        raise SimulationError(f"the scene cannot be built: {error}") from None
