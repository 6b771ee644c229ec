"""How a map's obstacles are made: one function per world version.

A world is the rule that turns a key, a start, a goal and `EnvParams` into the obstacle arrays of
`EnvState`; everything else (sensor, dynamics, reward, limits, Table I counts) is the
environment's and is the same in every world. `NavEnv(world="v1")` calls `WORLDS["v1"].obstacles`
at reset. A further world is a new function and a new `World` entry here, not an edit of the
environment.

* **v0**, the first reading of the paper (SPEC §2): star polygons of 5-10 vertices, kept 1 m clear
  of start and goal, centres uniform in the map (obstacles may overhang the walls), areas summing
  to ρL² in expectation. Kept bit for bit: the committed results were trained on it.
* **v1**, the paper's words read literally (SPEC §2, "World versions"): an obstacle is resampled
  only when it overlaps the UAV's footprint at start or goal (0.3 m), every obstacle lies inside
  the map, the mean covered fraction (union inside the map) is ρ (a calibrated area scale per
  scenario), and the polygons are strongly non-convex (more vertices, spikier radii, a lower
  radius floor), fixed from geometry alone before any training (`scripts/world_stats.py`).
* **v2**, v1 conditioned on a solvable map: v1's obstacles exactly (shapes, counts, areas,
  placement clear of v1's start and goal draws), then a start and goal joined inside the free
  region of the conservative lattice of `jaxnav.env.planning` (`V2_NODES`), so every map is
  solvable among its static obstacles (`obstacles_v2`). The world returns "start" and "goal" with
  the obstacles, which the environment uses in place of its own draw.

Every function works on one map and is `vmap`-ed by the caller. M = max obstacles, V = max vertices,
K = placement tries (static sizes of `NavEnv`).
"""
from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from jaxnav._jaxutil import threefry
from jaxnav.env import geometry, planning


def _areas_shapes(key, params, M: int, V: int):
    """Obstacle areas ~ N(mean, (std·mean)²) clipped, mean = area_scale·ρL²/Z, and star polygons
    of those exact areas -> keys left for placement, num_vertices (M,), shapes (M, V, 2)."""
    count = params.num_static + params.num_dynamic
    mean_area = params.area_scale * params.density * params.map_size**2 / jnp.maximum(count, 1)
    k_area, k_nv, k_shape, k_pos, k_vel = jax.random.split(threefry(key), 5)
    rel_area = jnp.clip(
        1.0 + params.area_std * jax.random.normal(k_area, (M,)), params.area_min, params.area_max
    )
    num_vertices = jax.random.randint(k_nv, (M,), params.min_vertices, params.max_vertices + 1)

    def shape_fn(k, a, n):
        return geometry.star_polygon(k, a, n, V, params.irregularity, params.spikiness,
                                     params.radius_min, params.radius_max)

    shapes = jax.vmap(shape_fn)(jax.random.split(k_shape, M), rel_area * mean_area, num_vertices)
    return (k_pos, k_vel), num_vertices, shapes


def _clear_of(start, goal, clearance, centres, shape, K: int):
    """Which of the candidate centres (K, 2) keep `shape` (V, 2) at least `clearance` from both
    start and goal, neither inside it -> (K,) bool."""
    points = jnp.concatenate([start - centres, goal - centres])  # in the shape's frame
    dist, inside = geometry.polygon_clearance(points, shape)
    ok = (dist >= clearance) & ~inside
    return ok[:K] & ok[K:]


def _finish(key_vel, ok, cands, shapes, num_vertices, params, M: int) -> dict[str, jax.Array]:
    """Place each obstacle at its first clear candidate (left out if none) and draw the dynamic
    ones' velocities -> the obstacle fields of `EnvState`."""
    count = params.num_static + params.num_dynamic
    centres = cands[jnp.arange(M), jnp.argmax(ok, axis=1)]
    slot = jnp.arange(M)
    active = (slot < count) & jnp.any(ok, axis=1)
    dynamic = active & (slot >= params.num_static)
    velocity = jax.random.uniform(key_vel, (M, 2), minval=-params.dynamic_speed, maxval=params.dynamic_speed)
    return {
        "centres": centres,
        "shapes": shapes,
        "num_vertices": num_vertices.astype(jnp.int32),
        "active": active,
        "dynamic": dynamic,
        "velocity": jnp.where(dynamic[:, None], velocity, 0.0),
    }


