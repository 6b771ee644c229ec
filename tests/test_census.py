"""Census of episode ends: contacts, visibility, the sensor's sector, the recorder against
`rollouts` (window policies and the two references' actors), and the classes on hand-built maps
where the answer is known (who closed the gap with a moving obstacle)."""
import itertools
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_env import ENV, empty_state

import jaxnav
from jaxnav.env import level_plans
from jaxnav.rl import agents, census, policies, rollouts
from jaxnav.rl.census import Record

M = ENV.max_obstacles


def square(cx, cy, h):
    return [[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]]


def box(x0, x1, y0, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


# ---------------------------------------------------------------- NavEnv.contacts


def test_contacts_name_the_slot_that_was_hit():
    params = jaxnav.make("training", num_static=0, uav_radius=0.2)[1]
    spike = [[5.0, 3.0], [5.01, 3.0], [5.005, 7.0]]  # 1 cm wide, across y = 5
    obstacles = [box(7.0, 8.0, 4.0, 6.0), box(2.0, 3.0, 0.3, 1.3), spike, box(8.5, 9.5, 8.5, 9.5)]
    base = empty_state(params, [1.0, 1.0], 0.0, [9.0, 1.0], obstacles)
    base = base.replace(active=base.active.at[3].set(False))  # slot 3 exists in the arrays only
    contacts = jax.jit(lambda prev, pos: ENV.contacts(prev, base.replace(pos=pos), params))
    collides = jax.jit(lambda prev, pos: ENV._collides(prev, base.replace(pos=pos), params))
    cases = [  # prev, pos -> slots hit, wall
        ([6.6, 5.0], [6.85, 5.0], [0], False),  # disk 0.15 from slot 0's face
        ([2.4, 2.9], [2.5, 0.8], [1], False),  # inside slot 1
        ([4.95, 5.0], [5.1, 5.0], [2], False),  # the step crosses the spike; the disk misses it at both ends
        ([4.0, 5.0], [4.15, 5.0], [], False),  # nothing near
        ([9.0, 9.0], [9.0, 9.0], [], False),  # on the inactive slot 3
        ([9.6, 5.0], [9.85, 5.0], [], True),  # the disk leaves the map
        ([7.5, 1.0], [7.5, 3.9], [0], False),  # touches slot 0's bottom face from below
        ([1.5, 0.15], [2.5, 0.15], [1], True),  # slot 1 (0.15 m above) and the bottom wall at once
    ]
    for prev, pos, slots, wall in cases:
        obst, w = contacts(jnp.array(prev), jnp.array(pos))
        assert obst.shape == (M,) and w.shape == ()
        assert np.flatnonzero(np.asarray(obst)).tolist() == slots and bool(w) == wall, (prev, pos)
        assert bool(collides(jnp.array(prev), jnp.array(pos))) == (bool(slots) or wall)


# ---------------------------------------------------------------- visibility


def beam_owners_ref(env, state, params, angles):
    """float64, per beam: the slot of the nearest hit within range (-1 for none; slots 0..M-1, M
    for a wall) and the set of answers float32 could give (more than one when two slots lie within
    1e-4 m along the beam, a hit is within 1e-4 of an edge's end, or the hit is at max_range)."""
    segs, mask = jax.device_get(env.obstacle_segments(state, params))
    segs, mask = np.asarray(segs, np.float64), np.asarray(mask)
    owner = np.minimum(np.arange(len(segs)) // env.max_vertices, env.max_obstacles)
    o, R = np.asarray(state.pos, np.float64), float(params.max_range)
    a, e = segs[:, 0] - o, segs[:, 1] - segs[:, 0]
    first, options = [], []
    for ang in np.asarray(angles, np.float64):
        d = np.array([np.cos(ang), np.sin(ang)])
        den = d[0] * e[:, 1] - d[1] * e[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0]) / den
            s = (a[:, 0] * d[1] - a[:, 1] * d[0]) / den
        ok = mask & (np.abs(den) > 1e-12) & (t >= 0)
        hit = ok & (s >= 0) & (s <= 1)
        grazed = ok & (s > -1e-4) & (s < 1 + 1e-4)  # hit or nearly hit at an end
        t_hit = np.where(hit, t, np.inf)
        best = t_hit.min()
        first.append(int(owner[np.argmin(t_hit)]) if best < R else -1)
        opts = {first[-1]}
        opts |= set(owner[grazed & (t <= min(best, R) + 1e-4)].tolist())  # anything at least as near
        if abs(best - R) < 1e-3:
            opts |= {-1, int(owner[np.argmin(t_hit)])}
        options.append(opts)
    return np.array(first), options


def test_visible_slots_match_a_float64_reference_on_generated_maps():
    env, params = jaxnav.make("static3-v0")
    _, states = jax.jit(jax.vmap(env.reset_env, in_axes=(0, None)))(jax.random.split(jax.random.PRNGKey(4), 24), params)
    got = np.asarray(jax.jit(jax.vmap(lambda s: census.visible_slots(env, s, params)))(states))
    assert got.shape == (24, env.max_obstacles + 1)
    seen_obstacles = unsure = 0
    for i in range(24):
        st = jax.tree.map(lambda x: x[i], states)
        first, options = beam_owners_ref(env, st, params, np.asarray(env.beam_angles(st, params)))
        sure = {f for f, o in zip(first, options) if len(o) == 1 and f >= 0}
        maybe = set().union(*options) - {-1}
        vis = set(np.flatnonzero(got[i]).tolist())
        assert sure <= vis <= maybe, (i, sure, vis, maybe)
        seen_obstacles += len(vis - {M})
        unsure += len(maybe - sure)
    assert seen_obstacles > 48 and unsure < 10  # several obstacles per map, and the reference is rarely unsure
    assert not np.any(got[:, :M] & ~np.asarray(states.active))


def sector_ref(state, params, per_edge=500):
    """float64, per obstacle slot: (sure, maybe) that some point of its polygon lies in the sensor's
    sector, from points sampled along its edges every <= 8 mm (a polygon meets the sector iff its
    boundary does or it holds the UAV): sure, a sample inside the sector shrunk by 1 cm; maybe, one
    inside it grown by 1 cm."""
    st = jax.device_get(state)
    p, yaw = np.asarray(st.pos, np.float64), float(st.yaw)
    R, phi = float(params.max_range), float(params.fov_half_angle)
    sure, maybe = np.zeros(M, bool), np.zeros(M, bool)
    s = np.linspace(0.0, 1.0, per_edge)[:, None]
    for j in np.flatnonzero(st.active):
        ring = np.asarray(st.centres[j], np.float64) + np.asarray(st.shapes[j, :st.num_vertices[j]], np.float64)
        pts = np.concatenate([a + s * (b - a) for a, b in zip(ring, np.roll(ring, -1, axis=0))]) - p
        d = np.linalg.norm(pts, axis=1)
        bearing = np.abs((np.arctan2(pts[:, 1], pts[:, 0]) - yaw + np.pi) % (2 * np.pi) - np.pi)
        slack = 0.01 / np.maximum(d, 0.01)  # 1 cm across the bounding rays
        sure[j] = np.any((d <= R - 0.01) & (bearing <= phi - slack))
        maybe[j] = np.any((d <= R + 0.01) & (bearing <= phi + slack))
    return sure, maybe


def test_sector_slots_match_a_float64_reference_and_hold_every_visible_obstacle():
    env, _ = jaxnav.make("static3-v0")
    n = 0
    for fov, R in ((np.pi / 2, 3.0), (np.pi / 5, 5.0), (2.6, 2.0)):  # half-plane, narrow, wider than a half-plane
        params = jaxnav.make("static3-v0", fov_half_angle=fov, max_range=R)[1]
        _, states = jax.jit(jax.vmap(env.reset_env, in_axes=(0, None)))(jax.random.split(jax.random.PRNGKey(7), 16),
                                                                         params)
        both = jax.jit(jax.vmap(lambda s: (census.sector_slots(env, s, params), census.visible_slots(env, s, params))))
        got, vis = map(np.asarray, both(states))
        assert got.shape == (16, M) and got.dtype == bool
        inside = outside = 0
        for i in range(16):
            sure, maybe = sector_ref(jax.tree.map(lambda x: x[i], states), params)
            assert np.all(sure <= got[i]) and np.all(got[i] <= maybe), (fov, R, i, sure, got[i], maybe)
            n += int(np.sum(maybe != sure))
            inside += int(got[i].sum())
            outside += int(np.sum(np.asarray(states.active[i]) & ~got[i]))
        assert inside > 16 and outside > 16, (fov, R, inside, outside)  # both answers are common
        assert not np.any(vis[:, :M] & ~got)  # the first hit of a beam lies in the sector
    assert n < 6  # the reference is rarely unsure


# ---------------------------------------------------------------- recorder = rollouts


@pytest.mark.slow
def test_record_episodes_replays_rollouts_episode_for_episode():
    env, params = jaxnav.make("static3-v0", max_steps_in_episode=60)
    hp = agents.HParams(algorithm="tao_td3", max_episode_steps=60)
    pol = policies.policy_fn(hp, agents.init(jax.random.PRNGKey(3), hp).params)
    keys = rollouts.episode_keys(2, 16)
    eps = jax.device_get(jax.jit(lambda k: rollouts.rollouts(env, params, pol, k, hp.history))(keys))
    rec = jax.device_get(jax.jit(lambda k: census.record_episodes(env, params, pol, k, hp.history))(keys))
    streamed = jax.device_get(jax.jit(lambda k: census.stream_records(env, params, pol, k, 5, hp.history))(keys))
    assert_same_records(streamed, rec)
    np.testing.assert_array_equal(rec.length, eps.length)
    np.testing.assert_array_equal(rec.goal, eps.goal)
    np.testing.assert_array_equal(rec.collision, eps.collision)
    assert len(set(rec.length.tolist())) > 3 and rec.collision.any() and (~rec.collision & ~rec.goal).any()
    T = 60
    assert rec.pos.shape == (16, T + 1, 2) and rec.visible.shape == (16, T + 1, M + 1)
    for e in range(16):
        L = int(rec.length[e])
        steps = np.linalg.norm(np.diff(rec.pos[e, :L + 1], axis=0), axis=1)
        np.testing.assert_allclose(steps.sum(), eps.path_length[e], rtol=1e-4, atol=1e-4)
        assert not rec.visible[e, L + 1:].any() and np.all(rec.pos[e, L + 1:] == 0)
        assert rec.visible[e, :L + 1, M].any()  # walls are seen
        # The final step's contacts explain the collision, and only a collision has contacts.
        assert (rec.hit[e].any() or rec.hit_wall[e]) == rec.collision[e]
        assert not np.any(rec.visible[e, :L + 1, :M] & ~rec.sector[e, :L + 1])  # seen implies in the sector
    out = census.classify(rec)
    assert sum(out["counts"].values()) == 16
    assert out["counts"]["goal"] == int(rec.goal.sum())
    assert sum(out["counts"][c] for c in census.COLLISION_CLASSES) == int(rec.collision.sum())
    # Static maps: every obstacle collision is static and closed by the UAV alone.
    assert sum(out["split"].values()) == int(rec.collision.sum())
    hits = out["slot"] >= 0
    assert hits.any() and set(out["motion"][hits]) == {"static"} and set(out["mover"][hits]) == {"uav"}
    assert np.all(out["closed_obstacle"][hits] == 0.0) and np.all(out["closed_uav"][hits] > 0.0)


def assert_same_records(a, b):
    for field in Record._fields:
        x, y = np.asarray(getattr(a, field)), np.asarray(getattr(b, field))
        assert x.shape == y.shape, field
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5, err_msg=field)
        else:
            np.testing.assert_array_equal(x, y, err_msg=field)


