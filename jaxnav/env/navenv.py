"""A UAV flying to a goal among random irregular obstacles, sensed by a 180-beam rangefinder.

The environment of the TAO-TD3 paper (SPEC §2-4), written to gymnax's conventions so that any
gymnax-based trainer can use it unchanged:

    env, params = jaxnav.make("training")
    obs, state = env.reset(key, params)
    obs, state, reward, done, info = env.step(key, state, action, params)

`step` auto-resets: when `done`, the returned `obs`/`state` already belong to a fresh episode and
`info["final_observation"]` holds the last observation of the old one. Everything is a pure function of pytrees;
`jax.vmap` over keys, states and even `EnvParams` (the five scenarios differ only in values) works.
"""
from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxnav._jaxutil import threefry
from jaxnav.env import autoreset, geometry, worlds
from jaxnav.env.spaces import Box, Dict


@struct.dataclass
class EnvState:
    """Everything that changes during an episode. M = max obstacles, V = max vertices."""

    pos: jax.Array  # (2,) UAV position, m
    yaw: jax.Array  # () heading θ in (-π, π]
    goal: jax.Array  # (2,) goal position p*
    centres: jax.Array  # (M, 2) obstacle centres
    shapes: jax.Array  # (M, V, 2) obstacle vertices relative to their centre, ccw
    num_vertices: jax.Array  # (M,) int32, vertices in use per obstacle
    active: jax.Array  # (M,) bool, obstacle exists in this map
    dynamic: jax.Array  # (M,) bool, obstacle moves by a random walk
    velocity: jax.Array  # (M, 2) obstacle velocity, m/s (zero for static ones)
    time: jax.Array  # () int32, steps taken in this episode
    prev_pos: jax.Array  # (2,) position before the last step (= pos at reset): the swept collision test's segment


@struct.dataclass
class Level:
    """The start of one episode; `jaxnav.env.levels` saves and loads sets of them.
    M = max obstacles, V = max vertices (`NavEnv` sizes)."""

    start: jax.Array  # (2,) UAV position at reset
    goal: jax.Array  # (2,)
    yaw: jax.Array  # () initial heading
    centres: jax.Array  # (M, 2) obstacle centres
    shapes: jax.Array  # (M, V, 2) vertices relative to the centre, ccw, padded with vertex 0
    num_vertices: jax.Array  # (M,) int32
    active: jax.Array  # (M,) bool
    dynamic: jax.Array  # (M,) bool
    velocity: jax.Array  # (M, 2) initial velocity of the dynamic obstacles
    noise_key: jax.Array  # (2,) uint32: the key of the reset observation's sensor noise