def obstacles_v0(key, start, goal, params, M: int, V: int, K: int) -> dict[str, jax.Array]:
    """World v0: Z = num_static + num_dynamic star polygons, each placed at the first of K uniform
    centres in the map that keeps it `clearance` away from start and goal. An obstacle with no
    clear try is left out (< 0.2% of maps, tests/test_env.py)."""
    (k_pos, k_vel), num_vertices, shapes = _areas_shapes(key, params, M, V)
    cands = jax.random.uniform(k_pos, (M, K, 2), minval=0.0, maxval=params.map_size)
    ok = jax.vmap(lambda c, s: _clear_of(start, goal, params.clearance, c, s, K))(cands, shapes)
    return _finish(k_vel, ok, cands, shapes, num_vertices, params, M)


def obstacles_v1(key, start, goal, params, M: int, V: int, K: int) -> dict[str, jax.Array]:
    """World v1: as v0, but each candidate centre is uniform over the positions that keep the
    whole polygon inside the map (its bounding box within [0, L]²), and `clearance` is the
    UAV's footprint plus a margin (0.3 m), so only a real overlap with start or goal resamples."""
    (k_pos, k_vel), num_vertices, shapes = _areas_shapes(key, params, M, V)
    lo = -jnp.min(shapes, axis=1)  # (M, 2): the centre may not come nearer the walls than this
    hi = params.map_size - jnp.max(shapes, axis=1)
    u = jax.random.uniform(k_pos, (M, K, 2))
    # A polygon wider than the map (impossible at the Table I densities) is centred on that axis.
    cands = jnp.where((hi > lo)[:, None], lo[:, None] + u * (hi - lo)[:, None], 0.5 * params.map_size)
    ok = jax.vmap(lambda c, s: _clear_of(start, goal, params.clearance, c, s, K))(cands, shapes)
    return _finish(k_vel, ok, cands, shapes, num_vertices, params, M)


GOAL_TRIES = 32  # goal candidates per v2 map (16: 10.8% of static3 maps fall back, 64: 7.5%; 2,000 maps)
V2_NODES = 64  # lattice nodes per axis of v2's solvability test (h = 15.6 cm on the 10 m map)


class _Draft(NamedTuple):
    """The fields of a level that `jaxnav.env.planning` reads (the env's `Level` imports us)."""

    start: jax.Array
    goal: jax.Array
    centres: jax.Array
    shapes: jax.Array
    active: jax.Array
    dynamic: jax.Array


