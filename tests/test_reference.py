"""`jaxnav.env.reference`, the map-aware planner-follower: hand-built maps whose answer is known,
the streamed Monte Carlo against one plain episode per level, and its blindness to dynamic obstacles."""
import functools

import jax
import jax.numpy as jnp
import numpy as np

import jaxnav
from jaxnav.env import level_plans, levels, planning, reference
from jaxnav.rl import rollouts

ENV, P = jaxnav.make("static1-v1")


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)


def level(polys, start, goal, yaw=0.0):
    return levels.from_polygons(polys, start, goal, ENV.max_obstacles, ENV.max_vertices, yaw=yaw)


def stack(*lvs):
    return jax.tree.map(lambda *x: jnp.stack(x), *lvs)


def fly(env, params, lv, keys):
    """The reference's episodes from a stack of 3 levels: their plans, and `reference.rollout` of each.
    One compiled program for every call of this module (3 levels, the v1 env's sizes)."""
    plans = level_plans.reference_plans(params, lv)
    out = _rollouts(env, params, lv, keys, jax.tree.map(jnp.asarray, plans))
    return plans, jax.device_get(out)


@functools.partial(jax.jit, static_argnums=0)
def _rollouts(env, params, lv, keys, plans):
    return jax.vmap(lambda level, k, p: reference.rollout(env, params, level, k, p))(lv, keys, plans)

START, GOAL = np.array([1.5, 2.0]), np.array([8.5, 7.0])
# A wall across the map with a 1.6 m door off the straight line, and a box before it.
DOOR = [rect(4.9, 0.0, 5.1, 6.2), rect(4.9, 7.8, 5.1, 10.0), rect(2.5, 3.5, 3.5, 4.5)]
SEALED = [rect(6.5, 5.5, 9.5, 5.7), rect(6.5, 8.3, 9.5, 8.5), rect(6.5, 5.5, 6.7, 8.5), rect(9.3, 5.5, 9.5, 8.5)]


def test_open_maps_reached_without_collision_the_empty_one_straight_and_a_sealed_goal_held_off():
    empty = level([], START, GOAL, yaw=2.5)  # facing away from the goal: it turns in place first
    lv = stack(empty, level(DOOR, START, GOAL), level(SEALED, START, GOAL))
    plans, out = fly(ENV, P, lv, rollouts.episode_keys(0, 3))
    assert out["goal"][:2].all() and not out["collision"].any()
    np.testing.assert_allclose(plans.margin[:2], reference.MARGIN)  # both planned with the full margin
    straight = np.linalg.norm(GOAL - START) - P.goal_radius
    assert straight <= out["path_length"][0] <= 1.03 * straight, (out["path_length"][0], straight)
    assert out["path_length"][1] > 1.1 * straight  # the door is off the straight line
    # The sealed goal: no plan, and the reference holds still to the time limit (a timeout).
    assert not np.isfinite(plans.start_cost[2]) and np.isnan(plans.margin[2])
    assert not out["goal"][2] and out["length"][2] == P.max_steps_in_episode and out["path_length"][2] == 0.0


def test_streamed_reference_replays_one_episode_per_level_and_never_collides_on_static_maps():
    env, params = jaxnav.make("static2-v1")
    assert env == ENV  # the same sizes: the compiled programs above serve
    keys = rollouts.episode_keys(3, 3)  # two solvable levels, one closed
    lv = rollouts.episode_levels(env, params, keys)
    plans, want = fly(env, params, lv, keys)
    got = rollouts.evaluate_reference(env, params, keys, levels=lv, slots=2, plans=plans)  # a slot refills
    for name in ("goal", "collision", "length"):
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    np.testing.assert_allclose(got["path_length"], want["path_length"], rtol=1e-5)
    solvable = np.asarray(jax.vmap(lambda level: planning.reachable(level, params))(lv))
    np.testing.assert_array_equal(np.isfinite(got["start_cost"]), solvable)  # a plan exactly where solvable
    assert not got["collision"].any() and got["goal"][solvable].all() and not got["goal"][~solvable].any()


def test_the_plan_ignores_dynamic_obstacles():
    walls = [rect(4.9, 0.0, 5.1, 6.2), rect(4.9, 7.8, 5.1, 10.0)]
    blocker = rect(5.5, 6.5, 6.5, 7.5)
    base = level(walls, (1.5, 2.0), (8.5, 7.0))
    moving = level(walls + [blocker], (1.5, 2.0), (8.5, 7.0))
    moving = moving.replace(dynamic=moving.dynamic.at[2].set(True))
    plans = level_plans.reference_plans(P, stack(base, moving))
    jax.tree.map(lambda x: np.testing.assert_array_equal(x[0], x[1]), plans)
