"""`mapstats.reachable`, the exact (shapely) reachability check, on maps whose answer is known.

A 10 m map, a UAV disk of radius 0.2 m and a goal disk of 0.5 m, as in every world; the polygons
are built by hand, counter-clockwise.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from jaxnav.env import mapstats

shapely = pytest.importorskip("shapely")

L, R, G = 10.0, 0.2, 0.5


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)


def wall(gap):
    """A 0.4 m thick wall across the map at x = 5 with one gap of `gap` m centred at y = 5."""
    return [rect(4.8, 0.0, 5.2, 5.0 - gap / 2), rect(4.8, 5.0 + gap / 2, 5.2, L)]


def u_trap():
    """A U (one non-convex polygon) around (5, 5), 0.4 m thick, its mouth [3.4, 6.6] at the top."""
    return np.array([[3.0, 3.0], [7.0, 3.0], [7.0, 7.0], [6.6, 7.0], [6.6, 3.4], [3.4, 3.4], [3.4, 7.0],
                     [3.0, 7.0]], np.float64)


def reach(polys, start, goal, goal_radius=G):
    return mapstats.reachable(polys, L, R, np.array(start), np.array(goal), goal_radius)


def test_counter_clockwise():
    for poly in wall(0.5) + [u_trap()]:
        assert mapstats.area(poly) > 0


def test_empty_map_is_open():
    assert reach([], (1.0, 1.0), (9.0, 9.0))


@pytest.mark.parametrize("gap, expected", [
    (0.5, True),  # wider than the disk (0.4 m)
    (0.402, True),  # 2 mm wider: far below a raster cell, above the 0.5 mm tolerance
    (0.4, False),  # exactly the disk: touching counts as a collision
    (0.39, False),  # narrower than the disk
    (0.0, False),  # no gap
])
def test_wall_with_one_gap(gap, expected):
    assert reach(wall(gap), (2.0, 5.0), (8.0, 5.0)) is expected
    assert reach(wall(gap), (2.0, 1.0), (8.0, 9.0)) is expected  # the way round goes through the gap too


@pytest.mark.parametrize("lid_gap, expected", [
    (None, True),  # the mouth open (3.2 m)
    (0.6, True),  # closed by a lid that leaves 0.6 m
    (0.3, False),  # closed by a lid that leaves 0.3 m, narrower than the disk
])
def test_u_trap_around_the_start(lid_gap, expected):
    polys = [u_trap()]
    if lid_gap is not None:
        polys.append(rect(3.0, 6.6, 6.6 - lid_gap, 7.0))  # from the left arm, the gap at the right arm
    assert reach(polys, (5.0, 5.0), (5.0, 9.0)) is expected
    assert reach(polys, (5.0, 9.0), (5.0, 5.0)) is expected  # and into the trap from outside


def test_goal_disk_partly_within_reach():
    box = [rect(3.0, 3.0, 7.0, 3.4), rect(6.6, 3.0, 7.0, 7.0), rect(3.0, 6.6, 7.0, 7.0), rect(3.0, 3.0, 3.4, 7.0)]
    # The goal (5, 6.4) is sealed in the box; the nearest free centre outside is at y = 7.2, 0.8 m away.
    assert not reach(box, (5.0, 9.0), (5.0, 6.4), goal_radius=0.5)
    assert reach(box, (5.0, 9.0), (5.0, 6.4), goal_radius=0.85)
    # A goal 0.05 m from the top wall: the centre cannot reach it, but a point 0.15 m away.
    assert reach([], (5.0, 5.0), (5.0, 9.95), goal_radius=0.5)
    assert not reach([], (5.0, 5.0), (5.0, 9.95), goal_radius=0.1)
    # A goal inside an obstacle, 1 m + R from the free space around it.
    assert not reach([rect(4.0, 4.0, 6.0, 6.0)], (1.0, 1.0), (5.0, 5.0))
    assert reach([rect(4.0, 4.0, 6.0, 6.0)], (1.0, 1.0), (5.0, 5.0), goal_radius=1.25)


def test_a_start_that_is_not_free_is_closed():
    assert not reach([rect(4.0, 4.0, 6.0, 6.0)], (4.1, 5.0), (9.0, 9.0))  # inside an obstacle
    assert not reach([rect(4.0, 4.0, 6.0, 6.0)], (3.85, 5.0), (9.0, 9.0))  # 0.15 m from it
    assert not reach([], (0.1, 5.0), (9.0, 9.0))  # 0.1 m from the wall


def test_grown_obstacles_contain_the_exact_offset_within_the_stated_tolerance():
    """The tolerance the docstring states: every point of the grown obstacles' boundary is at least
    R and at most R / cos(π/(2·quad_segs)) from the obstacles, here on a spiky star polygon."""
    rng = np.random.default_rng(0)
    angles = np.sort(rng.uniform(0, 2 * np.pi, 16))
    star = 5.0 + np.c_[np.cos(angles), np.sin(angles)] * rng.uniform(0.2, 2.0, 16)[:, None]
    poly = shapely.polygons(star)
    assert poly.is_valid and mapstats.area(star) > 0
    q = mapstats.QUAD_SEGS
    grown = shapely.buffer(poly, R + mapstats.buffer_excess(R, q), quad_segs=q)
    pts = shapely.points(shapely.get_coordinates(shapely.segmentize(shapely.boundary(grown), 0.001)))
    d = shapely.distance(poly, pts)
    assert d.min() >= R
    assert d.max() <= R + mapstats.buffer_excess(R, q) + 1e-9 < R + 0.25e-3


def test_polygons_static_only_drops_the_dynamic_obstacles():
    centres = np.array([[[1.0, 1.0], [5.0, 5.0], [8.0, 8.0]]])
    shapes = np.zeros((1, 3, 4, 2))
    shapes[0, :, :3] = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    states = SimpleNamespace(active=np.array([[True, True, False]]), dynamic=np.array([[False, True, True]]),
                             num_vertices=np.array([[3, 3, 3]]), centres=centres, shapes=shapes)
    assert len(mapstats.polygons(states, 0)) == 2
    (only,) = mapstats.polygons(states, 0, static_only=True)
    np.testing.assert_array_equal(only, [[1.0, 1.0], [2.0, 1.0], [1.0, 2.0]])


def test_without_shapely_the_error_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "shapely", None)  # import shapely now raises ImportError
    with pytest.raises(ImportError, match=r"jaxnav\[mapstats\]"):
        mapstats.reachable([], 10.0, 0.2, (1.0, 1.0), (9.0, 9.0), 0.3)
