"""A map-aware reference controller: it knows the level's static obstacles, plans on them, and
flies the plan with the agents' own actions. Not a learned policy; it has no sensor.

    plan = reference.plan(level, params)               # once per level (tens of ms on a CPU)
    action = reference.act(plan, state, params)        # each step; then env.step(key, state, action, params)

It answers what a scenario allows: an agent that knew the map, flying under the same unicycle
limits (v in [0, v̄], |ω| <= ω̄, ΔT), time limit and collision rule, through `env.step` with
actions in the env's action space. It does not see the dynamic obstacles (on `dynamic-*` it flies
as if they were not there), so its collisions there measure only how often the moving obstacles
cross a path planned without them.

**The plan** (`plan`): `planning.goal_distance_field` on the lattice of nodes whose clearance
exceeds `uav_radius + margin` (default `MARGIN` = 0.15 m beyond the disk), and the exact clearance
of every node (`planning.clearance`, static obstacles and walls). When the start cannot join that
lattice by a straight segment (a start in a pocket narrower than the margin allows, or a goal
reachable only through gaps narrower than it), the plan falls back to the lattice of
`planning.reachable` (margin h/√2). A level that lattice calls closed gets no plan: the reference
then holds its position until the time limit (a timeout, never a collision).

**Acting** (`act`), each step from the UAV's position p and heading θ:

1. waypoint: among the lattice nodes within `WINDOW` nodes of p, and the goal itself, those q
   joined to p by a *certified* straight segment: `|p - q| < c_p + c_q - 2 (uav_radius + SAFETY)`,
   c the exact clearances. Clearance is 1-Lipschitz, so every point of such a segment has clearance
   above `uav_radius + SAFETY` (each lies within c_p - r - SAFETY of p or c_q - r - SAFETY of q).
   Of these, the one that minimises |p - q| + (q's distance to go on the field) + `TURN_COST` ×
   (heading change); for the goal, |p - goal| - goal_radius. A waypoint that stays certified as
   p moves along the segment towards it keeps that cost falling, so the UAV does not cycle.
2. heading: if the heading error to the waypoint exceeds `TURN` rad, turn in place (v = 0) at up to
   ω̄; else fly at v̄ while turning towards it (ω = error / ΔT, clipped).
3. guard: the step's end point p + ΔT v (cos θ, sin θ) (the env's own kinematics: it moves along the
   old heading) must keep clearance above `uav_radius + GUARD`, and the step must not be longer than
   c_p + c_end (so it crosses no edge); else the speed falls to the distance to the waypoint, half
   that, then 0. v = 0 is always safe on static obstacles, and with the heading on the waypoint the
   step to it is certified, so the guard never deadlocks the UAV; it only slows it.

So on static obstacles it cannot collide (up to float32 rounding, which `GUARD` covers); what it can
do is time out (a lattice that over-closes a gap, a path longer than the time limit allows).
Everything is jittable and vmappable; `plan` runs two distance fields at most, so batch it with
`lax.map` (one level at a time is fastest on a CPU) rather than `vmap`.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from jaxnav.env import planning

NAME = "reference (map-aware, not learned)"
MARGIN = 0.15  # m beyond the UAV's disk that the planned lattice keeps from obstacles and walls (ours)
SAFETY = 0.02  # m: every certified segment keeps clearance above uav_radius + SAFETY (ours)
GUARD = 0.005  # m: a step may not end nearer than uav_radius + GUARD (covers float32 rounding) (ours)
TURN = 0.5  # rad: above this heading error the UAV turns in place (ours)
TURN_COST = 0.05  # m per rad of heading change added to a waypoint's cost: breaks ties, no zig-zag (ours)
WINDOW = 7  # nodes each side of the UAV's node searched for a waypoint (±0.7 m with 100 nodes) (ours)


@struct.dataclass
class Plan:
    """What the reference knows of a level. n = lattice nodes per axis, K = `WINDOW`; the two
    rasters are padded by K on every side (inf field, -inf clearance), so that a step reads its
    window with one `dynamic_slice`, also from a stack of plans."""

    field: jax.Array  # (n + 2K, n + 2K) distance to the goal disk along the planned lattice, m; inf off it
    clear: jax.Array  # (n + 2K, n + 2K) exact clearance of each node (static obstacles, walls), m
    goal: jax.Array  # (2,) the goal
    goal_clear: jax.Array  # () exact clearance of the goal, m
    margin: jax.Array  # () the margin of the lattice used (MARGIN, or h/√2 for the fallback); nan: no plan
    start_cost: jax.Array  # () the plan's distance to go from the start, m (inf: no plan)

    @property
    def nodes(self) -> int:
        return self.field.shape[-1] - 2 * WINDOW


def _wrap(a):
    return jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)


def _candidates(plan: Plan, pos, yaw, params, index=None):
    """The waypoints in reach of `pos`: the `WINDOW` nodes around it and the goal -> a dict of
    arrays (P,): their points (P, 2), base cost, cost with the turn, exact clearance, distance.
    `plan` is one level's, or with `index` a stack of plans (leading axis) and which one to read."""
    n, K = plan.nodes, WINDOW
    h = planning.spacing(params, n)
    i0 = jnp.clip(jnp.floor(pos[1] / h), 0, n - 1).astype(jnp.int32)
    j0 = jnp.clip(jnp.floor(pos[0] / h), 0, n - 1).astype(jnp.int32)
    if index is None:
        window = lambda a: jax.lax.dynamic_slice(a, (i0, j0), (2 * K + 1, 2 * K + 1))
        goal, goal_clear, start_cost = plan.goal, plan.goal_clear, plan.start_cost
    else:
        window = lambda a: jax.lax.dynamic_slice(a, (index, i0, j0), (1, 2 * K + 1, 2 * K + 1))[0]
        goal, goal_clear, start_cost = plan.goal[index], plan.goal_clear[index], plan.start_cost[index]
    field, clear = window(plan.field), window(plan.clear)
    offsets = (jnp.arange(2 * K + 1) - K).astype(jnp.float32)
    xs = (j0 + offsets + 0.5) * h  # padded nodes lie off the map and carry an inf field: never chosen
    ys = (i0 + offsets + 0.5) * h
    pts = jnp.stack(jnp.broadcast_arrays(xs[None, :], ys[:, None]), axis=-1).reshape(-1, 2)
    pts = jnp.concatenate([pts, goal[None]])
    to_go = jnp.concatenate([field.reshape(-1), jnp.zeros(1)])
    c_q = jnp.concatenate([clear.reshape(-1), goal_clear[None]])
    delta = pts - pos
    d = jnp.linalg.norm(delta, axis=-1)
    is_goal = jnp.arange(pts.shape[0]) == pts.shape[0] - 1
    turn = jnp.abs(_wrap(jnp.arctan2(delta[:, 1], delta[:, 0]) - yaw))
    base = jnp.where(is_goal, jnp.maximum(d - params.goal_radius, 0.0), d + to_go)
    # The goal counts only where the level has a plan: no plan, no goal either.
    usable = jnp.isfinite(to_go) & (jnp.isfinite(start_cost) | ~is_goal)
    return dict(pts=pts, base=base, cost=jnp.where(usable, base + TURN_COST * turn, jnp.inf), c_q=c_q, d=d)


