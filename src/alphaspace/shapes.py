"""Top-down outlines of the shapes that are not boxes or discs, shared by the simulator's meshes
(``alphaspace.sim.scene``, in metres) and the scene pictures (``alphaspace.plot``, in grid units):
each outline is a list of convex pieces in the table frame (x toward the rear, y to the right),
centred as the simulator places the object's body.
"""

from __future__ import annotations

import math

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
