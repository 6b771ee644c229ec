"""`jaxnav.env.level_plans`: every level of a set planned (solvable, shortest path), on maps whose
answer is known, and the same in vmapped batches as one level at a time."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.env import level_plans
from jaxnav.rl import rollouts


def test_plan_levels_on_maps_with_a_known_answer():
    from jaxnav.env import levels

    env = jaxnav.NavEnv(world="v1")
    box = [np.array([[6.5, 5.5], [9.5, 5.5], [9.5, 5.7], [6.5, 5.7]]),
           np.array([[6.5, 8.3], [9.5, 8.3], [9.5, 8.5], [6.5, 8.5]]),
           np.array([[6.5, 5.5], [6.7, 5.5], [6.7, 8.5], [6.5, 8.5]]),
           np.array([[9.3, 5.5], [9.5, 5.5], [9.5, 8.5], [9.3, 8.5]])]
    lvs = [levels.from_polygons(polys, (1.5, 2.0), (8.0, 7.0), env.max_obstacles, env.max_vertices)
           for polys in ([], box)]
    got = level_plans.plan_levels(env.default_params, jax.tree.map(lambda *x: jnp.stack(x), *lvs))
    np.testing.assert_array_equal(got["solvable"], [True, False])
    straight = math.hypot(6.5, 5.0) - 0.5  # to the goal disk
    assert straight <= got["shortest"][0] <= 1.03 * straight + 0.2 and got["shortest"][1] == np.inf


@pytest.mark.slow
def test_plan_levels_in_vmapped_batches_equals_one_level_at_a_time():
    env, params = jaxnav.make("static3-v1")
    lv = rollouts.episode_levels(env, params, rollouts.episode_keys(2, 5))
    one, batched = level_plans.plan_levels(params, lv), level_plans.plan_levels(params, lv, batch=2)  # padded tail
    for name in one:
        np.testing.assert_array_equal(batched[name], one[name], err_msg=name)
