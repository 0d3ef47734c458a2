"""Top-down outlines of the shapes that are not boxes or discs, shared by the simulator's meshes
(``alphaspace.sim.scene``, in metres) and the scene pictures (``alphaspace.plot``, in grid units):
each outline is a list of convex pieces in the table frame (x toward the rear, y to the robot's
left), centred as the simulator places the object's body.

The shape sorter's geometry, in grid units and with no physics: each sortable shape's outline about
its body origin (``sortable_outline``), a hole as that outline grown by ``world.HOLE_CLEARANCE`` and
set at the hole's pose (``hole_outline``), whether an object at a pose drops through it
(``fits_through``; how far off each shape may be, ``hole_outline`` says), and the lid less its holes
as the convex pieces the simulator extrudes (``lid_pieces``).

The wipe's geometry, in grid units: an area's outline (``area_outline``), its dirt spots
(``dirt_spots``: ``world.DIRT_SPOTS`` points drawn evenly inside it, the same for the same area),
and the spots a sponge's underside covers at a pose (``wiped``). Both judges track the spots so,
geometrically, at every sample of the sponge's path (see ``docs/sim.md``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

from alphaspace.errors import SceneError
from alphaspace.world import (
    AREA_SIZES,
    AREAS,
    CONTACT_TOLERANCE,
    DIRT_SPOTS,
    HOLE_CLEARANCE,
    SHAPE_GEOMETRY,
    SORTABLE_SHAPES,
    SORTER,
    SORTER_LAYOUT,
    SORTER_WALL,
    SPONGE_SIZE,
    UNIT_METRES,
    YAW_DEGREES,
    Hole,
    SceneObject,
    sorter_holes,
)

MOON_PIECES = 8
# Small enough that the two points facing one finger (1.53 cm apart) both land on its 1.7 cm pad.
STAR_OUTER_RADIUS = 0.013  # m
MOON_OUTER_RADIUS = 0.02  # m


def star_outline(outer_radius: float) -> list[list[tuple[float, float]]]:
    """The star's convex pieces: the inner pentagon, then one triangle per point.

    One point faces +x and the two opposite points -x, the orientation of least width across the
    fingers' closing axis: squeezed there the star cannot turn (a grip on two single points can).
    The star is shifted along x so that its extent is centred on the body's origin."""
    inner_radius = outer_radius * 0.382  # a regular five-pointed star
    shift = outer_radius * (1 - math.cos(math.radians(36))) / 2
    tips = [math.radians(72 * k) for k in range(5)]
    inner_points = [
        (inner_radius * math.cos(a + math.radians(36)) - shift, inner_radius * math.sin(a + math.radians(36)))
        for a in tips
    ]
    pieces = [inner_points]
    for k, angle in enumerate(tips):
        tip = (outer_radius * math.cos(angle) - shift, outer_radius * math.sin(angle))
        pieces.append([inner_points[k - 1], tip, inner_points[k]])
    return pieces


def moon_outline(outer_radius: float, pieces: int = MOON_PIECES) -> list[list[tuple[float, float]]]:
    """A crescent: the outer disc minus a disc of 0.6 its radius shifted 0.55 radius toward +y, cut
    into quadrilaterals between matching points of the outer and inner arcs, and moved so that its
    centroid is the body's origin (the fingers then close across the centre of mass)."""
    inner_radius, shift = 0.6 * outer_radius, 0.55 * outer_radius
    centroid_y = -(inner_radius**2 * shift) / (outer_radius**2 - inner_radius**2)
    # Where the circles meet (the horns): x^2 + y^2 = R^2 and x^2 + (y - d)^2 = r^2.
    horn_y = (outer_radius**2 - inner_radius**2 + shift**2) / (2 * shift)
    horn_x = math.sqrt(outer_radius**2 - horn_y**2)
    outer_start = math.atan2(horn_y, -horn_x)  # left horn, going round through the bottom
    outer_end = math.atan2(horn_y, horn_x) + 2 * math.pi
    inner_start = math.atan2(horn_y - shift, -horn_x)
    inner_end = math.atan2(horn_y - shift, horn_x) + 2 * math.pi
    outlines = []
    for k in range(pieces):
        points = []
        for t in (k / pieces, (k + 1) / pieces):
            a = outer_start + t * (outer_end - outer_start)
            points.append((outer_radius * math.cos(a), outer_radius * math.sin(a) - centroid_y))
        for t in ((k + 1) / pieces, k / pieces):
            a = inner_start + t * (inner_end - inner_start)
            points.append((inner_radius * math.cos(a), shift + inner_radius * math.sin(a) - centroid_y))
        outlines.append(points)
    return outlines


