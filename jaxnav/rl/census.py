"""How Monte Carlo episodes end: a census of collisions by what the policy saw, and of timeouts.

Issue 11, part 2: does the UAV crash into obstacles that left its 180° field of view and came
back (the wrap-around of the paper's Fig. 1, which the TAO window is meant to remember), or into
ones it saw all along, and do its timeouts go round in circles?

    rec = jax.jit(lambda k: record_episodes(env, params, policy, k, history))(keys)
    census = classify(jax.device_get(rec))       # counts per class, per-episode labels

`record_episodes` plays exactly the episodes of `rollouts.rollouts` (same keys, same key use;
tested) and records, per step, where the UAV was and which obstacles its (noiseless) rangefinder
saw, and what the final step hit. `classify` (NumPy, on the host) names every episode's end; its
docstring gives the exact rules.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.env import geometry
from jaxnav.env.navenv import EnvParams, EnvState, NavEnv
from jaxnav.rl import tao

COLLISION_CLASSES = ("continuous", "wraparound", "late", "lost", "never", "wall")
TIMEOUT_CLASSES = ("looping", "not_looping")
CLASSES = ("goal",) + COLLISION_CLASSES + TIMEOUT_CLASSES


class Record(NamedTuple):
    """One recorded episode (leading axes for batches). T = max_steps, M = max obstacles.

    Row t of `pos` and `visible` belongs to observation t, the one the policy acts on at step t
    (row 0: the reset observation; row `length`: the final, pre-reset one). Rows after `length`
    are padding (pos 0, visible False)."""

    pos: jax.Array  # (T + 1, 2) UAV position at each observation
    visible: jax.Array  # (T + 1, M + 1) bool: obstacle slot j is the first hit of >= 1 beam; last: a wall is
    hit: jax.Array  # (M,) bool: obstacle slots in contact at the final step (`NavEnv.contacts`); False unless collision
    hit_wall: jax.Array  # () bool: the disk left the map at the final step
    goal: jax.Array  # () bool
    collision: jax.Array  # () bool
    length: jax.Array  # () int32 steps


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


def record_from(env: NavEnv, params: EnvParams, policy, key, obs0, state: EnvState, history: int,
                max_steps: int) -> Record:
    """One episode from (obs0, state), played as `training.run_episode` plays it (same per-step key
    split, same TAO window), recorded. `max_steps` (static) sizes the buffers and must be at least
    `params.max_steps_in_episode`, which ends the episode. `policy` as in `run_episode`."""
    T, M = max_steps, env.max_obstacles
    policy = tao.as_window_policy(policy)
    rec = Record(
        pos=jnp.zeros((T + 1, 2)).at[0].set(state.pos),
        visible=jnp.zeros((T + 1, M + 1), bool).at[0].set(visible_slots(env, state, params)),
        hit=jnp.zeros(M, bool), hit_wall=jnp.bool_(False), goal=jnp.bool_(False),
        collision=jnp.bool_(False), length=jnp.int32(0))

    def body(carry):
        rec, state, window, key, _ = carry
        key, k_act, k_step = jax.random.split(key, 3)
        obs, new, _, done, info = env.step_env(k_step, state, policy.act(window, k_act), params)
        edges = env.obstacle_segments(new, params)
        hit, wall = env.contacts(state.pos, new, params, edges)
        t = rec.length + 1
        rec = Record(pos=rec.pos.at[t].set(new.pos),
                     visible=rec.visible.at[t].set(visible_slots(env, new, params, edges)),
                     hit=hit & info["collision"], hit_wall=wall & info["collision"], goal=info["goal"],
                     collision=info["collision"], length=t)
        return rec, new, tao.push_window(window, policy.row(obs)), key, done | (t >= T)

    carry = (rec, state, tao.init_window(policy.row(obs0), history), key, jnp.bool_(False))
    return jax.lax.while_loop(lambda c: ~c[-1], body, carry)[0]


def record_episodes(env: NavEnv, params: EnvParams, policy, keys: jax.Array, history: int,
                    max_steps: int | None = None) -> Record:
    """The episodes of `rollouts.rollouts(env, params, policy, keys, history)`, recorded -> Record
    with a leading (E,) axis. Jittable and vmappable. `max_steps` (static) defaults to
    `int(params.max_steps_in_episode)`; pass it when `params` is traced (one program for every scenario)."""
    T = int(params.max_steps_in_episode) if max_steps is None else max_steps

    def one(key):
        k_reset, k_steps = jax.random.split(key)
        obs0, state = env.reset_env(k_reset, params)
        return record_from(env, params, policy, k_steps, obs0, state, history, T)

    return jax.vmap(one)(keys)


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

    -> {"counts": {class: int for every class in CLASSES}, "labels": (E,) str,
        "slot": (E,) int (hit obstacle slot, -1 if none), "returns", "union_runs": (E,) int
        (timeouts; -1 otherwise), "episodes": E}
    """
    if loop_rule not in ("anchor", "union"):
        raise ValueError(f"loop_rule must be 'anchor' or 'union', got {loop_rule!r}")
    if history < 1 or gap < 1 or count < 1 or radius < 0:
        raise ValueError("need history, gap, count >= 1 and radius >= 0")
    r = jax.tree.map(np.asarray, record)
    E = r.length.shape[0]
    labels = np.empty(E, object)
    slot = np.full(E, -1)
    returns = np.full(E, -1)
    union = np.full(E, -1)
    for e in range(E):
        L = int(r.length[e])
        if r.goal[e]:
            labels[e] = "goal"
        elif r.collision[e]:
            if r.hit[e].any():
                slot[e] = int(np.argmax(r.hit[e]))
                labels[e] = visibility_class(r.visible[e, max(0, L - history):L, slot[e]])
            elif r.hit_wall[e]:
                labels[e] = "wall"
            else:
                raise ValueError(f"episode {e} collided with nothing in contact: the record is inconsistent")
        else:
            stats = loop_stats(r.pos[e, :L + 1], radius, gap)
            returns[e], union[e] = stats["returns"], stats["union_runs"]
            runs = stats["returns"] if loop_rule == "anchor" else stats["union_runs"]
            labels[e] = "looping" if runs >= count else "not_looping"
    counts = {c: int(np.sum(labels == c)) for c in CLASSES}
    return {"counts": counts, "labels": labels.astype(str), "slot": slot, "returns": returns,
            "union_runs": union, "episodes": E}
