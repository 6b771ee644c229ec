"""A clairvoyant reference: the map-aware reference's plan, plus the future of the moving obstacles.

    future = clairvoyant.forecast(env, params, state, chain_key, steps)   # (steps, M, 2), once per episode
    action, memory = clairvoyant.act(plan, state, future[t : t + HORIZON], memory, key, params)

What a scenario with moving obstacles allows. The obstacles' random walk does not depend on the
UAV (`NavEnv.move_obstacles`), and an evaluation fixes each episode's per-step keys, so their
whole future is known before the episode starts: `forecast` replays it from the episode's step
chain (the key that `jaxnav.rl.rollouts` splits in three each step, the third to `env.step_env`,
whose first half moves the obstacles). The controller flies with the agents' own actions, limits,
time limit and collision rule, through `env.step_env`; it has no sensor and needs none.

**Acting** (`act`) is sampling model-predictive control, each step from the true state:

1. candidates: `SAMPLES` action sequences of `HORIZON` steps, piecewise constant over `BLOCKS`
   blocks: the last step's choice shifted by one step (so a plan is kept while it stays good), the
   map-aware reference's own actions flown on the static map (`reference.act`), holding still,
   turning left or right (in place or flying) and then flying straight (`turns`), and random
   sequences, half of them perturbations of the kept one, half uniform;
2. each is flown through the env's kinematics (eq. 1: the step moves along the old heading) and
   checked against every obstacle where the forecast puts it at that step, and the walls: a step
   fails when the disk's clearance is at most `uav_radius + SAFETY` (or the centre is inside);
3. the best is the one that reaches the goal soonest; else, among those with no failure before
   the horizon (or the episode's time limit), the least cost to go at its end: the static plan's
   distance to the goal disk (`reference.Plan.field`, read at the four nodes around the point, plus
   the way there), plus `RISK` per metre that its closest approach to a moving obstacle falls short
   of `uav_radius + RISK_RANGE`; else the one that fails latest. Its first action is flown.

Why a clearance test at the step's end points is enough for the env's swept test (the step's
segment crossing an edge): a step is at most ΔT·v̄ = 0.15 m long and an obstacle moves at most
ΔT·√2·s = 0.085 m per step; both end points keep a clearance above 0.2 - 0.085 m from the obstacle's
new place, and a segment shorter than the sum of its end points' clearances crosses no edge (as in
`reference`). `SAFETY` covers float32 rounding between these kinematics and the env's.

The settings were chosen on 300 dynamic-v2 episodes of evaluation seed 1, never on the committed
Monte Carlo's (seed 0): a horizon of 24 steps in 4 blocks with 6 turn lengths collided in 0.080 of
them (0.090 without the turn-then-fly candidates), 36 steps in 6 blocks with 8 turn lengths in
0.047 (2026-12-23).

Everything is jittable and vmappable; the cost per step is SAMPLES x HORIZON clearance tests of a
point against every obstacle (see docs/evaluation.md for its time per episode).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav.env import geometry, planning, reference

NAME = "clairvoyant (knows the future, not learned)"
HORIZON = 36  # steps looked ahead (10.8 s; a moving obstacle covers up to 3 m) (ours)
SAMPLES = 96  # action sequences scored per step (ours)
BLOCKS = 6  # constant-action blocks per sequence (HORIZON / BLOCKS steps each) (ours)
SAFETY = 0.01  # m beyond the disk that every planned step keeps from obstacles and walls (ours)
RISK = 2.0  # cost (m of path) per m that the closest approach to a moving obstacle falls short of ... (ours)
RISK_RANGE = 0.3  # ... uav_radius + RISK_RANGE, m (ours)
TURNS = 8  # turn lengths of the turn-then-fly candidates: 0, 2, .., 14 steps (up to 4.2 rad) (ours)
PERTURB = 0.3  # std of the perturbations of the kept sequence, in action units (ours)


def forecast(env, params, state, chain_key: jax.Array, steps: int) -> jax.Array:
    """Where the obstacles will be after each of the next `steps` steps -> centres (steps, M, 2)
    (static ones stay). `state`: the episode's state now; `chain_key`: its step-chain key now (the
    second half of the episode key at reset, as `jaxnav.rl.rollouts` and `reference.rollout` split
    it). Row k equals `state.centres` after k + 1 steps of `env.step_env`, whatever the actions."""

    def one(carry, _):
        centres, velocity, key = carry
        key, _, k_step = jax.random.split(key, 3)
        k_walk = jax.random.split(k_step)[0]  # step_env's split: obstacles first, sensor noise second
        centres, velocity = env.move_obstacles(k_walk, state.replace(centres=centres, velocity=velocity), params)
        return (centres, velocity, key), centres

    return jax.lax.scan(one, (state.centres, state.velocity, chain_key), None, length=steps)[1]


def initial_memory() -> jax.Array:
    """The kept sequence at reset: holding still, (HORIZON, 2)."""
    return jnp.tile(jnp.array([-1.0, 0.0]), (HORIZON, 1))


def _fly(params, pos, yaw, actions):
    """The env's kinematics over a sequence: actions (H, 2) -> positions after each step (H, 2)."""

    def one(carry, a):
        pos, yaw = carry
        a = jnp.clip(a, -1.0, 1.0)
        v = 0.5 * (a[0] + 1.0) * params.max_speed
        w = a[1] * params.max_yaw_rate
        pos = pos + params.dt * v * jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
        yaw = reference._wrap(yaw + params.dt * w)
        return (pos, yaw), pos

    return jax.lax.scan(one, (pos, yaw), actions)[1]