def reference_episodes(name, episodes, steps, seed=0):
    env, params = jaxnav.make(name, max_steps_in_episode=steps)
    keys = rollouts.episode_keys(seed, episodes)
    plans = level_plans.reference_plans(params, rollouts.episode_levels(env, params, keys))
    return env, params, keys, jax.tree.map(jnp.asarray, plans)


@pytest.mark.slow
def test_record_episodes_replays_the_map_aware_reference_and_static_hits_are_the_uavs():
    env, params, keys, plans = reference_episodes("dynamic-v2", 24, 150, seed=3)
    ref = rollouts.evaluate_reference(env, params, keys, slots=8, plans=plans)
    rec = jax.device_get(jax.jit(lambda k, pl: census.record_episodes(
        env, params, rollouts.reference_actor(params, pl), k))(keys, plans))
    for k in ("goal", "collision", "length"):
        np.testing.assert_array_equal(getattr(rec, k), ref[k], err_msg=k)
    streamed = jax.device_get(jax.jit(lambda k, pl: census.stream_records(
        env, params, rollouts.reference_actor(params, pl), k, 5))(keys, plans))
    assert_same_records(streamed, rec)
    T = 150
    steps = np.linalg.norm(np.diff(rec.pos, axis=1), axis=-1) * (np.arange(T) < rec.length[:, None])
    np.testing.assert_allclose(steps.sum(1), ref["path_length"], rtol=1e-4, atol=1e-4)
    out = census.classify(rec)
    hits = out["slot"] >= 0
    flags = rec.dynamic[hits, out["slot"][hits]]
    np.testing.assert_array_equal(out["motion"][hits], np.where(flags, "moving", "static"))
    static = hits & (out["motion"] == "static")
    assert np.all(out["mover"][static] == "uav") and np.all(out["closed_obstacle"][static] == 0.0)
    # The reference flies blind to the moving obstacles: some of them run into it.
    assert np.sum(out["motion"] == "moving") >= 2, out["motion"]