@struct.dataclass
class EnvParams:
    """Everything that defines a scenario; values only, so a stack of params vmaps.

    Defaults are the paper's `training` scenario (Tables I and II); (ours) marks SPEC decisions.
    """

    # World and kinematics (eq. 1, Table II)
    map_size: float = 10.0  # L, m
    dt: float = 0.3  # ΔT, s
    max_speed: float = 0.5  # v̄, m/s
    max_yaw_rate: float = 1.0  # ω̄, rad/s
    max_steps_in_episode: int = 300  # episode limit (truncation); gymnax's name
    uav_radius: float = 0.2  # (ours) collision radius, m
    goal_radius: float = 0.5  # (ours) goal reached within, m
    spawn_margin: float = 1.0  # (ours) start and goal uniform in [margin, L - margin]^2
    min_start_goal_dist: float = 3.0  # (ours) m
    # Obstacles (Table I, SPEC §2)
    num_static: int = 8  # static obstacles
    num_dynamic: int = 0  # dynamic obstacles
    density: float = 0.25  # ρ: expected fraction of the map covered, areas ~ ρL²/Z
    area_std: float = 0.3  # (ours) std of an obstacle's area, as a fraction of the mean
    area_min: float = 0.3  # (ours) areas clipped to [area_min, area_max] x mean
    area_max: float = 2.0
    area_scale: float = 1.0  # (ours) mean area = area_scale·ρL²/Z; v1 calibrates it so that ρ is covered
    clearance: float = 1.0  # (ours) obstacles keep this far from start and goal, m
    min_vertices: int = 5  # (ours) vertices per obstacle, uniform in [min, max]
    max_vertices: int = 10  # (ours) at most NavEnv.max_vertices
    irregularity: float = 0.6  # (ours) angular gaps in [1 - irr, 1 + irr] before normalising
    spikiness: float = 0.45  # (ours) std of the vertex radii, relative
    radius_min: float = 0.2  # (ours) vertex radii clipped to [radius_min, radius_max], relative
    radius_max: float = 2.0
    dynamic_speed: float = 0.2  # velocities stay in [-s, s]^2, m/s
    dynamic_noise: float = 0.05  # (ours) random-walk std per step, m/s
    # Sensor (eq. 3-4, Table II)
    fov_half_angle: float = math.pi / 2  # φ
    max_range: float = 7.0  # s̄, m
    sensor_noise: float = 0.08  # σ^s, std of the noise on a beam that hits; 0 turns it off
    # Reward (eq. 5)
    terminal_reward: float = 100.0  # R
    alpha: float = 1.0  # velocity weight
    beta: float = 0.5  # angular-rate penalty
    lam: float = 0.5  # λ, proximity weight
    proximity_threshold: float = 1.0  # Γ(c) = max(threshold - c, 0), m


