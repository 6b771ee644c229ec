"""How Monte Carlo episodes end: a census of collisions by what the policy saw, and of timeouts.

Issue 11, part 2: does the UAV crash into obstacles that left its 180° field of view and came
back (the wrap-around of the paper's Fig. 1, which the TAO window is meant to remember), or into
ones it saw all along, and do its timeouts go round in circles? Issue 35, part 2: among moving
obstacles, who hit whom: was the obstacle hit static or moving, did the UAV's motion or the
obstacle's close the gap on the fatal step, and did the obstacle lie inside the sensor's sector?

    rec = jax.jit(lambda k: record_episodes(env, params, policy, k, history))(keys)
    census = classify(jax.device_get(rec))       # counts per class, per-episode labels

`record_episodes` plays exactly the episodes of `rollouts.rollouts` (same keys, same key use;
tested) and records, per step, where the UAV was, which obstacles its (noiseless) rangefinder
saw and which lay inside its sector, and what the final step hit and how. `policy` is a window
policy or any `rollouts.Actor`: `rollouts.reference_actor` and `rollouts.clairvoyant_actor` build the two
references' for a batch of episodes (tested equal to `rollouts.evaluate_reference`'s and
`evaluate_clairvoyant`'s episodes). `stream_records` records the same episodes through slots
that refill as soon as an episode ends (`scripts/census.py` runs it). `classify` (NumPy, on the
host) names every episode's end; its docstring gives the exact rules.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.env import geometry
from jaxnav.env.navenv import EnvParams, EnvState, NavEnv
from jaxnav.rl import rollouts

COLLISION_CLASSES = ("continuous", "wraparound", "late", "lost", "never", "wall")
TIMEOUT_CLASSES = ("looping", "not_looping")
CLASSES = ("goal",) + COLLISION_CLASSES + TIMEOUT_CLASSES
MOTION_CLASSES = ("static", "moving")  # the hit obstacle's `dynamic` flag
MOVER_CLASSES = ("uav", "obstacle")  # whose motion closed more of the gap on the fatal step
SECTOR_CLASSES = ("inside", "outside")  # the hit obstacle and the sensor's sector on the step before
# Every obstacle collision in exactly one of these, `motion/mover/sector`; walls apart.
SPLIT_CLASSES = tuple(f"{m}/{w}/{s}" for m in MOTION_CLASSES for w in MOVER_CLASSES for s in SECTOR_CLASSES) + (
    "wall",)


class Record(NamedTuple):
    """One recorded episode (leading axes for batches). T = max_steps, M = max obstacles.

    Row t of `pos`, `visible` and `sector` belongs to observation t, the one the policy acts on at
    step t (row 0: the reset observation; row `length`: the final, pre-reset one). Rows after
    `length` are padding (pos 0, visible and sector False). The three clearances are of the final
    step (`step_clearances`), per slot, so that the hit slot's can be read once it is known."""

    pos: jax.Array  # (T + 1, 2) UAV position at each observation
    visible: jax.Array  # (T + 1, M + 1) bool: obstacle slot j is the first hit of >= 1 beam; last: a wall is
    sector: jax.Array  # (T + 1, M) bool: obstacle slot j lies inside the sensor's sector (`sector_slots`)
    hit: jax.Array  # (M,) bool: obstacle slots in contact at the final step (`NavEnv.contacts`); False unless collision
    hit_wall: jax.Array  # () bool: the disk left the map at the final step
    goal: jax.Array  # () bool
    collision: jax.Array  # () bool
    length: jax.Array  # () int32 steps
    dynamic: jax.Array  # (M,) bool: the slots' `EnvState.dynamic` (fixed for the episode)
    clear_before: jax.Array  # (M,) final step: old UAV position, obstacles at their old places, m
    clear_uav: jax.Array  # (M,) final step, the UAV's motion alone: new UAV position, obstacles old, m
    clear_obstacle: jax.Array  # (M,) final step, the obstacles' motion alone: old UAV position, obstacles new, m