@pytest.mark.slow
def test_record_episodes_replays_the_clairvoyant_reference():
    env, params, keys, plans = reference_episodes("dynamic-v2", 6, 40, seed=1)
    clair = rollouts.evaluate_clairvoyant(env, params, keys, slots=3, plans=plans)
    rec = jax.device_get(jax.jit(lambda k, pl: census.stream_records(  # as scripts/census.py records it
        env, params, rollouts.clairvoyant_actor(env, params, pl, k), k, 4))(keys, plans))
    for k in ("goal", "collision", "length"):
        np.testing.assert_array_equal(getattr(rec, k), clair[k], err_msg=k)
    assert len(set(rec.length.tolist())) > 1


# ---------------------------------------------------------------- scripted episodes on hand-built maps


def ahead(window, key):
    return jnp.array([1.0, 0.0])  # 0.15 m per step along +x


def hover(window, key):
    return jnp.array([-1.0, 0.0])  # v = 0, ω = 0


def seeker(window, key):
    """Turn left on the spot until the goal is within 0.15 rad of the heading, then fly at it."""
    o = window[-1]
    psi = jnp.arctan2(2.0 * o[2] - 1.0, 2.0 * o[1] - 1.0)
    return jnp.where(jnp.abs(psi) > 0.15, jnp.array([-1.0, 1.0]), jnp.stack([1.0, jnp.clip(psi / 0.3, -1.0, 1.0)]))


