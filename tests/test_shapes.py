import math

import matplotlib.pyplot as plt
import numpy as np

from alphaspace.plot import draw_scene
from alphaspace.shapes import MOON_OUTER_RADIUS, STAR_OUTER_RADIUS, moon_boundary, star_boundary, star_outline
from alphaspace.world import UNIT_METRES, Scene, SceneObject


def test_the_boundaries_trace_the_simulators_convex_pieces():
    star = star_boundary(STAR_OUTER_RADIUS)
    radii = [math.dist(star[k], star[k + 2]) for k in range(0, 8, 2)]  # inner corners, evenly spaced
    assert len(star) == 10 and max(radii) - min(radii) < 1e-9
    tips = {tuple(point) for piece in star_outline(STAR_OUTER_RADIUS)[1:] for point in piece[1:2]}
    assert tips == {tuple(point) for point in star[1::2]}
    moon = moon_boundary(MOON_OUTER_RADIUS)
    assert len(moon) == 2 * (8 + 1) and max(math.dist(p, (0, 0)) for p in moon) < 1.5 * MOON_OUTER_RADIUS


def test_the_picture_draws_the_simulators_outlines():
    figure, ax = plt.subplots()
    draw_scene(ax, Scene((SceneObject("red", "star", 30, 40, 10), SceneObject("blue", "moon", 70, 60, 5))))
    polygons = [p for p in ax.patches if hasattr(p, "get_xy")]
    for (x, y), boundary in (
        ((30, 40), star_boundary(STAR_OUTER_RADIUS)),
        ((70, 60), moon_boundary(MOON_OUTER_RADIUS)),
    ):
        expected = np.array([(y + by / UNIT_METRES, x + bx / UNIT_METRES) for bx, by in boundary])
        assert any(
            len(p.get_xy()) >= len(expected) and np.allclose(p.get_xy()[: len(expected)], expected) for p in polygons
        )
    plt.close(figure)