def triangle_outline(side: float) -> list[tuple[float, float]]:
    """One side faces -x and the opposite corner points along +x, so the fingers (closing along x)
    press a flat face and an edge; centred on its extent along x so that both fingers touch at once."""
    circumradius = side / math.sqrt(3)
    shift = circumradius / 4  # the extent along x is [-R/2, R]; centre it
    return [
        (circumradius * math.cos(math.radians(a)) - shift, circumradius * math.sin(math.radians(a)))
        for a in (0, 120, 240)
    ]


def star_boundary(outer_radius: float) -> list[tuple[float, float]]:
    """The star's outline as one polygon: inner corner, tip, inner corner, ... (``star_outline``'s
    triangles in turn)."""
    return [point for triangle in star_outline(outer_radius)[1:] for point in triangle[:2]]


def moon_boundary(outer_radius: float, pieces: int = MOON_PIECES) -> list[tuple[float, float]]:
    """The crescent's outline as one polygon: the outer arc from horn to horn, then the inner arc back
    (``moon_outline``'s quadrilaterals in turn)."""
    quads = moon_outline(outer_radius, pieces)
    outer = [quad[0] for quad in quads] + [quads[-1][1]]
    inner = [quads[-1][2]] + [quad[3] for quad in reversed(quads)]
    return outer + inner


# ---------------------------------------------------------------------------------------------
# The shape sorter's holes, in grid units (1 unit = 5 mm; x toward the rear, y to the robot's left)

CYLINDER_SIDES = 32
# A hole's rounded corners are drawn with chords at most this many degrees apart, tangent to the true
# arc (so the polygon holds the true outward offset: a corner's clearance is never less).
ARC_STEP_DEGREES = 30.0
_LID_HALF = SHAPE_GEOMETRY[SORTER].width / 2 - SORTER_WALL  # the lid: the square inside the walls
Point = tuple[float, float]


def sortable_outline(shape: str) -> list[Point]:
    """The top-down outline of a sortable shape (``world.SORTABLE_SHAPES``) at its reference pose about
    its body origin (the point the fingers close on, where ``alphaspace.sim.scene`` builds it), in grid
    units, counter-clockwise: a cube's 6-unit square; a cylinder's ``CYLINDER_SIDES``-gon about its
    6-unit disc (circumscribed, so that the outline holds the body); a prism's triangle and a star's
    ten corners, exactly as the simulator's meshes."""
    if shape == "cube":
        half = SHAPE_GEOMETRY[shape].width / 2
        return [(-half, -half), (half, -half), (half, half), (-half, half)]
    if shape == "cylinder":
        radius = SHAPE_GEOMETRY[shape].width / 2 / math.cos(math.pi / CYLINDER_SIDES)
        turns = [2 * math.pi * k / CYLINDER_SIDES for k in range(CYLINDER_SIDES)]
        return [(radius * math.cos(a), radius * math.sin(a)) for a in turns]
    if shape == "triangular prism":
        corners = triangle_outline(SHAPE_GEOMETRY[shape].width * UNIT_METRES)
    elif shape == "star":
        corners = star_boundary(STAR_OUTER_RADIUS)
    else:
        raise SceneError(f"no hole takes a {shape}; the sorter's holes take {', '.join(SORTABLE_SHAPES)}")
    return [(x / UNIT_METRES, y / UNIT_METRES) for x, y in corners]


def turned(points: Sequence[Point], degrees: float, x: float = 0.0, y: float = 0.0) -> list[Point]:
    """``points`` turned counter-clockwise by ``degrees`` about the origin, then moved to (x, y)."""
    cos, sin = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return [(x + cos * px - sin * py, y + sin * px + cos * py) for px, py in points]


def grown(points: Sequence[Point], clearance: float) -> list[Point]:
    """A counter-clockwise polygon grown outward by ``clearance`` on every side (its Minkowski sum with
    a disc): each edge moved out along its normal; at a convex corner an arc of chords tangent to the
    true arc (``ARC_STEP_DEGREES`` apart at most), at a concave corner (a star's) where the two moved
    edges meet, which is exact there."""
    result: list[Point] = []
    count = len(points)
    for k in range(count):
        (ax, ay), (bx, by), (cx, cy) = points[k - 1], points[k], points[(k + 1) % count]
        before, after = math.atan2(by - ay, bx - ax) - math.pi / 2, math.atan2(cy - by, cx - bx) - math.pi / 2
        sweep = (after - before) % (2 * math.pi)
        if sweep > math.pi:  # a concave corner: the normal turns back
            sweep -= 2 * math.pi
        if sweep <= 0:
            middle, half = before + sweep / 2, -sweep / 2
            reach = clearance / math.cos(half)
            result.append((bx + reach * math.cos(middle), by + reach * math.sin(middle)))
            continue
        chords = max(1, math.ceil(math.degrees(sweep) / ARC_STEP_DEGREES - 1e-9))
        step = sweep / chords
        reach = clearance / math.cos(step / 2)
        for j in range(chords):
            angle = before + (j + 0.5) * step
            result.append((bx + reach * math.cos(angle), by + reach * math.sin(angle)))
    return result