def circle(window, key):
    return jnp.array([1.0, 1.0])  # full speed, full turn


def creep(window, key):
    return jnp.array([-0.9, 0.0])  # 7.5 mm per step


SCRIPTS = (ahead, hover, seeker, circle, creep)
EPISODES, STEPS = 3, 120  # the most episodes and steps a scripted test flies


@jax.jit
def _play(script, st, params):
    """Every scripted episode of this module by one compiled program: the script is an index
    (traced), the episodes padded to EPISODES, the record STEPS long (params end the episode)."""
    def one(script, s):
        obs0 = ENV.get_obs(jax.random.PRNGKey(1), s, params)
        policy = lambda window, key: jax.lax.switch(script, SCRIPTS, window, key)
        return census.record_from(ENV, params, policy, jax.random.PRNGKey(0), obs0, s, 20, STEPS)
    return jax.vmap(one)(script, st)


def play(policy, states, params):
    """Record one episode per hand-built state with a scripted policy (one of SCRIPTS)."""
    n = len(states)
    assert n <= EPISODES and int(params.max_steps_in_episode) <= STEPS
    st = jax.tree.map(lambda *x: jnp.stack(x), *(list(states) + [states[-1]] * (EPISODES - n)))
    rec = jax.device_get(_play(jnp.full(EPISODES, SCRIPTS.index(policy)), st, params))
    assert _play._cache_size() == 1  # every scripted test shares the one program
    return jax.tree.map(lambda x: x[:n], rec)


def pattern(rec, e, slot=0):
    return "".join(str(int(v)) for v in rec.visible[e, :rec.length[e], slot])


