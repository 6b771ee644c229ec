"""Geometry against independent float64 references, degenerate cases included."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import (
    cast_rays_ref,
    grazing_margin,
    point_in_polygon_ref,
    point_segment_distance_ref,
    polygon_area_ref,
    segments_intersect_ref,
)

from jaxnav.env import geometry

cast = jax.jit(geometry.cast_rays)
R = 7.0


@pytest.mark.slow
def test_cast_rays_random_segments_match_float64_reference():
    rng = np.random.default_rng(0)
    checked = 0
    for scene in range(300):
        E = int(rng.integers(1, 40))
        segs = rng.uniform(0, 10, (E, 2, 2)).astype(np.float32)
        mask = rng.random(E) < 0.8
        origin = rng.uniform(0, 10, 2).astype(np.float32)
        angles = rng.uniform(-np.pi, np.pi, 64).astype(np.float32)
        got = np.asarray(cast(origin, angles, segs, mask, R))
        want = cast_rays_ref(origin, angles, segs, mask, R)
        assert np.all(np.isfinite(got))
        # Rays that pass within 1e-5 rad of an endpoint are ill-conditioned in float32 (graze vs
        # hit); they are covered exactly by the degenerate tests below.
        ok = grazing_margin(origin, angles, segs, mask) > 1e-5
        np.testing.assert_allclose(got[ok], want[ok], atol=1e-4, rtol=0, err_msg=f"scene {scene}")
        checked += ok.sum()
    assert checked > 15000


@pytest.mark.slow
def test_cast_rays_on_generated_maps_match_reference():
    import jaxnav

    rng = np.random.default_rng(1)
    checked = 0
    for name in jaxnav.SCENARIOS:
        env, params = jaxnav.make(name)
        keys = jax.random.split(jax.random.PRNGKey(7), 16)
        _, states = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
        segs, mask = jax.vmap(env.obstacle_segments, in_axes=(0, None))(states, params)
        for i in range(16):
            origin = rng.uniform(0.3, 9.7, 2).astype(np.float32)
            angles = rng.uniform(-np.pi, np.pi, 180).astype(np.float32)
            got = np.asarray(cast(origin, angles, segs[i], mask[i], R))
            want = cast_rays_ref(origin, angles, segs[i], mask[i], R)
            ok = grazing_margin(origin, angles, segs[i], mask[i]) > 1e-5
            np.testing.assert_allclose(got[ok], want[ok], atol=1e-4, rtol=0)
            checked += ok.sum()
    assert checked > 12000


SQUARE = np.array([[2.0, -1.0], [4.0, -1.0], [4.0, 1.0], [2.0, 1.0]], np.float32)  # ccw, x in [2, 4]


def square_segments(verts=SQUARE):
    return np.stack([verts, np.roll(verts, -1, 0)], 1)


def test_ray_through_vertex_hits_at_the_vertex():
    # Ray at 45° from (1, -2) passes exactly through the corner (2, -1).
    got = cast(jnp.array([1.0, -2.0]), jnp.array([np.pi / 4]), square_segments(), jnp.ones(4, bool), R)
    np.testing.assert_allclose(got, [np.sqrt(2.0)], atol=1e-6)
    # Straight at the middle of an edge, and straight through the corner (4, 1) from outside.
    got = cast(jnp.array([0.0, 0.0]), jnp.array([0.0, np.arctan2(1.0, 4.0)]), square_segments(), jnp.ones(4, bool), R)
    np.testing.assert_allclose(got, [2.0, 2.0 / np.cos(np.arctan2(1.0, 4.0))], atol=1e-5)


def test_ray_along_an_edge_of_a_closed_ring_hits_its_near_vertex():
    # From (0, 1) along +x: collinear with the top edge (2,1)-(4,1); the ring's left edge ends there.
    got = cast(jnp.array([0.0, 1.0]), jnp.array([0.0]), square_segments(), jnp.ones(4, bool), R)
    np.testing.assert_allclose(got, [2.0], atol=1e-6)


def test_parallel_and_isolated_collinear_segments_are_missed_without_nan():
    segs = np.array([[[1.0, 0.5], [3.0, 0.5]], [[1.0, 0.0], [3.0, 0.0]]], np.float32)
    got = cast(jnp.zeros(2), jnp.array([0.0, np.pi]), segs, jnp.ones(2, bool), R)
    assert np.all(np.isfinite(got))
    np.testing.assert_array_equal(got, [R, R])  # parallel above; along (grazes); and backwards
    # ...but a ray crossing them is hit at the first one.
    got = cast(jnp.array([2.0, -1.0]), jnp.array([np.pi / 2]), segs, jnp.ones(2, bool), R)
    np.testing.assert_allclose(got, [1.0], atol=1e-6)


def test_origin_on_a_segment_or_vertex_reads_zero():
    segs = square_segments()
    for origin in ([3.0, 1.0], [2.0, 0.0], [4.0, 1.0]):
        got = cast(jnp.array(origin), jnp.linspace(-np.pi, np.pi, 11), segs, jnp.ones(4, bool), R)
        np.testing.assert_array_equal(got, np.zeros(11))
    # ...unless that segment is masked.
    got = cast(jnp.array([3.0, 1.0]), jnp.array([np.pi / 2]), segs, jnp.array([True, True, False, True]), R)
    np.testing.assert_array_equal(got, [R])


def test_zero_length_masked_and_out_of_range():
    segs = np.array([[[1.0, 1.0], [1.0, 1.0]], [[9.0, -1.0], [9.0, 1.0]]], np.float32)
    got = cast(jnp.zeros(2), jnp.array([np.pi / 4, 0.0]), segs, jnp.ones(2, bool), R)
    np.testing.assert_array_equal(got, [R, R])  # a point is grazed; a wall at 9 m is beyond 7 m
    got = cast(jnp.zeros(2), jnp.array([0.0]), segs, jnp.zeros(2, bool), 100.0)
    np.testing.assert_array_equal(got, [100.0])
    got = cast(jnp.zeros(2), jnp.array([0.0]), segs, jnp.ones(2, bool), 100.0)
    np.testing.assert_allclose(got, [9.0], atol=1e-5)


def test_cast_rays_gradient_free_of_nan_on_degenerate_inputs():
    segs = jnp.asarray(np.concatenate([square_segments(), np.zeros((1, 2, 2), np.float32)]))
    out = jax.vmap(lambda o: cast(o, jnp.linspace(-np.pi, np.pi, 33), segs, jnp.ones(5, bool), R))(
        jnp.array([[0.0, 0.0], [2.0, -1.0], [3.0, 1.0], [0.0, 1.0], [3.0, 0.0]]))
    assert np.all(np.isfinite(out)) and np.all(out >= 0) and np.all(out <= R)
    # Inside the square every ray hits a wall of it within its diagonal.
    assert np.all(out[4] <= np.sqrt(5.0) + 1e-5)


@pytest.mark.parametrize("n", [3, 5, 10])
def test_star_polygon_has_the_target_area_and_is_simple(n):
    keys = jax.random.split(jax.random.PRNGKey(n), 200)
    areas = jnp.linspace(0.5, 8.0, 200)
    verts = jax.vmap(lambda k, a: geometry.star_polygon(k, a, n, 10, 0.6, 0.45))(keys, areas)
    for v, a in zip(np.asarray(verts), np.asarray(areas)):
        np.testing.assert_allclose(polygon_area_ref(v[:n]), a, rtol=1e-4)
        assert np.all(v[n:] == v[0])  # padding repeats vertex 0
        # Star-shaped about the origin: angles strictly increase around the ring.
        ang = np.arctan2(v[:n, 1], v[:n, 0])
        steps = np.mod(np.roll(ang, -1) - ang, 2 * np.pi)
        assert np.all(steps > 0)
        np.testing.assert_allclose(steps.sum(), 2 * np.pi, rtol=1e-5)  # winds exactly once
    np.testing.assert_allclose(jax.vmap(geometry.polygon_area, in_axes=(0, None))(verts, n), areas, rtol=1e-4)


def test_polygon_clearance_matches_reference():
    rng = np.random.default_rng(3)
    for i in range(40):
        n = int(rng.integers(3, 11))
        verts = np.asarray(geometry.star_polygon(jax.random.PRNGKey(i), 3.0, n, 10, 0.6, 0.45))
        pts = rng.uniform(-3, 3, (50, 2)).astype(np.float32)
        dist, inside = geometry.polygon_clearance(jnp.asarray(pts), jnp.asarray(verts))
        for p, d, ins in zip(pts, np.asarray(dist), np.asarray(inside)):
            want = min(point_segment_distance_ref(p, verts[k], verts[(k + 1) % n]) for k in range(n))
            np.testing.assert_allclose(d, want, atol=1e-5)
            if want > 1e-4:
                assert bool(ins) == point_in_polygon_ref(p, verts[:n])


def test_segments_cross_matches_reference_including_touching_and_collinear():
    rng = np.random.default_rng(4)
    # Integer coordinates make touching and collinear cases common and exactly representable.
    for _ in range(50):
        p0, p1 = rng.integers(0, 5, (2, 2)).astype(np.float32)
        segs = rng.integers(0, 5, (30, 2, 2)).astype(np.float32)
        got = np.asarray(geometry.segments_cross(jnp.asarray(p0), jnp.asarray(p1), jnp.asarray(segs)))
        want = [segments_intersect_ref(p0, p1, s[0], s[1]) for s in segs]
        np.testing.assert_array_equal(got, want)


nearest = jax.jit(geometry.nearest_segment)


@pytest.mark.slow
def test_nearest_segment_names_the_segment_cast_rays_reads_on_random_segments():
    rng = np.random.default_rng(5)
    checked = hits = 0
    for scene in range(150):
        E = int(rng.integers(1, 40))
        segs = rng.uniform(0, 10, (E, 2, 2)).astype(np.float32)
        mask = rng.random(E) < 0.8
        origin = rng.uniform(0, 10, 2).astype(np.float32)
        angles = rng.uniform(-np.pi, np.pi, 64).astype(np.float32)
        idx = np.asarray(nearest(origin, angles, segs, mask, R))
        dist = np.asarray(cast(origin, angles, segs, mask, R))
        assert idx.dtype == np.int32
        np.testing.assert_array_equal(idx >= 0, dist < R, err_msg=f"scene {scene}")  # cast_rays' decision
        assert np.all(mask[idx[idx >= 0]])
        want = cast_rays_ref(origin, angles, segs, mask, R)
        ok = grazing_margin(origin, angles, segs, mask) > 1e-5
        np.testing.assert_array_equal(idx[ok] >= 0, want[ok] < R)
        for i in np.flatnonzero(ok & (idx >= 0)):  # the named segment alone, in float64, is the nearest hit
            one = np.zeros(E, bool)
            one[idx[i]] = True
            alone = cast_rays_ref(origin, angles[i:i + 1], segs, one, R)[0]
            np.testing.assert_allclose(alone, want[i], atol=1e-4, rtol=0, err_msg=f"scene {scene} ray {i}")
            np.testing.assert_allclose(alone, dist[i], atol=1e-4, rtol=0)
            hits += 1
        checked += ok.sum()
    assert checked > 7000 and hits > 2000


def test_nearest_segment_degenerate_cases():
    segs = square_segments()  # edges: 0 bottom (y=-1), 1 right (x=4), 2 top (y=1), 3 left (x=2)
    on = jnp.ones(4, bool)
    # Straight at the left edge, and away from the square.
    np.testing.assert_array_equal(nearest(jnp.zeros(2), jnp.array([0.0, np.pi]), segs, on, R), [3, -1])
    # Through the corner (2, -1) shared by edges 3 and 0: either one (a float32 tie), not a miss.
    assert int(nearest(jnp.array([1.0, -2.0]), jnp.array([np.pi / 4]), segs, on, R)[0]) in (0, 3)
    # Along the top edge's line from (0, 1): grazes edge 2, hits edge 3 at its end (2, 1).
    np.testing.assert_array_equal(nearest(jnp.array([0.0, 1.0]), jnp.array([0.0]), segs, on, R), [3])
    # Masked, out of range, and an origin on edge 2 (cast_rays reads 0 everywhere).
    np.testing.assert_array_equal(nearest(jnp.zeros(2), jnp.array([0.0]), segs, jnp.array([1, 1, 1, 0], bool), R), [1])
    np.testing.assert_array_equal(nearest(jnp.zeros(2), jnp.array([0.0]), segs, on, 1.5), [-1])
    np.testing.assert_array_equal(nearest(jnp.array([3.0, 1.0]), jnp.linspace(-np.pi, np.pi, 5), segs, on, R), [2] * 5)


cast_rings = jax.jit(geometry.cast_rays_rings)


# Compiled once per vertex cap: run op by op, a scene's polygons cost about a thousand small
# compilations (one per operation and shape), most of this module's time.
_star_polygons = jax.jit(jax.vmap(lambda k, a, m, V: geometry.star_polygon(k, a, m, V, 0.6, 0.8, 0.15, 2.0),
                                  (0, 0, 0, None)), static_argnums=3)
_MAX_RINGS = 9


def _ring_scene(rng, R: int, V: int):
    """R (at most 9) random star polygons padded to V vertices, about a third absent -> rings,
    num_vertices. Drawn as 9 rows whatever R (rows are independent), so that one program serves
    every R."""
    keys = jax.random.split(jax.random.PRNGKey(int(rng.integers(1 << 30))), R)
    n = rng.integers(3, V + 1, R)
    pad = lambda x: np.concatenate([x, np.repeat(x[-1:], _MAX_RINGS - R, 0)])
    shapes = _star_polygons(pad(np.asarray(keys)), pad(rng.uniform(0.5, 4.0, R).astype(np.float32)), pad(n), V)[:R]
    rings = np.asarray(shapes) + rng.uniform(0, 10, (R, 1, 2)).astype(np.float32)
    return rings, np.where(rng.random(R) < 0.7, n, 0).astype(np.int32)


_polygon_edges = jax.jit(jax.vmap(geometry.polygon_edges))


def _ring_edges(rings, num_vertices):
    segs, mask = _polygon_edges(jnp.asarray(rings), jnp.asarray(num_vertices))
    return segs.reshape(-1, 2, 2), mask.reshape(-1)


@pytest.mark.slow
def test_cast_rays_rings_equals_cast_rays_on_the_ring_edges():
    rng = np.random.default_rng(3)
    checked = exact = 0
    for scene in range(60):
        V = int(rng.choice([4, 10, 16]))
        rings, nv = _ring_scene(rng, int(rng.integers(1, 10)), V)
        origin = rng.uniform(0, 10, 2).astype(np.float32)
        angles = rng.uniform(-np.pi, np.pi, 90).astype(np.float32)
        segs, mask = _ring_edges(rings, nv)
        got = np.asarray(cast_rings(origin, angles, rings, nv, R))
        # The same arithmetic per (ray, edge); the compiler may contract a product into a
        # multiply-add differently in the two loops, so equal to a few float32 ulps.
        same = np.asarray(cast(origin, angles, segs, mask, R))
        np.testing.assert_allclose(got, same, rtol=2e-6, atol=0, err_msg=f"scene {scene}")
        exact += np.sum(got == same)
        want = cast_rays_ref(origin, angles, np.asarray(segs), np.asarray(mask), R)
        ok = grazing_margin(origin, angles, np.asarray(segs), np.asarray(mask)) > 1e-5
        np.testing.assert_allclose(got[ok], want[ok], atol=1e-4, rtol=0)
        checked += ok.sum()
    assert checked > 4000 and exact > 0.95 * 60 * 90


def test_cast_rays_rings_visits_only_the_first_num_rings_also_batched():
    rng = np.random.default_rng(4)
    rings, nv = _ring_scene(rng, 8, 10)
    nv[:] = 6
    angles = jnp.linspace(-np.pi, np.pi, 64)
    origin = np.array([5.0, 5.0], np.float32)
    full = [np.asarray(cast_rings(origin, angles, rings, np.where(np.arange(8) < k, nv, 0), R)) for k in range(9)]
    assert len({f.tobytes() for f in full}) > 3  # the count matters on this scene
    for k in range(9):  # rings past the count are never read, whatever they hold
        np.testing.assert_array_equal(cast_rings(origin, angles, rings, nv, R, k), full[k])
    counts = jnp.array([0, 3, 8, 5])  # a traced, batched count: the loop runs to the largest
    got = jax.jit(jax.vmap(geometry.cast_rays_rings, in_axes=(None, None, None, None, None, 0)))(
        origin, angles, rings, nv, R, counts)
    np.testing.assert_array_equal(got, np.stack([full[int(k)] for k in counts]))


def test_cast_rays_rings_degenerate_cases():
    ring, nv = SQUARE[None], np.array([4], np.int32)
    for origin in ([3.0, 1.0], [2.0, 0.0], [4.0, 1.0]):  # on an edge or a vertex: 0
        np.testing.assert_array_equal(cast_rings(jnp.array(origin), jnp.linspace(-np.pi, np.pi, 11), ring, nv, R),
                                      np.zeros(11))
    np.testing.assert_allclose(cast_rings(jnp.array([1.0, -2.0]), jnp.array([np.pi / 4]), ring, nv, R),
                               [np.sqrt(2.0)], atol=1e-6)
    np.testing.assert_allclose(cast_rings(jnp.array([0.0, 1.0]), jnp.array([0.0]), ring, nv, R), [2.0], atol=1e-6)
    padded = np.concatenate([SQUARE, np.repeat(SQUARE[:1], 6, 0)])[None]  # padding repeats vertex 0
    np.testing.assert_array_equal(cast_rings(jnp.zeros(2), jnp.linspace(-1, 1, 9), padded, nv, R),
                                  cast_rings(jnp.zeros(2), jnp.linspace(-1, 1, 9), ring, nv, R))
    np.testing.assert_array_equal(cast_rings(jnp.zeros(2), jnp.array([0.0]), ring, np.array([0], np.int32), R), [R])