def _reference_actions(plan, state, params):
    """The map-aware reference's actions over the horizon, flown on the static map -> (HORIZON, 2)."""

    def one(st, _):
        a = reference.act(plan, st, params)
        v = 0.5 * (a[0] + 1.0) * params.max_speed
        pos = st.pos + params.dt * v * jnp.stack([jnp.cos(st.yaw), jnp.sin(st.yaw)])
        return st.replace(pos=pos, yaw=reference._wrap(st.yaw + params.dt * a[1] * params.max_yaw_rate)), a

    return jax.lax.scan(one, state, None, length=HORIZON)[1]


def _blocks(x):
    """(N, BLOCKS, 2) -> (N, HORIZON, 2), each block held for HORIZON / BLOCKS steps."""
    return jnp.repeat(x, HORIZON // BLOCKS, axis=1)


def turns() -> jax.Array:
    """Turn, then fly straight at full speed: to the left or right, for 0, 2, .., 2·(TURNS - 1)
    steps, in place or at full speed -> (4 · TURNS, HORIZON, 2). The ways out of a trap that
    random blocks find only by chance."""
    k = jnp.arange(HORIZON)
    seqs = []
    for side in (-1.0, 1.0):
        for steps in range(0, 2 * TURNS, 2):
            for speed in (-1.0, 1.0):
                turning = k < steps
                seqs.append(jnp.stack([jnp.where(turning, speed, 1.0), jnp.where(turning, side, 0.0)], -1))
    return jnp.stack(seqs)


def candidates(plan, state, memory, key, params) -> jax.Array:
    """The action sequences scored this step -> (SAMPLES, HORIZON, 2) in [-1, 1]."""
    kept = jnp.concatenate([memory[1:], memory[-1:]])
    fixed = jnp.concatenate([jnp.stack([kept, _reference_actions(plan, state, params), initial_memory()]), turns()])
    n = SAMPLES - fixed.shape[0]
    k_near, k_far = jax.random.split(key)
    noise = PERTURB * _blocks(jax.random.normal(k_near, (n // 2, BLOCKS, 2)))
    far = _blocks(jax.random.uniform(k_far, (n - n // 2, BLOCKS, 2), minval=-1.0, maxval=1.0))
    return jnp.clip(jnp.concatenate([fixed, kept + noise, far]), -1.0, 1.0)


def _cost_to_go(plan, points, params):
    """The static plan's distance from each point (P, 2) to the goal disk: the best of the four
    nodes around it (the way there plus its field), or straight to the goal when it is in
    reach; points with neither get the straight-line distance plus the map's size -> (P,)."""
    n, K = plan.nodes, reference.WINDOW
    h = planning.spacing(params, n)
    j = jnp.clip(jnp.floor(points[:, 0] / h - 0.5), 0, n - 2).astype(jnp.int32)
    i = jnp.clip(jnp.floor(points[:, 1] / h - 0.5), 0, n - 2).astype(jnp.int32)
    best = jnp.full(points.shape[0], jnp.inf)
    for di in (0, 1):
        for dj in (0, 1):
            q = jnp.stack([(j + dj + 0.5) * h, (i + di + 0.5) * h], axis=-1)
            best = jnp.minimum(best, jnp.linalg.norm(points - q, axis=-1) + plan.field[i + di + K, j + dj + K])
    to_goal = jnp.maximum(jnp.linalg.norm(points - plan.goal, axis=-1) - params.goal_radius, 0.0)
    best = jnp.where(to_goal < 0.5, jnp.minimum(best, to_goal), best)
    return jnp.where(jnp.isfinite(best), best, to_goal + params.map_size)


def _clearances(state, future, points, params):
    """Clearance of the disk centres `points` (N, H, 2) at each step, from every obstacle where the
    forecast `future` (H, M, 2) puts it and from the walls -> (N, H) m (negative inside), and from
    the moving obstacles alone -> (N, H)."""
    verts = future[:, :, None, :] + state.shapes  # (H, M, V, 2)
    per_step = jax.vmap(jax.vmap(geometry.polygon_clearance, in_axes=(None, 0)), in_axes=(1, 0))
    dist, inside = per_step(points, verts)  # (H, M, N)
    dist = jnp.where(inside, -dist, dist)
    dist = jnp.where(state.active[None, :, None], dist, jnp.inf)
    moving = jnp.min(jnp.where(state.dynamic[None, :, None], dist, jnp.inf), axis=1).T
    walls = jnp.minimum(jnp.min(points, axis=-1), jnp.min(params.map_size - points, axis=-1))
    return jnp.minimum(jnp.min(dist, axis=1).T, walls), moving


def score(plan, state, future, sequences, params):
    """Each sequence's cost (lower is better; see the module docstring) -> (N,)."""
    N, H = sequences.shape[:2]
    pts = jax.vmap(lambda a: _fly(params, state.pos, state.yaw, a))(sequences)  # (N, H, 2)
    clear, moving = _clearances(state, future, pts, params)
    remaining = params.max_steps_in_episode - state.time  # steps until the time limit ends the episode
    steps = jnp.arange(1, H + 1)
    counts = steps[None, :] <= remaining
    fails = counts & (clear <= params.uav_radius + SAFETY)
    reached = counts & (jnp.linalg.norm(pts - plan.goal, axis=-1) <= params.goal_radius)
    first_fail = jnp.min(jnp.where(fails, steps, H + 1), axis=1)
    first_goal = jnp.min(jnp.where(reached, steps, H + 1), axis=1)
    end = jnp.minimum(remaining, H) - 1
    to_go = _cost_to_go(plan, pts[:, jnp.maximum(end, 0)], params)
    closest = jnp.min(jnp.where(counts, moving, jnp.inf), axis=1)
    risk = RISK * jnp.maximum(params.uav_radius + RISK_RANGE - closest, 0.0)
    big = 1e6
    return jnp.where(first_goal < first_fail, first_goal.astype(jnp.float32),
                     jnp.where(first_fail > H, big + to_go + risk, 2 * big + (H + 1 - first_fail)))


def act(plan, state, future, memory, key, params) -> tuple[jax.Array, jax.Array]:
    """The clairvoyant's action in `state` -> (action (2,) in [-1, 1]², memory (HORIZON, 2)).
    `future`: (HORIZON, M, 2) obstacle centres after each of the next HORIZON steps (`forecast`);
    `memory`: the sequence kept from the last step (`initial_memory()` at reset); `key` draws the
    random candidates."""
    seqs = candidates(plan, state, memory, key, params)
    best = seqs[jnp.argmin(score(plan, state, future, seqs, params))]
    return best[0], best