def test_driving_straight_into_a_visible_box_an_unseen_needle_and_a_wall():
    params = jaxnav.make("training", num_static=0, max_steps_in_episode=80)[1]
    # A needle pointing straight at the UAV lies between the two central beams (±0.5°, no beam at 0°).
    needle = [[4.0, 5.0], [7.0, 4.999], [7.0, 5.001]]
    rec = play(ahead, [empty_state(params, [1.05, 5.0], 0.0, [1.5, 8.5], [box(7.0, 8.0, 4.0, 6.0)]),
                       empty_state(params, [1.05, 5.0], 0.0, [1.5, 8.5], [needle]),
                       empty_state(params, [5.05, 5.0], 0.0, [1.5, 1.5])], params)
    np.testing.assert_array_equal(rec.length, [39, 19, 32])  # as in test_env: box at 39, wall at 32; tip at x = 3.9
    assert rec.collision.all() and not rec.goal.any()
    np.testing.assert_array_equal(rec.hit[:, 0], [True, True, False])
    np.testing.assert_array_equal(rec.hit_wall, [False, False, True])
    assert pattern(rec, 0) == "1" * 39 and pattern(rec, 1) == "0" * 19
    out = census.classify(rec)
    assert out["labels"].tolist() == ["continuous", "never", "wall"]
    np.testing.assert_array_equal(out["slot"], [0, 0, -1])
    assert out["counts"]["continuous"] == out["counts"]["never"] == out["counts"]["wall"] == 1
    # Static boxes flown into: the UAV closed the gap (0.15 m, its step), inside the sector; the
    # needle between two beams is inside the sector all along though never seen.
    assert out["motion"].tolist() == ["static", "static", "wall"] and out["mover"].tolist() == ["uav", "uav", "wall"]
    assert out["sector"].tolist() == ["inside", "inside", "wall"]
    assert rec.sector[1, :20, 0].all()
    np.testing.assert_allclose(out["closed_uav"][:2], 0.15, atol=1e-5)
    assert np.all(out["closed_obstacle"][:2] == 0.0) and np.isnan(out["closed_uav"][2])
    assert out["split"]["static/uav/inside"] == 2 and out["split"]["wall"] == 1 and sum(out["split"].values()) == 3


def test_turning_into_a_box_seen_late_and_one_seen_lost_and_seen_again():
    params = jaxnav.make("training", num_static=0, max_steps_in_episode=80)[1]
    rec = play(seeker, [
        # Facing away (yaw 2.75) from a box 0.75 m ahead of +x; turning left at 0.3 rad per step brings
        # it into view at the 5th turn, faces the goal behind it at the 12th, and hits it 4 steps on.
        empty_state(params, [1.05, 5.0], 2.75, [8.0, 5.0], [box(1.8, 2.8, 4.5, 5.5)]),
        # A box to the front-right (-22°..-68°); the goal behind it. Turning left the long way round
        # (300°) loses it after 4 turns and finds it again after 12 before flying into it.
        empty_state(params, [5.0, 5.0], 0.0, [7.12, 2.88], [box(5.35, 5.85, 4.15, 4.65)]),
    ], params)
    assert rec.collision.all() and rec.hit[:, 0].all() and not rec.hit_wall.any()
    assert pattern(rec, 0) == "0" * 5 + "1" * 11  # collision at step 16
    assert pattern(rec, 1) == "1" * 4 + "0" * 8 + "1" * 8  # collision at step 20
    assert census.classify(rec)["labels"].tolist() == ["late", "wraparound"]


def test_a_moving_obstacle_that_passes_out_of_view_and_rams_from_behind_is_lost():
    params = jaxnav.make("training", num_static=0, max_steps_in_episode=80, dynamic_noise=0.0, dynamic_speed=0.5)[1]
    # A 10 cm box flies left-down past the UAV's left (1 m clear), bounces off the wall x = 0 and
    # comes back into the UAV from behind. A hovering UAV with nothing around times out.
    ram = empty_state(params, [0.8, 5.0], 0.0, [8.0, 8.0], [square(1.6, 6.6, 0.05)])
    ram = ram.replace(dynamic=ram.active, velocity=jnp.zeros((M, 2)).at[0].set(jnp.array([-0.4, -0.3])))
    still = empty_state(params, [5.0, 5.0], 0.0, [8.0, 8.0])
    rec = play(hover, [ram, still], params)
    np.testing.assert_array_equal(rec.length, [18, 80])
    assert rec.collision[0] and rec.hit[0, 0] and not rec.collision[1] and not rec.goal.any()
    assert pattern(rec, 0) == "1" * 8 + "0" * 10
    out = census.classify(rec)
    assert out["labels"].tolist() == ["lost", "not_looping"]
    # Standing still revisits on every step from step 20 on: one run, so not looping under either rule.
    assert out["returns"][1] == 1 and out["union_runs"][1] == 1