def _pick(cands: dict, c_p, params, safety):
    """The cheapest of `_candidates` joined to the UAV (clearance `c_p`) by a segment certified with
    `safety` to spare -> (point (2,), cost (), found () bool, distance ())."""
    certified = cands["d"] < c_p + cands["c_q"] - 2.0 * (params.uav_radius + safety)
    cost = jnp.where(certified, cands["cost"], jnp.inf)
    k = jnp.argmin(cost)
    return cands["pts"][k], cands["base"][k], jnp.isfinite(cost[k]), cands["d"][k]


def plan(level, params, margin: float = MARGIN, nodes: int = planning.NODES) -> Plan:
    """The reference's plan of `level` (a `Level`, or anything with its obstacle fields, start, goal
    and yaw) -> Plan. Jittable and vmappable (but see the module docstring on batching)."""
    K = WINDOW
    xy = planning.node_coords(params, nodes)
    grid = jnp.stack(jnp.broadcast_arrays(xy[None, :], xy[:, None]), axis=-1).reshape(-1, 2)
    clear = jnp.pad(planning.clearance(level, params, grid).reshape(nodes, nodes), K, constant_values=-jnp.inf)
    goal_clear = planning.clearance(level, params, level.goal[None])[0]
    c_s = planning.clearance(level, params, level.start[None])[0]
    fine = planning.spacing(params, nodes) / math.sqrt(2.0)
    pad = lambda field: jnp.pad(field, K, constant_values=jnp.inf)

    def with_field(field, used):
        p = Plan(field=pad(field), clear=clear, goal=level.goal, goal_clear=goal_clear,
                 margin=jnp.asarray(used, jnp.float32), start_cost=jnp.float32(0.0))
        _, cost, found, _ = _pick(_candidates(p, level.start, level.yaw, params), c_s, params, SAFETY)
        return p.replace(start_cost=jnp.where(found, cost, jnp.inf))

    def planned():
        wide = with_field(planning.goal_distance_field(level, params, margin, nodes), margin)
        narrow = lambda: with_field(planning.goal_distance_field(level, params, None, nodes), fine)
        return jax.lax.cond(jnp.isfinite(wide.start_cost), lambda: wide, narrow)

    none = lambda: Plan(field=pad(jnp.full((nodes, nodes), jnp.inf, jnp.float32)), clear=clear, goal=level.goal,
                        goal_clear=goal_clear, margin=jnp.float32(jnp.nan), start_cost=jnp.float32(jnp.inf))
    return jax.lax.cond(planning.reachable(level, params, nodes), planned, none)