class NavEnv:
    """A UAV with unicycle kinematics flies to a goal in an L x L map of random irregular polygons,
    some moving, sensing them only through a rangefinder over its front half-plane (the paper's
    world; docs/env_card.md is this card with every value).

    - **Observation** `(3 + beam_groups,)` float32 in [0, 1]: `min(d / L, 1)` (distance to the
      goal), `(cos ψ + 1) / 2`, `(sin ψ + 1) / 2` (bearing of the goal relative to the heading),
      then per group of `num_beams / beam_groups` adjacent beams, right to left, its shortest noisy
      reading over `max_range`.
    - **Action** `(2,)` in [-1, 1], clipped: forward speed `v = (a0 + 1) / 2 * max_speed`, yaw rate
      `ω = a1 * max_yaw_rate`, integrated over `dt`.
    - **Reward** (eq. 5): `+terminal_reward` at the goal, `-terminal_reward` on a collision, else
      `alpha * v - beta * |ω| - lam * max(proximity_threshold - c, 0)`, c the shortest group
      reading in metres.
    - **Termination**: a collision (the disk of `uav_radius` touches an obstacle along the step's
      segment, or leaves the map) or the goal (within `goal_radius`, no collision). **Truncation**
      at `max_steps_in_episode`. `step` auto-resets (only the finished envs under `vmap`) and puts
      the ended episode's last observation in `info["final_observation"]`.
    - **State** `EnvState`: UAV pose, goal, the obstacles (centres, vertex offsets, counts,
      active and dynamic masks, velocities), the step count and the previous position.

    The instance holds only static things: the world version (how obstacles are made,
    `jaxnav.env.worlds`) and the sizes that fix array shapes; everything else is `EnvParams`, so
    one env (one compiled program) serves every scenario of its world. `max_vertices=None` takes
    the world's cap (v0: 10, v1 and v2: 16)."""

    def __init__(
        self,
        num_beams: int = 180,
        beam_groups: int = 20,
        max_obstacles: int = 12,
        max_vertices: int | None = None,
        placement_tries: int = 16,
        world: str = worlds.LATEST,
    ):
        if world not in worlds.WORLDS:
            raise ValueError(f"world={world!r} is unknown; allowed: {', '.join(worlds.WORLDS)}")
        self._world = worlds.WORLDS[world]
        max_vertices = self._world.max_vertices if max_vertices is None else max_vertices
        for name, value, low in [
            ("num_beams", num_beams, 2),
            ("beam_groups", beam_groups, 1),
            ("max_obstacles", max_obstacles, 1),
            ("max_vertices", max_vertices, 3),
            ("placement_tries", placement_tries, 1),
        ]:
            if not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if num_beams % beam_groups:
            raise ValueError(
                f"num_beams ({num_beams}) must be a multiple of beam_groups ({beam_groups})"
            )
        self.num_beams = num_beams
        self.beam_groups = beam_groups
        self.max_obstacles = max_obstacles
        self.max_vertices = max_vertices
        self.placement_tries = placement_tries
        self.world = world

    def _config(self) -> tuple:
        return (self.num_beams, self.beam_groups, self.max_obstacles, self.max_vertices,
                self.placement_tries, self.world)

    def __repr__(self) -> str:
        return (f"NavEnv(world={self.world!r}, num_beams={self.num_beams}, beam_groups={self.beam_groups}, "
                f"max_obstacles={self.max_obstacles}, max_vertices={self.max_vertices})")

    # Equal sizes make equal environments, so an env can be a static `jit` argument and every
    # scenario (they differ only in EnvParams) reuses one compiled program.
    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other._config() == self._config()

    def __hash__(self) -> int:
        return hash(self._config())

    # ----------------------------------------------------------------- gymnax interface
    @property
    def name(self) -> str:
        """`jaxnav-<world>`, e.g. `jaxnav-v2`: the scenario is not part of it, as it is not of the env's
        hash, since one env (one compiled program) serves all five scenarios through `EnvParams`."""
        return f"jaxnav-{self.world}"

    @property
    def default_params(self) -> EnvParams:
        """The `training` scenario of this env's world."""
        w = self._world
        return EnvParams(**w.params, **({"area_scale": w.area_scale["training"]} if w.area_scale else {}))

    @property
    def num_actions(self) -> int:
        return 2

    @property
    def obs_dim(self) -> int:
        return 3 + self.beam_groups

    def action_space(self, params: EnvParams | None = None) -> Box:
        """[-1, 1]²: v = (a₀ + 1)/2 · v̄ and ω = a₁ · ω̄. Actions outside are clipped."""
        return Box(-1.0, 1.0, (2,))

    def observation_space(self, params: EnvParams | None = None) -> Box:
        """[d/L, (cos ψ + 1)/2, (sin ψ + 1)/2, l¹/s̄, ..., l^B/s̄], all in [0, 1]."""
        return Box(0.0, 1.0, (self.obs_dim,))

    def state_space(self, params: EnvParams | None = None) -> Dict:
        """Where each `EnvState` field lives (gymnax's optional `state_space`): a `Dict` of boxes
        keyed by field. The UAV can end a step up to dt·v̄ past a wall (that step collides)."""
        p = self.default_params if params is None else params
        M, V, L = self.max_obstacles, self.max_vertices, p.map_size
        reach = p.dt * p.max_speed - p.uav_radius  # how far past the map edge a colliding step can end
        lo, hi = jnp.minimum(0.0, -reach), jnp.maximum(L, L + reach)
        return Dict({
            "pos": Box(lo, hi, (2,)),
            "yaw": Box(-jnp.pi, jnp.pi, ()),
            "goal": Box(p.spawn_margin, L - p.spawn_margin, (2,)),
            "centres": Box(0.0, L, (M, 2)),
            "shapes": Box(-L, L, (M, V, 2)),
            "num_vertices": Box(3, V, (M,), jnp.int32),
            "active": Box(0, 1, (M,), jnp.bool_),
            "dynamic": Box(0, 1, (M,), jnp.bool_),
            "velocity": Box(-p.dynamic_speed, p.dynamic_speed, (M, 2)),
            "time": Box(0, p.max_steps_in_episode, (), jnp.int32),
            "prev_pos": Box(lo, hi, (2,)),
        })

    def is_terminated(self, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        """Whether `state` ends its episode by itself: goal reached or collision (the step's tests,
        the swept one on `state.prev_pos -> state.pos` included) -> () bool. Equals the `info
        ["terminated"]` of the step that produced `state`; False for a reset state."""
        params = self.default_params if params is None else params
        collision = self._collides(state.prev_pos, state, params)
        goal = ~collision & (jnp.linalg.norm(state.pos - state.goal) <= params.goal_radius)
        return goal | collision

    def is_truncated(self, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        """The time limit reached without termination -> () bool (`info["truncated"]`)."""
        params = self.default_params if params is None else params
        return ~self.is_terminated(state, params) & (state.time >= params.max_steps_in_episode)

    def is_terminal(self, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        """gymnax's `is_terminal`: the episode is over (terminated or truncated), i.e. the `done`
        of the step that produced `state` -> () bool."""
        params = self.default_params if params is None else params
        return self.is_terminated(state, params) | (state.time >= params.max_steps_in_episode)

    def discount(self, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        """0 after a terminal transition (goal, collision), else 1, also at truncation
        (`info["discount"]`) -> () float32."""
        return 1.0 - self.is_terminated(state, params).astype(jnp.float32)

    def reset(self, key: jax.Array, params: EnvParams | None = None) -> tuple[jax.Array, EnvState]:
        """key -> obs (obs_dim,), state."""
        params = self.default_params if params is None else params
        return self.reset_env(key, params)

    def step(
        self,
        key: jax.Array,
        state: EnvState,
        action: jax.Array,
        params: EnvParams | None = None,
    ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, dict[str, Any]]:
        """One step with auto-reset. action (2,) -> obs (obs_dim,), state, reward (), done (), info.

        Under `jax.vmap` (nested too) only the environments that finished sample a new map
        (`jaxnav.env.autoreset.where_done`); the results are those of resetting every environment and
        selecting, as gymnax's own auto-reset does."""
        params = self.default_params if params is None else params
        key_step, key_reset = jax.random.split(key)
        obs_st, state_st, reward, done, info = self.step_env(key_step, state, action, params)
        obs, state = autoreset.where_done(self.reset_env, done, key_reset, obs_st, state_st, params)
        info["final_observation"] = obs_st  # gymnax 1.x's name for the pre-reset observation
        return obs, state, reward, done, info

    # ----------------------------------------------------------------- dynamics
    def step_env(self, key, state: EnvState, action, params: EnvParams
                 ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, dict[str, Any]]:
        """Step without reset; same signature as gymnax's `step_env`.

        An action outside [-1, 1] is clipped (the action space's bounds). A NaN one is refused when
        the action is concrete; inside jit or vmap it cannot be, and makes the state NaN."""
        action = jnp.asarray(action)
        if action.shape != (2,):
            raise ValueError(f"action must have shape (2,) (v, ω in [-1, 1]), got {action.shape}")
        if not isinstance(action, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(action))):
            raise ValueError(f"action must be finite (v, ω in [-1, 1]), got {action}")
        a = jnp.clip(action.astype(jnp.float32), -1.0, 1.0)
        v = 0.5 * (a[0] + 1.0) * params.max_speed
        w = a[1] * params.max_yaw_rate
        heading = jnp.stack([jnp.cos(state.yaw), jnp.sin(state.yaw)])
        pos = state.pos + params.dt * v * heading
        yaw = _wrap_angle(state.yaw + params.dt * w)

        key_walk, key_noise = jax.random.split(key)
        centres, velocity = self.move_obstacles(key_walk, state, params)
        new = state.replace(pos=pos, yaw=yaw, centres=centres, velocity=velocity, time=state.time + 1,
                            prev_pos=state.pos)

        collision = self._collides(state.pos, new, params)
        goal = ~collision & (jnp.linalg.norm(pos - state.goal) <= params.goal_radius)
        obs, nearest = self._observe(key_noise, new, params)
        shaping = (
            params.alpha * v
            - params.beta * jnp.abs(w)
            - params.lam * jnp.maximum(params.proximity_threshold - nearest, 0.0)
        )
        reward = jnp.where(goal, params.terminal_reward, jnp.where(collision, -params.terminal_reward, shaping))
        terminated = goal | collision
        truncated = ~terminated & (new.time >= params.max_steps_in_episode)
        done = terminated | truncated
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "goal": goal,
            "collision": collision,
            "discount": 1.0 - terminated.astype(jnp.float32),
        }
        return obs, new, reward.astype(jnp.float32), done, info

    def move_obstacles(self, key, state: EnvState, params: EnvParams) -> tuple[jax.Array, jax.Array]:
        """Random walk of the dynamic obstacles, velocity kept in the box, reflected at the map edge
        -> centres (M, 2), velocity (M, 2) after the step. Reads only the obstacles, never the UAV: the
        obstacles' future is a function of the step keys alone (`jaxnav.env.clairvoyant.forecast`)."""
        noise = params.dynamic_noise * jax.random.normal(threefry(key), state.velocity.shape)
        vel = jnp.clip(state.velocity + noise, -params.dynamic_speed, params.dynamic_speed)
        nxt = state.centres + params.dt * vel
        leaving = (nxt < 0.0) | (nxt > params.map_size)
        vel = jnp.where(leaving, -vel, vel)
        vel = jnp.where(state.dynamic[:, None], vel, 0.0)
        return state.centres + params.dt * vel, vel

    def contacts(self, prev_pos, state: EnvState, params: EnvParams, edges=None) -> tuple[jax.Array, jax.Array]:
        """What this step hit: obstacles (M,) bool, wall () bool.

        Obstacle slot j is hit when it is active and the UAV disk at `state.pos` touches it
        (boundary within `uav_radius`) or lies inside it, or when the step's motion segment
        `prev_pos -> state.pos` crosses one of its edges (a fast step must not tunnel through a
        thin spike). `wall` is the disk leaving the map. `_collides` (the step's collision) is
        `obstacles.any() | wall`. `edges` is `obstacle_segments(state, params)` when the caller
        already has it."""
        segs, mask = self.obstacle_segments(state, params) if edges is None else edges
        p, r = state.pos, params.uav_radius
        wall = jnp.any(p - r < 0.0) | jnp.any(p + r > params.map_size)
        verts = state.centres[:, None, :] + state.shapes
        dist, inside = jax.vmap(geometry.polygon_clearance, in_axes=(None, 0))(p[None], verts)
        touch = state.active & ((dist[:, 0] <= r) | inside[:, 0])
        # Obstacle edges are slot-major (M·V of them); the last four are the walls, handled above.
        crossed = mask[:-4] & geometry.segments_cross(prev_pos, p, segs[:-4])
        swept = jnp.any(crossed.reshape(state.centres.shape[0], -1), axis=1)
        return touch | swept, wall

    def _collides(self, prev_pos, state: EnvState, params: EnvParams) -> jax.Array:
        """Disk out of the map, disk touching an obstacle, inside one, or the step's segment
        crossing an edge: any of `contacts`."""
        obstacles, wall = self.contacts(prev_pos, state, params)
        return jnp.any(obstacles) | wall

    # ----------------------------------------------------------------- sensing
    def beam_angles(self, state: EnvState, params: EnvParams) -> jax.Array:
        """(N,) absolute beam angles, uniform over [θ - φ, θ + φ], both ends included."""
        frac = jnp.linspace(-1.0, 1.0, self.num_beams)
        return state.yaw + params.fov_half_angle * frac

    def obstacle_segments(self, state: EnvState, params: EnvParams) -> tuple[jax.Array, jax.Array]:
        """Every edge the sensor sees -> segments (E, 2, 2), mask (E,), E = M·V + 4; the last
        four are the map walls."""
        verts = state.centres[:, None, :] + state.shapes
        segs, mask = jax.vmap(geometry.polygon_edges)(verts, state.num_vertices)
        segs = segs.reshape(-1, 2, 2)
        mask = (mask & state.active[:, None]).reshape(-1)
        L = params.map_size
        corners = jnp.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) * L
        wall_segs = jnp.stack([corners, jnp.roll(corners, -1, axis=0)], axis=1)
        segs = jnp.concatenate([segs, wall_segs], axis=0)
        mask = jnp.concatenate([mask, jnp.ones(4, bool)])
        return segs, mask

    def beam_frame(self, state: EnvState, params: EnvParams, edges=None) -> tuple[jax.Array, jax.Array, jax.Array]:
        """The sensor's view in the UAV's frame (origin at the UAV, x along its heading) ->
        segments (E, 2, 2), mask (E,), beam angles relative to the heading (N,). `edges` is
        `obstacle_segments(state, params)` when the caller already has it. The scan casts the
        same edges as rings (`sensor_rings`)."""
        segs, mask = self.obstacle_segments(state, params) if edges is None else edges
        return self._to_frame(segs, state), mask, self._rel_angles(params)

    def sensor_rings(self, state: EnvState, params: EnvParams) -> tuple[jax.Array, jax.Array, jax.Array]:
        """What the rangefinder sees as closed rings in the UAV's frame -> rings (1 + M, max(V, 4), 2),
        num_vertices (1 + M,) (0 for an absent obstacle), rings to visit (): the map walls first
        (4 corners, padded), then the obstacle slots; the count stops after the last active slot."""
        L, W = params.map_size, max(self.max_vertices, 4)  # ring width: padding repeats vertex 0
        pad = lambda ring: jnp.concatenate(
            [ring, jnp.broadcast_to(ring[..., :1, :], ring.shape[:-2] + (W - ring.shape[-2], 2))], -2)
        walls = pad(jnp.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) * L)
        rings = jnp.concatenate([walls[None], pad(state.centres[:, None, :] + state.shapes)])
        num_vertices = jnp.concatenate([jnp.array([4], jnp.int32), jnp.where(state.active, state.num_vertices, 0)])
        slot = jnp.arange(1, self.max_obstacles + 1)
        return self._to_frame(rings, state), num_vertices, 1 + jnp.max(jnp.where(state.active, slot, 0))

    def _to_frame(self, points, state: EnvState):
        """World points (..., 2) -> the UAV's frame. In this frame the beams' relative angles do
        not depend on the state, so their sines and cosines are computed once per batch instead
        of 2N times per environment."""
        c, s = jnp.cos(state.yaw), jnp.sin(state.yaw)
        rel = points - state.pos
        return jnp.stack([c * rel[..., 0] + s * rel[..., 1], c * rel[..., 1] - s * rel[..., 0]], axis=-1)

    def _rel_angles(self, params: EnvParams) -> jax.Array:
        return params.fov_half_angle * jnp.linspace(-1.0, 1.0, self.num_beams)

    def scan(self, key, state: EnvState, params: EnvParams) -> jax.Array:
        """The rangefinder's N noisy beam readings (eq. 3), clipped to [0, s̄] -> (N,)."""
        rings, num_vertices, count = self.sensor_rings(state, params)
        dist = geometry.cast_rays_rings(jnp.zeros(2), self._rel_angles(params), rings, num_vertices,
                                        params.max_range, count)
        hit = dist < params.max_range
        noise = params.sensor_noise * jax.random.normal(threefry(key), dist.shape)
        return jnp.clip(dist + jnp.where(hit, noise, 0.0), 0.0, params.max_range)

    def _observe(self, key, state: EnvState, params: EnvParams):
        """-> observation (obs_dim,), nearest group reading in metres ()."""
        groups = self.scan(key, state, params).reshape(self.beam_groups, -1).min(axis=1)
        delta = state.goal - state.pos
        psi = jnp.arctan2(delta[1], delta[0]) - state.yaw
        head = jnp.stack([
            jnp.minimum(jnp.linalg.norm(delta) / params.map_size, 1.0),
            0.5 * (jnp.cos(psi) + 1.0),
            0.5 * (jnp.sin(psi) + 1.0),
        ])
        obs = jnp.concatenate([head, groups / params.max_range])
        return obs.astype(jnp.float32), groups.min()

    def get_obs(self, key, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        params = self.default_params if params is None else params
        return self._observe(key, state, params)[0]

    # ----------------------------------------------------------------- map sampling
    def reset_env(self, key, params: EnvParams) -> tuple[jax.Array, EnvState]:
        """A fresh map, start and goal (SPEC §2). -> obs (obs_dim,), state.
        `reset_to_level(sample_level(key, params), params)`."""
        return self.reset_to_level(self.sample_level(key, params), params)

    def sample_level(self, key, params: EnvParams | None = None) -> Level:
        """What a reset draws from `key` -> `jaxnav.env.levels.Level`: start and goal, heading,
        obstacles (this env's world), and the key of the reset observation's noise. The key is
        split in four, in that order: start/goal, heading, obstacles, noise."""
        params = self.default_params if params is None else params
        k_sg, k_yaw, k_obs, k_noise = jax.random.split(key, 4)
        start, goal = self._sample_start_goal(k_sg, params)
        yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
        obstacles = self._world.obstacles(k_obs, start, goal, params, self.max_obstacles,
                                          self.max_vertices, self.placement_tries)
        # A world may choose start and goal (v2: joined inside the free region).
        start, goal = obstacles.pop("start", start), obstacles.pop("goal", goal)
        return Level(start=start, goal=goal, yaw=yaw, noise_key=k_noise, **obstacles)

    def reset_to_level(self, level: Level, params: EnvParams | None = None) -> tuple[jax.Array, EnvState]:
        """Start an episode from `level` -> obs (obs_dim,), state. The observation's noise comes
        from `level.noise_key`, so `reset_env(key)` equals `reset_to_level(sample_level(key))`."""
        params = self.default_params if params is None else params
        state = EnvState(pos=level.start, yaw=level.yaw, goal=level.goal, centres=level.centres,
                         shapes=level.shapes, num_vertices=level.num_vertices, active=level.active,
                         dynamic=level.dynamic, velocity=level.velocity, time=jnp.int32(0),
                         prev_pos=level.start)
        return self._observe(level.noise_key, state, params)[0], state

    def _sample_start_goal(self, key, params: EnvParams):
        """Start and goal uniform in the spawn square, at least `min_start_goal_dist` apart
        (rejection over `placement_tries` candidate pairs; the corner farthest from the start if
        every candidate fails, which needs a distance ≤ the square's half-diagonal)."""
        lo, hi = params.spawn_margin, params.map_size - params.spawn_margin
        # jax.random's own hash here, not _jaxutil.threefry: the draw is tiny, and with the
        # unrolled hash feeding the start that every later test reads, XLA took minutes instead
        # of seconds to compile one environment's reset (cause inside XLA not found).
        pts = jax.random.uniform(key, (self.placement_tries, 2, 2), minval=lo, maxval=hi)
        ok = jnp.linalg.norm(pts[:, 0] - pts[:, 1], axis=-1) >= params.min_start_goal_dist
        pick = pts[jnp.argmax(ok)]
        start = pick[0]
        corner = jnp.where(start < 0.5 * params.map_size, hi, lo)
        goal = jnp.where(jnp.any(ok), pick[1], corner)
        return start, goal

    # ----------------------------------------------------------------- validation
    def check_params(self, params: EnvParams) -> EnvParams:
        """Raise ValueError naming the first invalid setting and its allowed range.

        Call it on concrete params (`make` does); inside jit the values are traced and unchecked."""
        p = params

        def need(ok, msg):
            if not ok:
                raise ValueError(msg)

        def positive(name):
            value = getattr(p, name)
            need(0 < value < math.inf, f"{name} must be > 0 and finite, got {value}")

        for name in ["map_size", "dt", "max_speed", "max_yaw_rate", "uav_radius", "goal_radius", "max_range"]:
            positive(name)
        for name in ["terminal_reward", "alpha", "beta", "lam"]:  # any sign is a reward; NaN is not
            need(math.isfinite(getattr(p, name)), f"{name} must be finite, got {getattr(p, name)}")
        need(0 <= p.proximity_threshold < math.inf,
             f"proximity_threshold must be >= 0 and finite, got {p.proximity_threshold}")
        need(isinstance(p.max_steps_in_episode, int) and p.max_steps_in_episode >= 1,
             f"max_steps_in_episode must be an integer >= 1, got {p.max_steps_in_episode}")
        for name in ["num_static", "num_dynamic"]:
            value = getattr(p, name)
            need(isinstance(value, int) and value >= 0, f"{name} must be an integer >= 0, got {value}")
        total = p.num_static + p.num_dynamic
        need(total <= self.max_obstacles,
             f"num_static + num_dynamic must be <= max_obstacles ({self.max_obstacles}), got {total}")
        need(0.0 < p.density < 1.0, f"density must be in (0, 1), got {p.density}")
        need(p.area_std >= 0, f"area_std must be >= 0, got {p.area_std}")
        need(0 < p.area_min <= 1.0 <= p.area_max, f"need 0 < area_min <= 1 <= area_max, got {p.area_min}, {p.area_max}")
        # Below the UAV's radius an episode could begin in collision, with an obstacle or a wall.
        need(p.uav_radius <= p.clearance < math.inf,
             f"clearance must be >= uav_radius ({p.uav_radius}) and finite, got {p.clearance}")
        need(
            isinstance(p.min_vertices, int) and isinstance(p.max_vertices, int)
            and 3 <= p.min_vertices <= p.max_vertices <= self.max_vertices,
            f"need 3 <= min_vertices <= max_vertices <= {self.max_vertices} (NavEnv.max_vertices), "
            f"got {p.min_vertices}, {p.max_vertices}",
        )
        # An obstacle is simple only if every angular gap between its vertices is below π; the
        # largest gap is at most (1 + irr) / ((1 + irr) + (n - 1)(1 - irr)) of the turn.
        irregularity_max = 1.0 - 2.0 / p.min_vertices  # min_vertices is checked above
        need(0.0 <= p.irregularity <= irregularity_max,
             f"irregularity must be in [0, 1 - 2/min_vertices] = [0, {irregularity_max:.3f}] (a larger one can leave "
             f"a gap over π between vertices, a self-intersecting obstacle), got {p.irregularity}")
        need(p.spikiness >= 0.0, f"spikiness must be >= 0, got {p.spikiness}")
        need(0.0 < p.radius_min <= 1.0 <= p.radius_max,
             f"need 0 < radius_min <= 1 <= radius_max, got {p.radius_min}, {p.radius_max}")
        need(p.area_scale > 0.0, f"area_scale must be > 0, got {p.area_scale}")
        need(p.dynamic_speed >= 0 and p.dynamic_noise >= 0, "dynamic_speed and dynamic_noise must be >= 0")
        need(0.0 < p.fov_half_angle <= math.pi, f"fov_half_angle must be in (0, π], got {p.fov_half_angle}")
        need(p.sensor_noise >= 0.0, f"sensor_noise must be >= 0 (0 turns it off), got {p.sensor_noise}")
        need(p.uav_radius <= p.spawn_margin < p.map_size / 2,
             f"spawn_margin must be in [uav_radius, map_size/2) = [{p.uav_radius}, {p.map_size / 2}) "
             f"(nearer a wall, the UAV would start in collision), got {p.spawn_margin}")
        half_diag = (p.map_size - 2 * p.spawn_margin) / math.sqrt(2)
        need(
            0 <= p.min_start_goal_dist <= half_diag,
            f"min_start_goal_dist must be in [0, {half_diag:.3f}] (half the spawn square's diagonal), "
            f"got {p.min_start_goal_dist}",
        )
        return params


def _wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap to (-π, π]."""
    return jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)