def moving_box(params, pos, yaw, centre, half, velocity):
    st = empty_state(params, pos, yaw, [8.0, 8.0], [square(*centre, half)])
    return st.replace(dynamic=st.active, velocity=jnp.zeros((M, 2)).at[0].set(jnp.asarray(velocity, jnp.float32)))


def test_who_closed_the_gap_with_a_moving_box_and_whether_it_lay_in_the_sector():
    params = jaxnav.make("training", num_static=0, max_steps_in_episode=40, dynamic_noise=0.0)[1]
    # A UAV holding still at (3, 5) facing +x, a 0.4 m box coming at it at 0.2 m/s (0.06 m per step):
    # from behind (all of it at x < 2.6: outside the sector), and from ahead (inside).
    still = [moving_box(params, [3.0, 5.0], 0.0, (2.2, 5.0), 0.2, [0.2, 0.0]),
             moving_box(params, [3.0, 5.0], 0.0, (3.8, 5.0), 0.2, [-0.2, 0.0])]
    rec = play(hover, still, params)
    np.testing.assert_array_equal(rec.length, [7, 7])  # gap 0.4 m, closed 0.06 m per step
    assert rec.collision.all() and rec.hit[:, 0].all() and rec.dynamic[:, 0].all()
    assert not rec.sector[0, :8, 0].any() and rec.sector[1, :8, 0].all()
    out = census.classify(rec)
    assert out["motion"].tolist() == ["moving"] * 2 and out["mover"].tolist() == ["obstacle"] * 2
    assert out["sector"].tolist() == ["outside", "inside"]
    assert out["labels"].tolist() == ["never", "continuous"]
    np.testing.assert_array_equal(out["closed_uav"], [0.0, 0.0])
    np.testing.assert_allclose(out["closed_obstacle"], 0.06, atol=1e-5)
    np.testing.assert_allclose(out["clear_before"], 0.24, atol=1e-5)
    assert out["split"]["moving/obstacle/outside"] == out["split"]["moving/obstacle/inside"] == 1
    # Flying at 0.15 m per step into a box that drifts across the UAV's path at 0.05 m/s: the UAV's
    # motion closed the gap (0.15 m), the box's barely (its side slides along the UAV, 1.5 cm a step).
    drift = play(ahead, [moving_box(params, [1.05, 5.0], 0.0, (3.0, 4.9), 0.3, [0.0, 0.05])], params)
    assert drift.collision[0] and drift.hit[0, 0]
    d = census.classify(drift)
    assert (d["motion"][0], d["mover"][0], d["sector"][0]) == ("moving", "uav", "inside")
    np.testing.assert_allclose(d["closed_uav"][0], 0.15, atol=1e-5)
    assert abs(d["closed_obstacle"][0]) < 0.02


@pytest.mark.slow
def test_circling_until_timeout_is_looping_and_a_slow_straight_run_is_not():
    params = jaxnav.make("training", num_static=0, max_steps_in_episode=120)[1]
    # Full speed and full turn: a circle of radius 0.5 m every 21 steps, back at the start 5 times.
    circled = play(circle, [empty_state(params, [5.0, 5.0], 0.0, [9.0, 9.0])], params)
    # 7.5 mm per step: within 0.5 m of where it was 20 steps ago (a revisit), but one run per place.
    slow = play(creep, [empty_state(params, [2.0, 5.0], 0.0, [2.0, 8.0])], params)
    for rec in (circled, slow):
        assert int(rec.length[0]) == 120 and not rec.collision[0] and not rec.goal[0]
    c, s = census.classify(circled), census.classify(slow)
    assert c["labels"].tolist() == ["looping"] and c["returns"][0] == 5
    assert s["labels"].tolist() == ["not_looping"] and s["returns"][0] == 1
    # The union of revisit steps of an orbit is one unbroken run from its second lap on.
    assert c["union_runs"][0] == 1 and census.classify(circled, loop_rule="union")["labels"][0] == "not_looping"
    assert census.classify(circled, count=6)["labels"][0] == "not_looping"
    assert census.classify(slow, radius=0.1)["returns"][0] == 0  # 20 steps = 0.15 m > 0.1 m: no revisits