def act(plan: Plan, state, params, index=None) -> jax.Array:
    """The reference's action for `state` (an `EnvState`) -> (2,) in the env's action space [-1, 1]²
    (v = (a₀ + 1)/2 · v̄, ω = a₁ · ω̄). Reads the state's static obstacles only. `plan`: the level's,
    or a stack of plans and the `index` of the level's (cheaper than gathering a whole plan per step)."""
    pos, yaw = state.pos, state.yaw
    c_p = planning.clearance(state, params, pos[None])[0]
    cands = _candidates(plan, pos, yaw, params, index)
    target, _, found, dist = _pick(cands, c_p, params, SAFETY)
    # Lost (no waypoint certified with SAFETY to spare, e.g. pushed near an obstacle): take any clear one.
    loose = _pick(cands, c_p, params, 0.0)
    target = jnp.where(found, target, loose[0])
    dist = jnp.where(found, dist, loose[3])
    found = found | loose[2]
    delta = target - pos
    err = _wrap(jnp.arctan2(delta[1], delta[0]) - yaw)
    omega = jnp.where(found, jnp.clip(err / params.dt, -params.max_yaw_rate, params.max_yaw_rate), 0.0)
    heading = jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
    reach = jnp.minimum(params.max_speed, dist / params.dt)
    speeds = jnp.stack([jnp.asarray(params.max_speed, jnp.float32), reach, 0.5 * reach])
    ends = pos + params.dt * speeds[:, None] * heading
    c_end = planning.clearance(state, params, ends)
    safe = (c_end > params.uav_radius + GUARD) & (params.dt * speeds < c_p + c_end)
    v = jnp.where(safe[0], speeds[0], jnp.where(safe[1], speeds[1], jnp.where(safe[2], speeds[2], 0.0)))
    v = jnp.where(found & (jnp.abs(err) <= TURN), v, 0.0)
    return jnp.stack([2.0 * v / params.max_speed - 1.0, omega / params.max_yaw_rate])


def rollout(env, params, level, key, the_plan: Plan | None = None) -> dict:
    """One episode of the reference from `level`, with the step keys of episode key `key` as the
    evaluation's episodes have them (`jaxnav.rl.rollouts.rollouts`: the key's second half, split
    in three each step, the third to `env.step_env`), so the dynamic obstacles move as they do for
    every policy -> {goal, collision, length, path_length, ret}. Vmappable; a `while_loop` to the
    episode's end. `the_plan`: `plan(level, params)` when the caller already has it."""
    p = plan(level, params) if the_plan is None else the_plan
    _, state = env.reset_to_level(level, params)
    key = jax.random.split(key)[1]

    def body(c):
        state, key, out, _ = c
        key, _, k_step = jax.random.split(key, 3)
        _, new, reward, done, info = env.step_env(k_step, state, act(p, state, params), params)
        out = dict(goal=info["goal"], collision=info["collision"], length=out["length"] + 1,
                   path_length=out["path_length"] + jnp.linalg.norm(new.pos - state.pos), ret=out["ret"] + reward)
        return new, key, out, done

    out = dict(goal=jnp.bool_(False), collision=jnp.bool_(False), length=jnp.int32(0),
               path_length=jnp.float32(0.0), ret=jnp.float32(0.0))
    return jax.lax.while_loop(lambda c: ~c[3], body, (state, key, out, jnp.bool_(False)))[2]