@functools.cache
def _grown_outline(shape: str) -> tuple[Point, ...]:
    return tuple(grown(sortable_outline(shape), HOLE_CLEARANCE))


def hole_outline(hole: Hole) -> list[Point]:
    """The outline of ``hole`` in the table's grid units: its shape's outline (``sortable_outline``)
    grown by ``HOLE_CLEARANCE`` on every side, turned by the hole's yaw about (hole.x, hole.y).

    How far off an object may be and still drop through (``fits_through``), with the hand exactly
    over the hole: turned from the hole's yaw by up to 4 bins (13.0 degrees) a cube passes, by 5 it
    jams; a star passes at 4 bins (13.2 degrees) and jams at 5; a prism passes at 3 (9.3 degrees)
    and jams at 4; a cylinder passes at any turn. At the hole's yaw, each passes 0.6 units (3 mm)
    off-centre in any direction (farther along a cube's diagonal) and jams 0.7 units off along a
    face's normal. Turning a prism or a star a whole period about its grasp point does not give the
    same outline (their centroids are off it, ``world.CENTROID_OFFSETS``): the hole is cut for the
    pose (hole.x, hole.y, hole.yaw) exactly."""
    return turned(_grown_outline(hole.shape), hole.yaw * YAW_DEGREES, hole.x, hole.y)


def _inside(point: Point, polygon: Sequence[Point]) -> bool:
    """Whether ``point`` lies inside ``polygon`` (even-odd rule)."""
    x, y = point
    inside = False
    for k in range(len(polygon)):
        (ax, ay), (bx, by) = polygon[k - 1], polygon[k]
        if (ay > y) != (by > y) and x < ax + (y - ay) * (bx - ax) / (by - ay):
            inside = not inside
    return inside


def _crosses(a: Point, b: Point, c: Point, d: Point) -> bool:
    """Whether the segments ab and cd cross or touch."""

    def side(p: Point, q: Point, r: Point) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    return side(a, b, c) * side(a, b, d) <= 0 and side(c, d, a) * side(c, d, b) <= 0


def fits_through(shape: str, x: float, y: float, yaw_degrees: float, hole: Hole) -> bool:
    """Whether an object of ``shape`` whose body origin stands at (x, y) (grid units, fractions
    allowed) turned by ``yaw_degrees`` lies wholly inside ``hole_outline(hole)`` seen from above, so
    that it drops through: every corner of its outline inside, and no edge of its outline meeting one
    of the hole's (exact for the concave star too)."""
    outline = turned(sortable_outline(shape), yaw_degrees, x, y)
    hole_points = hole_outline(hole)
    if not all(_inside(point, hole_points) for point in outline):
        return False
    edges = list(zip(hole_points, hole_points[1:] + hole_points[:1], strict=True))
    return not any(
        _crosses(a, b, c, d) for a, b in zip(outline, outline[1:] + outline[:1], strict=True) for c, d in edges
    )


def lid_pieces(sorter: SceneObject) -> list[list[Point]]:
    """The sorter's lid (the square inside its walls) less its four holes (``hole_outline``), as convex
    counter-clockwise polygons in the sorter's own frame (its centre, at its yaw), grid units. Each
    hole lies in its own quarter of the lid (at least 0.8 units inside it at any sorter yaw); rays
    from the hole's centre through each corner of its outline split the quarter around it into one
    convex piece per edge of the outline (it is star-shaped about its centre: each ray leaves it once)."""
    pieces = []
    for hole in sorter_holes(sorter):
        dx, dy, _ = SORTER_LAYOUT[hole.shape]
        box = (0.0, _LID_HALF) if dx > 0 else (-_LID_HALF, 0.0), (0.0, _LID_HALF) if dy > 0 else (-_LID_HALF, 0.0)
        table = [(hole.x, hole.y), *hole_outline(hole)]
        centre, *outline = turned([(px - sorter.x, py - sorter.y) for px, py in table], -sorter.degrees)
        (low_x, high_x), (low_y, high_y) = box
        if not all(low_x < px < high_x and low_y < py < high_y for px, py in outline):
            raise SceneError(f"the {hole.shape} hole of the {sorter.name} leaves its quarter of the lid")
        pieces += _pieces_around(centre, outline, box)
    return pieces