# ---------------------------------------------------------------- the rules themselves (NumPy only)


def test_visibility_classes_are_exhaustive_and_exclusive():
    rules = {  # the docstring's definitions, as patterns over the window ("1" = visible)
        "continuous": r"1+", "never": r"0+", "lost": r"[01]*1[01]*0",
        "late": r"0+1+", "wraparound": r"[01]*10+[01]*1",
    }
    n = 0
    for length in range(1, 11):
        for bits in itertools.product("01", repeat=length):
            s = "".join(bits)
            matching = [c for c, rx in rules.items() if re.fullmatch(rx, s)]
            assert len(matching) == 1, (s, matching)
            assert census.visibility_class(np.array(bits) == "1") == matching[0], s
            n += 1
    assert n == 2046


def test_loop_stats_on_drawn_trajectories():
    t = np.arange(301)
    circle = np.stack([5 + 0.5 * np.sin(0.3 * t), 5.5 - 0.5 * np.cos(0.3 * t)], 1)
    assert census.loop_stats(circle)["returns"] == 14 and census.loop_stats(circle)["union_runs"] == 1
    straight = np.stack([1 + 0.03 * t, np.full(301, 5.0)], 1)  # 20 steps = 0.6 m: never within 0.5 m
    assert census.loop_stats(straight) == {"returns": 0, "union_runs": 0, "revisits": 0}
    # Back and forth along a 2 m segment (a dead end), period 60: every point comes back many times.
    shuttle = np.stack([5 + np.abs(((t / 30.0) % 2) - 1) * 2, np.full(301, 5.0)], 1)
    assert census.loop_stats(shuttle)["returns"] >= 3
    # Three legs that each cross an earlier one once: three union runs, but no place comes back twice.
    zig = np.concatenate([np.stack([np.full(30, x), np.linspace(1, 9, 30) if k % 2 == 0 else np.linspace(9, 1, 30)], 1)
                          for k, x in enumerate([1.0, 3.0, 5.0])])  # three vertical legs
    zig = np.concatenate([np.stack([np.linspace(0.5, 6, 30), np.full(30, 5.0)], 1), zig])  # first a horizontal leg
    stats = census.loop_stats(zig)
    assert stats["union_runs"] == 3 and stats["returns"] == 1


def test_classify_picks_the_first_slot_prefers_obstacles_to_walls_and_reads_only_the_window():
    E, T = 4, 60
    vis = np.zeros((E, T + 1, M + 1), bool)
    hit = np.zeros((E, M), bool)
    # 0: slots 2 and 5 in contact; slot 2 seen at 0..5 and 30..39, collision at 40: outside the
    #    20-observation window it was never lost (late); with the whole episode in view, a wrap-around.
    vis[0, 0:6, 2] = vis[0, 30:40, 2] = True
    vis[0, :40, 5] = True
    hit[0, [2, 5]] = True
    # 1: slot 0 and the wall together: the obstacle's class (never seen: never).
    hit[1, 0] = True
    # 2: a collision at step 3 (a short window): seen at 0 and 2 only -> wraparound.
    vis[2, [0, 2], 7] = True
    hit[2, 7] = True
    # Who closed the gap: slot 2 of episode 0 moves and closed 0.05 m against the UAV's 0.02 m; slot 0
    # of episode 1 a tie (0.03 m each: the UAV's); slot 7 of episode 2 static. Sector on the step
    # before the collision only (row L - 1): episode 0's slot 2, not episode 2's slot 7 (row 2).
    sector = np.zeros((E, T + 1, M), bool)
    sector[0, 39, 2] = sector[2, :2, 7] = sector[2, 3, 7] = True
    dynamic = np.zeros((E, M), bool)
    dynamic[:2, :3] = True
    before, uav, obstacle = (np.full((E, M), 0.3) for _ in range(3))
    uav[0, 2], obstacle[0, 2] = 0.28, 0.25
    uav[1, 0] = obstacle[1, 0] = 0.27
    uav[2, 7] = 0.15
    rec = Record(pos=np.zeros((E, T + 1, 2)), visible=vis, sector=sector, hit=hit,
                 hit_wall=np.array([False, True, False, False]), goal=np.array([False, False, False, True]),
                 collision=np.array([True, True, True, False]), length=np.array([40, 10, 3, 12]), dynamic=dynamic,
                 clear_before=before, clear_uav=uav, clear_obstacle=obstacle)
    out = census.classify(rec)
    assert out["labels"].tolist() == ["late", "never", "wraparound", "goal"]
    np.testing.assert_array_equal(out["slot"], [2, 0, 7, -1])
    assert out["motion"].tolist() == ["moving", "moving", "static", ""]
    assert out["mover"].tolist() == ["obstacle", "uav", "uav", ""]
    assert out["sector"].tolist() == ["inside", "outside", "outside", ""]
    np.testing.assert_allclose(out["closed_uav"][:3], [0.02, 0.03, 0.15])
    np.testing.assert_allclose(out["closed_obstacle"][:3], [0.05, 0.03, 0.0])
    assert np.isnan(out["closed_uav"][3]) and np.isnan(out["clear_before"][3])
    assert out["split"] == {**{c: 0 for c in census.SPLIT_CLASSES}, "moving/obstacle/inside": 1,
                            "moving/uav/outside": 1, "static/uav/outside": 1}
    assert census.classify(rec, history=40)["labels"][0] == "wraparound"
    assert census.classify(rec, history=1)["labels"][0] == "continuous"
    bad = rec._replace(hit=np.zeros((E, M), bool), hit_wall=np.zeros(E, bool))
    with pytest.raises(ValueError, match="collided with nothing"):
        census.classify(bad)
    with pytest.raises(ValueError, match="loop_rule"):
        census.classify(rec, loop_rule="spiral")