def _region_goal(regions, starts, key, params):
    """The fallback goal of v2 when no candidate joins a start: regions (S, nodes, W) packed,
    starts (S, 2) -> has_node (S,) (the start's region has a node in the spawn square at least
    `min_start_goal_dist` from it), node_of (the first such start), drawn (2,) (one such node of
    it, uniform, from `key`), farthest (2,) (the node of region 0 in the spawn square farthest from
    start 0) and any_home (region 0 has a node in the spawn square). The nodes are counted on the
    packed rows (popcounts), so only one word is ever unpacked: a quarter of the reset's cost
    when done on the unpacked lattice."""
    S = starts.shape[0]
    n, W = V2_NODES, planning.words(V2_NODES)
    lo, hi = params.spawn_margin, params.map_size - params.spawn_margin
    xy = planning.node_coords(params, n)
    square = (xy >= lo) & (xy <= hi)  # a goal stays in the spawn square (its space)
    # (S, rows, cols)
    d2 = (xy[None, None, :] - starts[:, None, 0:1]) ** 2 + (xy[None, :, None] - starts[:, None, 1:2]) ** 2
    home = regions & planning.pack(square[None, :] & square[:, None])  # (S, rows, W)
    far = home & planning.pack(d2 >= params.min_start_goal_dist**2)
    count = jnp.cumsum(jax.lax.population_count(far).reshape(S, -1).astype(jnp.int32), axis=1)  # (S, rows·W)
    has_node = count[:, -1] > 0
    node_of = jnp.argmax(has_node)
    pick = jnp.floor(jax.random.uniform(key) * count[node_of, -1]).astype(count.dtype)
    w = jnp.argmax(count[node_of] > pick)  # the word holding the pick-th node, row-major
    bits = planning.unpack(far[node_of].reshape(-1)[w][None], 32)  # (32,)
    b = jnp.argmax(jnp.cumsum(bits) > pick - (count[node_of, w] - jnp.sum(bits)))
    drawn = jnp.stack([xy[(w % W) * 32 + b], xy[w // W]])
    # In each row the node farthest from the start is the row's first or its last.
    row_bits = planning.unpack(home[0], n)  # (rows, cols)
    first, last = jnp.argmax(row_bits, axis=1), n - 1 - jnp.argmax(row_bits[:, ::-1], axis=1)
    ends = jnp.stack([first, last], axis=1)  # (rows, 2)
    end_d2 = jnp.where(jnp.any(row_bits, axis=1)[:, None], jnp.take_along_axis(d2[0], ends, axis=1), -1.0)
    r = jnp.argmax(end_d2.reshape(-1))
    farthest = jnp.stack([xy[ends.reshape(-1)[r]], xy[r // 2]])
    return has_node, node_of, drawn, farthest, jnp.any(home[0] != 0)


def obstacles_v2(key, start, goal, params, M: int, V: int, K: int) -> dict[str, jax.Array]:
    """World v2: v1's obstacles (placed clear of v1's start and goal draws, s0 and g0), then the
    first start of (s0, g0) whose free region on the lattice holds a goal candidate, and the first
    such candidate -> the obstacle fields of `EnvState`, "start" and "goal" (2,).

    A candidate is `min_start_goal_dist` from the start, `clearance` from every obstacle, and its
    nearest lattice node is in the start's region; the candidates are g0 (for s0) and
    `GOAL_TRIES - 1` uniform draws in the spawn square. Trying g0 as a second start rescues most
    maps whose s0 sits in a pocket without moving any obstacle. If neither start has a candidate,
    the goal is a node of the first start's region in the spawn square that has nodes
    `min_start_goal_dist` from it, drawn uniformly among those (a free node is more than
    uav_radius + h/√2 = 0.31 m from every static obstacle); if neither has, the start is s0 and
    the goal the farthest node of its region (the minimum distance then fails); if the region has
    no node in the spawn square (s0 boxed in within a node of itself), the obstacles are dropped and g0 kept."""
    obs = obstacles_v1(key, start, goal, params, M, V, K)
    draft = _Draft(start, goal, obs["centres"], obs["shapes"], obs["active"], obs["dynamic"])
    starts = jnp.stack([start, goal])
    regions = planning.start_regions(draft, params, starts, V2_NODES)  # (2, nodes, W)
    lo, hi = params.spawn_margin, params.map_size - params.spawn_margin
    more = jax.random.uniform(jax.random.fold_in(key, 2), (GOAL_TRIES - 1, 2), minval=lo, maxval=hi)
    cands = jnp.concatenate([goal[None], more])  # (G, 2); g0 is no goal for itself: too near
    rel = cands[None] - obs["centres"][:, None]  # (M, G, 2): candidates in each obstacle's frame
    dist, inside = jax.vmap(geometry.polygon_clearance)(rel, obs["shapes"])
    clear = jnp.all(~obs["active"][:, None] | ((dist >= params.clearance) & ~inside), axis=0)
    far = jnp.linalg.norm(cands[None] - starts[:, None], axis=-1) >= params.min_start_goal_dist  # (2, G)
    reached = jax.vmap(lambda r: planning.node_reached(r, cands, params, V2_NODES))(regions)
    ok = clear & far & reached  # (2, G)
    has = jnp.any(ok, axis=1)
    which = jnp.argmax(has)  # 0 unless only g0 as start works
    has_node, node_of, drawn, farthest, any_home = _region_goal(regions, starts, jax.random.fold_in(key, 3), params)
    found = jnp.any(has)
    new_start = jnp.where(found, starts[which], jnp.where(jnp.any(has_node), starts[node_of], start))
    fallback = jnp.where(jnp.any(has_node), drawn, jnp.where(any_home, farthest, goal))
    new_goal = jnp.where(found, cands[jnp.argmax(ok[which])], fallback)
    active = obs["active"] & (found | any_home)
    return {**obs, "active": active, "dynamic": obs["dynamic"] & active, "start": new_start, "goal": new_goal}


@dataclasses.dataclass(frozen=True)
class World:
    """A world version: its obstacle rule, the vertex cap it needs, the `EnvParams` values in
    which it differs from the defaults, and the area scale of each Table I scenario."""

    name: str
    obstacles: Callable
    max_vertices: int
    params: dict
    area_scale: dict


# The v1 obstacle settings, fixed from geometry alone before any v1 training (the figures and the
# command that prints them are in results/worlds.md). The area scales make the mean covered
# fraction (union inside the map, rasterised) equal ρ: `python scripts/world_stats.py --calibrate --maps 400`.
V1_PARAMS = dict(clearance=0.3, min_vertices=8, max_vertices=16, spikiness=0.8, radius_min=0.15,
                 radius_max=2.0)
V1_AREA_SCALE = {"static1": 1.196, "training": 1.284, "static2": 1.392, "static3": 1.531, "dynamic": 1.167}

WORLDS: dict[str, World] = {
    "v0": World("v0", obstacles_v0, 10, {}, {}),
    "v1": World("v1", obstacles_v1, 16, V1_PARAMS, V1_AREA_SCALE),
    "v2": World("v2", obstacles_v2, 16, V1_PARAMS, V1_AREA_SCALE),
}
LATEST = "v2"  # what a bare scenario name, `jaxnav.make("training")` and train.py use