def _pieces_around(
    centre: Point, outline: Sequence[Point], box: tuple[tuple[float, float], tuple[float, float]]
) -> list[list[Point]]:
    """The rectangle ``box`` ((low x, high x), (low y, high y)) less ``outline`` (inside it, star-shaped
    about ``centre``): for each edge of the outline, the part of the box between the rays from the
    centre through its two ends and beyond the edge, which is convex."""
    (cx, cy), ((low_x, high_x), (low_y, high_y)) = centre, box
    corners = [(low_x, low_y), (high_x, low_y), (high_x, high_y), (low_x, high_y)]

    def angle(point: Point) -> float:
        return math.atan2(point[1] - cy, point[0] - cx) % (2 * math.pi)

    def exit_point(point: Point) -> Point:
        ux, uy = point[0] - cx, point[1] - cy
        reach = min(
            ((high_x if ux > 0 else low_x) - cx) / ux if ux else math.inf,
            ((high_y if uy > 0 else low_y) - cy) / uy if uy else math.inf,
        )
        return cx + reach * ux, cy + reach * uy

    pieces = []
    for k in range(len(outline)):
        first, last = outline[k], outline[(k + 1) % len(outline)]
        start, span = angle(first), (angle(last) - angle(first)) % (2 * math.pi)
        between = sorted(
            (corner for corner in corners if 0 < (angle(corner) - start) % (2 * math.pi) < span),
            key=lambda corner: (angle(corner) - start) % (2 * math.pi),
        )
        pieces.append([first, exit_point(first), *between, exit_point(last), last])
    return pieces


# ---------------------------------------------------------------------------------------------
# The wipe's areas and dirt, in grid units

ROUND_SIDES = 48


@functools.cache
def area_outline(shape: str) -> tuple[Point, ...]:
    """The outline of an area of ``shape`` (``world.AREAS``) at yaw 0 about its centre, counter-
    clockwise: ``world.AREA_SIZES``' rectangle (long side along x), disc (a ``ROUND_SIDES``-gon),
    star (a point toward +x) or triangle (a corner toward +x), the last two about their circumcentre."""
    if shape not in AREAS:
        raise SceneError(f"no area is a {shape}; areas are {', '.join(AREAS)}")
    size = AREA_SIZES[shape]
    if shape == "rectangle area":
        hx, hy = size[0] / 2, size[1] / 2
        return ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))
    if shape == "round area":
        turns = [2 * math.pi * k / ROUND_SIDES for k in range(ROUND_SIDES)]
        return tuple((size[0] * math.cos(a), size[0] * math.sin(a)) for a in turns)
    if shape == "star area":
        outer, inner = size[0], size[0] * 0.382
        points = []
        for k in range(10):
            radius = outer if k % 2 == 0 else inner
            angle = math.radians(36 * k)
            points.append((radius * math.cos(angle), radius * math.sin(angle)))
        return tuple(points)
    radius = size[0] / math.sqrt(3)
    return tuple((radius * math.cos(math.radians(a)), radius * math.sin(math.radians(a))) for a in (0, 120, 240))


def area_polygon(area: SceneObject) -> list[Point]:
    """``area``'s outline on the table: turned by its yaw about its cell."""
    return turned(area_outline(area.shape), area.degrees, area.x, area.y)


def dirt_spots(area: SceneObject) -> tuple[Point, ...]:
    """``world.DIRT_SPOTS`` points drawn uniformly inside ``area``'s outline (rejection sampling in
    its bounding square), from a stream seeded by the area's pose: the same area always holds the
    same spots, in both judges and in the pictures."""
    import random

    polygon = area_polygon(area)
    reach = max(math.hypot(px, py) for px, py in area_outline(area.shape))
    rng = random.Random(f"dirt {area.shape} {area.x} {area.y} {area.yaw}")
    spots: list[Point] = []
    while len(spots) < DIRT_SPOTS:
        point = (area.x + rng.uniform(-reach, reach), area.y + rng.uniform(-reach, reach))
        if _inside(point, polygon):
            spots.append(point)
    return tuple(spots)


def wiped(spots: Sequence[Point], x: float, y: float, degrees: float, bottom: float) -> set[int]:
    """The indices of ``spots`` under a sponge whose underside's centre is at (x, y), turned by
    ``degrees`` (0: its ``SPONGE_SIZE[0]`` side along table x), and ``bottom`` units above the table:
    every spot inside its footprint while the underside is within ``CONTACT_TOLERANCE`` of the table,
    none above that."""
    if bottom > CONTACT_TOLERANCE:
        return set()
    cos, sin = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    half_u, half_v = SPONGE_SIZE[0] / 2, SPONGE_SIZE[1] / 2
    found = set()
    for k, (px, py) in enumerate(spots):
        dx, dy = px - x, py - y
        if abs(cos * dx + sin * dy) <= half_u and abs(-sin * dx + cos * dy) <= half_v:
            found.add(k)
    return found