@pytest.mark.slow
def test_census_cli_end_to_end_and_bad_input(tmp_path, capsys):
    import json
    import shutil

    import in_process

    cli = in_process.load("scripts/census.py")
    hp = agents.HParams(algorithm="td3")
    stacked = jax.vmap(lambda k: policies.policy_params(agents.init(k, hp).params, hp))(
        jax.random.split(jax.random.PRNGKey(0), 2))
    policies.save_policies(str(tmp_path / "pol" / "td3"), stacked, {}, "td3")
    out = tmp_path / "census.json"
    pol = str(tmp_path / "pol")
    assert cli.main(["--policies", pol, "--env", "static1", "--episodes", "5", "--batch", "2", "--policy-seed", "1",
                     "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    res = report["results"]["static1-v0"]["td3"]  # a policy without a world is v0's
    assert sum(res["counts"].values()) == 5 and len(res["labels"]) == len(res["path_length"]) == 5
    assert "| static1-v0 | td3 |" in capsys.readouterr().out
    # The same episodes as evaluate on that seed.
    env, params = jaxnav.make("static1-v0")
    per = rollouts.evaluate(env, params, hp, jax.tree.map(lambda x: x[1:], stacked), rollouts.episode_keys(0, 5))
    assert res["length"] == per["length"][0].tolist()
    assert [lab == "goal" for lab in res["labels"]] == per["goal"][0].tolist()
    # The map-aware reference alongside (no policies at all), on the same episodes as evaluate_reference's.
    table = tmp_path / "census.md"
    assert cli.main(["--algos", "--references", "reference", "--env", "static1-v0", "--episodes", "5", "--batch", "2",
                     "--out", str(out), "--table", str(table)]) == 0
    ref = json.loads(out.read_text())["results"]["static1-v0"]["reference"]
    assert ref["length"] == rollouts.evaluate_reference(env, params, rollouts.episode_keys(0, 5))["length"].tolist()
    assert sum(ref["split"].values()) == sum(ref["counts"][c] for c in census.COLLISION_CLASSES)
    assert len(ref["closed_uav"]) == len(ref["sector"]) == 5
    assert "| static1-v0 | reference |" in table.read_text() and "moving · obstacle · outside" in table.read_text()
    assert cli.main(["--policies", str(tmp_path / "missing")]) == 2
    assert cli.main(["--policies", pol, "--env", "mars"]) == 2
    assert cli.main(["--policies", pol, "--policy-seed", "2"]) == 2
    assert cli.main(["--policies", pol, "--episodes", "0"]) == 2
    # several folders, as in eval.py: one name twice
    shutil.copytree(tmp_path / "pol" / "td3", tmp_path / "copy" / "td3")
    assert cli.main(["--policies", pol, str(tmp_path / "copy"), "--out", str(tmp_path / "not_written.json")]) == 2
    assert not (tmp_path / "not_written.json").exists()