def visible_slots(env: NavEnv, state: EnvState, params: EnvParams, edges=None) -> jax.Array:
    """Which obstacle slots the rangefinder sees in `state` -> (M + 1,) bool; the last entry: any wall.

    Slot j is visible when it is the first hit, within `max_range`, of at least one beam of the
    noiseless scan (`geometry.nearest_segment` on `NavEnv.beam_frame`: the edges `NavEnv.scan`
    casts as rings, with `cast_rays`' arithmetic, so the same hit/miss decision per beam up to
    float32 rounding at exactly the range limit). Noise does not change which beams hit."""
    local, mask, rel_angles = env.beam_frame(state, params, edges)
    idx = geometry.nearest_segment(jnp.zeros(2), rel_angles, local, mask, params.max_range)
    M, V = env.max_obstacles, env.max_vertices
    slot = jnp.where(idx < 0, -1, jnp.minimum(idx // V, M))  # edges are slot-major; walls (M·V..) -> M
    return jnp.any(slot[:, None] == jnp.arange(M + 1), axis=0)


def sector_slots(env: NavEnv, state: EnvState, params: EnvParams, edges=None) -> jax.Array:
    """Which obstacle slots lie inside the sensor's sector in `state`, geometrically -> (M,) bool.

    The sector is the closed circular sector of the beams: the points q with |q - p| <= max_range
    and the bearing of q - p within [θ - φ, θ + φ] (p the UAV's position, θ its heading, φ
    `fov_half_angle`). Slot j is inside when it is active and some point of its polygon (boundary
    or interior) lies in the sector; equivalently, when p lies inside the polygon or some point of
    one of its edges does. Per edge (in the UAV's frame), the candidates for its point nearest p
    within the bearings are its two ends, the foot of the perpendicular from p (clamped to the
    edge) when their bearing is within φ, and its crossings with the sector's two bounding rays;
    the edge reaches into the sector when one of them is within max_range (the distance along an
    edge is convex, so its minimum over each stretch of the edge within the bearings is at one of
    these). Unlike `visible_slots` this ignores occlusion: an obstacle behind another, or between
    two beams, is inside the sector without being seen. `edges` as in `visible_slots`."""
    local, mask, _ = env.beam_frame(state, params, edges)
    M, V = env.max_obstacles, env.max_vertices
    a, b = local[:-4, 0], local[:-4, 1]  # (M·V, 2) each: obstacle edges, slot-major; the walls are not obstacles
    e = b - a
    R, phi = params.max_range, params.fov_half_angle
    within = lambda q: jnp.abs(jnp.arctan2(q[..., 1], q[..., 0])) <= phi
    norm = lambda q: jnp.sqrt(jnp.sum(q * q, axis=-1))
    len2 = jnp.sum(e * e, axis=-1)
    s = jnp.clip(-jnp.sum(a * e, axis=-1) / jnp.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    foot = a + s[:, None] * e
    reach = jnp.zeros(a.shape[0], bool)
    for q in (a, b, foot):
        reach |= within(q) & (norm(q) <= R)
    for side in (-1.0, 1.0):  # the bounding rays t·u, t >= 0: a + s·e = t·u with s in [0, 1]
        u = jnp.stack([jnp.cos(phi), side * jnp.sin(phi)])
        den = u[0] * e[:, 1] - u[1] * e[:, 0]
        s_ray = -(u[0] * a[:, 1] - u[1] * a[:, 0]) / jnp.where(den != 0, den, 1.0)
        t = jnp.sum((a + s_ray[:, None] * e) * u, axis=-1)
        reach |= (den != 0) & (s_ray >= 0.0) & (s_ray <= 1.0) & (t >= 0.0) & (t <= R)
    verts = state.centres[:, None, :] + state.shapes
    _, inside = jax.vmap(geometry.polygon_clearance, in_axes=(None, 0))(state.pos[None], verts)
    any_edge = jnp.any((reach & mask[:-4]).reshape(M, V), axis=1)
    return state.active & (any_edge | inside[:, 0])


def _signed_clearance(pos, centres, shapes):
    """Signed clearance of the point `pos` (2,) from each polygon (centres (M, 2), shapes (M, V, 2))
    -> (M,) m: the distance to its boundary, negative inside (`geometry.polygon_clearance`)."""
    verts = centres[:, None, :] + shapes
    dist, inside = jax.vmap(geometry.polygon_clearance, in_axes=(None, 0))(pos[None], verts)
    return jnp.where(inside[:, 0], -dist[:, 0], dist[:, 0])


def step_clearances(env: NavEnv, old: EnvState, new: EnvState, params: EnvParams):
    """Who closed the gap on the step `old` -> `new`: the clearance of the UAV's centre from each
    obstacle slot (signed, m, negative inside; the disk touches at `uav_radius`) three ways ->
    before (M,), uav (M,), obstacle (M,):

      before    UAV at its old position, obstacles at their old places;
      uav       the UAV's motion alone: UAV at its new position, obstacles at their old places;
      obstacle  the obstacles' motion alone: UAV at its old position, obstacles at their new places.

    A motion whose segment crosses an edge of the slot counts as reaching it: its clearance is
    then at most 0 (for the UAV, its step old -> new against the old polygon, the env's swept test;
    for the obstacle, the UAV's position moved by minus the obstacle's displacement, the same
    relative motion). With the step (ΔT·v̄ = 0.15 m) and an obstacle's move (<= 0.085 m) both
    shorter than `uav_radius`, no step that starts clear crosses an edge, so in the shipped
    scenarios the clearances are the end points' alone. The closings are `before - uav` and
    `before - obstacle`. A static obstacle does not move (its centre is unchanged to the bit), so
    its `obstacle` equals `before` and its closing is exactly 0; the UAV's is positive on a
    collision (its old position had clearance above `uav_radius`, or the previous step would have
    collided). Inactive slots: inf."""
    before = _signed_clearance(old.pos, old.centres, old.shapes)
    uav = _signed_clearance(new.pos, old.centres, old.shapes)
    obstacle = _signed_clearance(old.pos, new.centres, old.shapes)
    M, V = env.max_obstacles, env.max_vertices
    segs = env.obstacle_segments(old, params)
    edges, mask = segs[0][:-4].reshape(M, V, 2, 2), segs[1][:-4].reshape(M, V)
    crosses = lambda p0, p1, edges, mask: jnp.any(mask & geometry.segments_cross(p0, p1, edges))
    uav_cross = jax.vmap(crosses, in_axes=(None, None, 0, 0))(old.pos, new.pos, edges, mask)
    moved = new.centres - old.centres
    obst_cross = jax.vmap(crosses, in_axes=(None, 0, 0, 0))(old.pos, old.pos - moved, edges, mask)
    obst_cross &= jnp.any(moved != 0.0, axis=-1)
    uav = jnp.where(uav_cross, jnp.minimum(uav, 0.0), uav)
    obstacle = jnp.where(obst_cross, jnp.minimum(obstacle, 0.0), obstacle)
    off = lambda x: jnp.where(old.active, x, jnp.inf)
    return off(before), off(uav), off(obstacle)


def as_actor(policy, history: int | None) -> rollouts.Actor:
    """`policy` as is if it is a `rollouts.Actor`; else a window policy (`tao.WindowPolicy` or
    `policy(window, key) -> action`) on its last `history` observations (`rollouts.window_actor`)."""
    if isinstance(policy, rollouts.Actor):
        return policy
    if history is None:
        raise ValueError("a window policy needs its history (the window length)")
    return rollouts.window_actor(policy, history)


def record_from(env: NavEnv, params: EnvParams, policy, key, obs0, state: EnvState, history: int | None,
                max_steps: int, episode=0) -> Record:
    """One episode from (obs0 (obs_dim,), state), played as `rollouts.stream_actor` plays it (the
    same per-step key split: next chain key, the actor's, the step's), recorded -> Record.
    `policy`: a `rollouts.Actor`, or a window policy on its last `history` observations (`as_actor`;
    `training.run_episode`'s episode, same TAO window); `episode` () int: the index the actor reads
    (its plan, its forecast). `max_steps` (static) sizes the buffers and must be at least
    `params.max_steps_in_episode`, which ends the episode."""
    T, M = max_steps, env.max_obstacles
    actor = as_actor(policy, history)
    inf = jnp.full(M, jnp.inf)
    rec = Record(
        pos=jnp.zeros((T + 1, 2)).at[0].set(state.pos),
        visible=jnp.zeros((T + 1, M + 1), bool).at[0].set(visible_slots(env, state, params)),
        sector=jnp.zeros((T + 1, M), bool).at[0].set(sector_slots(env, state, params)),
        hit=jnp.zeros(M, bool), hit_wall=jnp.bool_(False), goal=jnp.bool_(False),
        collision=jnp.bool_(False), length=jnp.int32(0), dynamic=state.dynamic,
        clear_before=inf, clear_uav=inf, clear_obstacle=inf)

    def body(carry):
        rec, state, memory, key, _ = carry
        key, k_act, k_step = jax.random.split(key, 3)
        action, memory = actor.act(memory, state, k_act, episode)
        obs, new, _, done, info = env.step_env(k_step, state, action, params)
        edges = env.obstacle_segments(new, params)
        hit, wall = env.contacts(state.pos, new, params, edges)
        before, uav, obstacle = step_clearances(env, state, new, params)
        t = rec.length + 1
        rec = Record(pos=rec.pos.at[t].set(new.pos),
                     visible=rec.visible.at[t].set(visible_slots(env, new, params, edges)),
                     sector=rec.sector.at[t].set(sector_slots(env, new, params, edges)),
                     hit=hit & info["collision"], hit_wall=wall & info["collision"], goal=info["goal"],
                     collision=info["collision"], length=t, dynamic=rec.dynamic,
                     clear_before=before, clear_uav=uav, clear_obstacle=obstacle)
        return rec, new, actor.observe(memory, obs), key, done | (t >= T)

    carry = (rec, state, actor.init(obs0, state, episode), key, jnp.bool_(False))
    return jax.lax.while_loop(lambda c: ~c[-1], body, carry)[0]


def record_episodes(env: NavEnv, params: EnvParams, policy, keys: jax.Array, history: int | None = None,
                    max_steps: int | None = None) -> Record:
    """The episodes of `keys` (E, 2) recorded -> Record with a leading (E,) axis: with a window
    policy, those of `rollouts.rollouts(env, params, policy, keys, history)`; with a
    `rollouts.Actor`, those of `rollouts.stream_actor` on the same keys (reset from each key's first
    half, steps from its second), the actor reading episode index i for key i. Jittable and
    vmappable. `max_steps` (static) defaults to `int(params.max_steps_in_episode)`; pass it when
    `params` is traced (one program for every scenario)."""
    T = int(params.max_steps_in_episode) if max_steps is None else max_steps
    actor = as_actor(policy, history)

    def one(key, episode):
        k_reset, k_steps = jax.random.split(key)
        obs0, state = env.reset_env(k_reset, params)
        return record_from(env, params, actor, k_steps, obs0, state, history, T, episode)

    return jax.vmap(one)(keys, jnp.arange(keys.shape[0]))


def stream_records(env: NavEnv, params: EnvParams, policy, keys: jax.Array, slots: int, history: int | None = None,
                   max_steps: int | None = None, starts=None) -> Record:
    """The episodes of `record_episodes(env, params, policy, keys, history, max_steps)` (E = keys'
    (E, 2) leading axis), recorded through `slots` parallel slots, each starting the next episode
    as soon as its own ends (the loop of `rollouts.stream_actor`: the same starts, step keys and
    episode indices) -> the same Record with a leading (E,) axis (tested). A batch of episodes no
    longer waits for its slowest one, which matters for a costly actor (the clairvoyant's). Every
    episode's buffers (E, T + 1, ...) are carried through the loop, rows written at [episode, t].
    `starts`: `rollouts.episode_starts(env, params, keys, slots)` when the caller already has it."""
    T = int(params.max_steps_in_episode) if max_steps is None else max_steps
    actor = as_actor(policy, history)
    E, S, M = keys.shape[0], min(slots, keys.shape[0]), env.max_obstacles
    obs0s, states0 = rollouts.episode_starts(env, params, keys, S) if starts is None else starts
    chains = jax.vmap(jax.random.split)(keys)[:, 1]
    first = jax.lax.map(lambda st: (visible_slots(env, st, params), sector_slots(env, st, params)), states0,
                        batch_size=S)
    inf = jnp.full((E + 1, M), jnp.inf)  # row E collects what is not an episode's (idle slots)
    buf = Record(pos=jnp.zeros((E + 1, T + 1, 2)).at[:E, 0].set(states0.pos),
                 visible=jnp.zeros((E + 1, T + 1, M + 1), bool).at[:E, 0].set(first[0]),
                 sector=jnp.zeros((E + 1, T + 1, M), bool).at[:E, 0].set(first[1]),
                 hit=jnp.zeros((E + 1, M), bool), hit_wall=jnp.zeros(E + 1, bool), goal=jnp.zeros(E + 1, bool),
                 collision=jnp.zeros(E + 1, bool), length=jnp.zeros(E + 1, jnp.int32),
                 dynamic=jnp.zeros((E + 1, M), bool).at[:E].set(states0.dynamic),
                 clear_before=inf, clear_uav=inf, clear_obstacle=inf)
    init, act, observe = jax.vmap(actor.init), jax.vmap(actor.act), jax.vmap(actor.observe)

    def start(idx):  # (S,) episode indices -> fresh slots
        episode = jnp.minimum(idx, E - 1)
        obs0, state = jax.tree.map(lambda a: a[episode], (obs0s, states0))
        return dict(state=state, memory=init(obs0, state, episode), key=chains[episode], idx=idx,
                    t=jnp.zeros(S, jnp.int32))

    def measure(old, new):
        edges = env.obstacle_segments(new, params)
        hit, wall = env.contacts(old.pos, new, params, edges)
        return (hit, wall, visible_slots(env, new, params, edges), sector_slots(env, new, params, edges),
                *step_clearances(env, old, new, params))

    def step(carry):
        slot, buf, next_idx = carry
        chain = jax.vmap(lambda k: jax.random.split(k, 3))(slot["key"])  # (S, 3, 2): next chain, actor's, step's
        action, memory = act(slot["memory"], slot["state"], chain[:, 1], jnp.minimum(slot["idx"], E - 1))
        obs, new, _, done, info = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))(
            chain[:, 2], slot["state"], action, params)
        hit, wall, vis, sec, before, uav, obstacle = jax.vmap(measure)(slot["state"], new)
        t = jnp.minimum(slot["t"] + 1, T)
        row, col = jnp.minimum(slot["idx"], E), info["collision"]
        buf = Record(pos=buf.pos.at[row, t].set(new.pos), visible=buf.visible.at[row, t].set(vis),
                     sector=buf.sector.at[row, t].set(sec), hit=buf.hit.at[row].set(hit & col[:, None]),
                     hit_wall=buf.hit_wall.at[row].set(wall & col), goal=buf.goal.at[row].set(info["goal"]),
                     collision=buf.collision.at[row].set(col), length=buf.length.at[row].set(t), dynamic=buf.dynamic,
                     clear_before=buf.clear_before.at[row].set(before), clear_uav=buf.clear_uav.at[row].set(uav),
                     clear_obstacle=buf.clear_obstacle.at[row].set(obstacle))
        ended = (done | (t >= T)) & (slot["idx"] < E)
        # Each ended slot takes the next episode in order; past the last one it idles (idx = E).
        idx = jnp.where(ended, jnp.minimum(next_idx + jnp.cumsum(ended) - 1, E), slot["idx"])
        going = dict(state=new, memory=observe(memory, obs), key=chain[:, 0], idx=idx, t=t)
        pick = lambda fresh, old: jnp.where(ended.reshape((S,) + (1,) * (old.ndim - 1)), fresh, old)
        return jax.tree.map(pick, start(idx), going), buf, next_idx + jnp.sum(ended)

    carry = (start(jnp.arange(S)), buf, jnp.int32(S))
    buf = jax.lax.while_loop(lambda c: jnp.any(c[0]["idx"] < E), step, carry)[1]
    return jax.tree.map(lambda x: x[:E], buf)


# ---------------------------------------------------------------- host-side classification


def visibility_class(seen) -> str:
    """The class of a hit obstacle's visibility over the observations before a collision.

    seen: (n,) bool, n >= 1, oldest first, the last entry the observation the fatal action was
    chosen on. Exactly one of:
      continuous  every entry True;
      never       every entry False;
      lost        some True, the last False;
      late        the last True, the first False, and no False after the first True;
      wraparound  the last True and a False after the first True (seen, lost, seen again).
    """
    seen = np.asarray(seen, bool)
    if seen.size == 0:
        raise ValueError("need at least one observation")
    if seen.all():
        return "continuous"
    if not seen.any():
        return "never"
    if not seen[-1]:
        return "lost"
    first = int(np.argmax(seen))
    return "wraparound" if not seen[first:].all() else "late"


def count_runs(flags) -> int:
    """Number of maximal runs of consecutive True entries along the last axis -> int (or array)."""
    f = np.asarray(flags, bool)
    starts = f & ~np.concatenate([np.zeros(f.shape[:-1] + (1,), bool), f[..., :-1]], axis=-1)
    return starts.sum(-1)


def loop_stats(pos, radius: float = 0.5, gap: int = 20) -> dict:
    """Revisits of one trajectory pos (n, 2), n = length + 1 positions.

    Step t revisits step s when t - s >= gap and |pos_t - pos_s| <= radius. Returns
      returns      max over s of the number of separate runs of steps t that revisit s (how many
                   separate times the UAV came back to one place);
      union_runs   number of separate runs of steps that revisit some earlier step;
      revisits     number of steps that revisit some earlier step."""
    p = np.asarray(pos, np.float64)
    n = len(p)
    t, s = np.arange(n)[:, None], np.arange(n)[None, :]
    near = (t - s >= gap) & (np.linalg.norm(p[:, None] - p[None], axis=-1) <= radius)  # [t, s]
    revisit = near.any(1)
    return {"returns": int(count_runs(near.T).max()) if n else 0, "union_runs": int(count_runs(revisit)),
            "revisits": int(revisit.sum())}


def check_settings(history: int = 20, radius: float = 0.5, gap: int = 20, count: int = 3,
                   loop_rule: str = "anchor") -> None:
    """A ValueError, naming the setting and its range, unless `classify` can take these."""
    if loop_rule not in ("anchor", "union"):
        raise ValueError(f"loop_rule must be 'anchor' or 'union', got {loop_rule!r}")
    for name, value in (("history", history), ("gap", gap), ("count", count)):
        if not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if not radius >= 0:  # NaN too
        raise ValueError(f"radius must be >= 0 (metres), got {radius!r}")


def classify(record: Record, history: int = 20, radius: float = 0.5, gap: int = 20, count: int = 3,
             loop_rule: str = "anchor") -> dict:
    """Name the end of every recorded episode (NumPy; `record` with a leading (E,) axis).

    Goal: `goal`.

    Collision at step L (episode length L): the hit obstacle is the lowest obstacle slot in
    contact at step L (`Record.hit`; an obstacle contact wins over a wall contact in the same
    step); with no obstacle in contact it is `wall` (the disk left the map). Otherwise its
    visibility `Record.visible[:, slot]` over the observations max(0, L - history) .. L - 1 (the
    last `history` observations before the collision, all the policy's window held when it chose
    the fatal action; fewer when L < history) is classed by `visibility_class`: `continuous`
    (visible in all), `never` (in none), `lost` (visible in some, not in the last), `late` (not in
    the first, then from its first sighting in every one to the last), `wraparound` (visible, then
    not for at least one observation, then visible again, visible in the last). The six classes
    are exhaustive and mutually exclusive.

    Timeout (neither goal nor collision): over the positions pos_0 .. pos_L, step t revisits step
    s when t - s >= `gap` and |pos_t - pos_s| <= `radius` (`loop_stats`). `loop_rule="anchor"`
    (default): `looping` when some position s is revisited in at least `count` separate runs of
    steps, i.e. the UAV came back to one place `count` separate times. `loop_rule="union"`: when
    the steps that revisit anything form at least `count` separate runs. (A steady orbit revisits
    every step from its second lap on, one unbroken run: "union" calls it not looping, "anchor"
    counts one return per lap.) Standing still (speed 0) revisits on every step after `gap`, one
    run under both rules: not looping; neither is a straight run, however slow. Otherwise
    `not_looping`.

    Besides its visibility class, every obstacle collision is split three ways (`SPLIT_CLASSES`
    counts `motion/mover/sector`; a wall collision is `wall` in all three):
      motion  `static` or `moving`: the hit slot's `Record.dynamic`;
      mover   who closed the gap on the fatal step (`step_clearances`, the hit slot's): the UAV's
              motion alone closed `closed_uav = clear_before - clear_uav`, the obstacle's alone
              `closed_obstacle = clear_before - clear_obstacle` (m; negative: it opened the gap);
              `obstacle` when closed_obstacle > closed_uav, else `uav`. A static obstacle's
              closing is exactly 0 and the UAV's positive: always `uav` (tested);
      sector  `inside` when the hit slot lay inside the sensor's sector (`sector_slots`) on
              observation L - 1, the one the fatal action was chosen on; else `outside`.

    -> {"counts": {class: int for every class in CLASSES}, "labels": (E,) str,
        "slot": (E,) int (hit obstacle slot, -1 if none), "returns", "union_runs": (E,) int
        (timeouts; -1 otherwise), "motion", "mover", "sector": (E,) str ("" unless a collision),
        "closed_uav", "closed_obstacle", "clear_before": (E,) float (m; nan unless an obstacle
        collision), "split": {class: int for every class in SPLIT_CLASSES}, "episodes": E}
    """
    check_settings(history, radius, gap, count, loop_rule)
    r = jax.tree.map(np.asarray, record)
    E = r.length.shape[0]
    labels = np.empty(E, object)
    slot = np.full(E, -1)
    returns = np.full(E, -1)
    union = np.full(E, -1)
    motion, mover, sector = (np.full(E, "", object) for _ in range(3))
    closed_uav, closed_obstacle, before = (np.full(E, np.nan) for _ in range(3))
    for e in range(E):
        L = int(r.length[e])
        if r.goal[e]:
            labels[e] = "goal"
        elif r.collision[e]:
            if r.hit[e].any():
                j = slot[e] = int(np.argmax(r.hit[e]))
                labels[e] = visibility_class(r.visible[e, max(0, L - history):L, j])
                before[e] = r.clear_before[e, j]
                closed_uav[e] = r.clear_before[e, j] - r.clear_uav[e, j]
                closed_obstacle[e] = r.clear_before[e, j] - r.clear_obstacle[e, j]
                motion[e] = "moving" if r.dynamic[e, j] else "static"
                mover[e] = "obstacle" if closed_obstacle[e] > closed_uav[e] else "uav"
                sector[e] = "inside" if r.sector[e, L - 1, j] else "outside"
            elif r.hit_wall[e]:
                labels[e] = motion[e] = mover[e] = sector[e] = "wall"
            else:
                raise ValueError(f"episode {e} collided with nothing in contact: the record is inconsistent")
        else:
            stats = loop_stats(r.pos[e, :L + 1], radius, gap)
            returns[e], union[e] = stats["returns"], stats["union_runs"]
            runs = stats["returns"] if loop_rule == "anchor" else stats["union_runs"]
            labels[e] = "looping" if runs >= count else "not_looping"
    counts = {c: int(np.sum(labels == c)) for c in CLASSES}
    joined = np.array([f"{m}/{w}/{s}" if m not in ("", "wall") else m for m, w, s in zip(motion, mover, sector)])
    split = {c: int(np.sum(joined == c)) for c in SPLIT_CLASSES}
    return {"counts": counts, "labels": labels.astype(str), "slot": slot, "returns": returns,
            "union_runs": union, "motion": motion.astype(str), "mover": mover.astype(str),
            "sector": sector.astype(str), "closed_uav": closed_uav, "closed_obstacle": closed_obstacle,
            "clear_before": before, "split": split, "episodes": E}
