"""`jaxnav.env.clairvoyant`, the reference that knows the moving obstacles' future: its forecast is
the episode's own obstacle motion, it dodges what can be dodged and not what cannot, it does at
least as well as the map-aware reference on static maps, and its episodes do not depend on how
they are batched."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.env import clairvoyant, levels
from jaxnav.rl import rollouts

ENV, P = jaxnav.make("dynamic-v2")


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)


def moving(polys, velocities, start, goal, yaw=0.0):
    """A level whose obstacles all move, each at its constant velocity (no noise in `P0`)."""
    lv = levels.from_polygons(polys, start, goal, ENV.max_obstacles, ENV.max_vertices, yaw=yaw)
    vel = np.zeros((ENV.max_obstacles, 2), np.float32)
    vel[: len(velocities)] = velocities
    return lv.replace(dynamic=lv.active, velocity=jnp.asarray(vel))


P0 = P.replace(dynamic_noise=0.0)  # straight-line obstacles: the hand-built cases' answer is known


def stack(*lvs):
    return jax.tree.map(lambda *x: jnp.stack(x), *lvs)


def test_forecast_is_the_episodes_obstacle_motion_at_every_step_whatever_the_actions():
    key = rollouts.episode_keys(3, 1)[0]
    k_reset, chain = jax.random.split(key)
    _, state = jax.jit(ENV.reset_env)(k_reset, P)  # one program; eagerly, hundreds of ops compile one by one
    future = jax.jit(lambda s, c: clairvoyant.forecast(ENV, P, s, c, 60))(state, chain)
    assert int(np.sum(np.asarray(state.dynamic))) == P.num_dynamic > 0
    step = jax.jit(lambda k, s, a: ENV.step_env(k, s, a, P))
    actions = jax.random.uniform(jax.random.PRNGKey(1), (60, 2), minval=-1.0, maxval=1.0)
    moved = 0.0
    for t in range(60):  # the loop of `rollouts` and `reference.rollout`: chain, actor's key, step's key
        chain, _, k_step = jax.random.split(chain, 3)
        _, state, _, done, _ = step(k_step, state, actions[t])
        np.testing.assert_array_equal(np.asarray(future[t]), np.asarray(state.centres), err_msg=f"step {t + 1}")
        moved = max(moved, float(np.abs(np.asarray(future[t]) - np.asarray(future[0])).max()))
    assert moved > 0.5  # the obstacles did move: the test is not comparing still pictures


def _fly(lvs, params, slots=2):
    keys = rollouts.episode_keys(0, levels.num_levels(lvs))
    return (rollouts.evaluate_clairvoyant(ENV, params, keys, levels=lvs, slots=slots),
            rollouts.evaluate_reference(ENV, params, keys, levels=lvs, slots=slots),
            rollouts.evaluate_holding_still(ENV, params, keys, levels=lvs, slots=slots))


@pytest.mark.slow
def test_dodges_a_crossing_obstacle_the_blind_reference_meets_and_is_caught_in_a_corner_by_any_controller():
    start, goal = np.array([2.0, 5.0]), np.array([8.0, 5.0])
    # A box that crosses the straight line to the goal just as the UAV gets there.
    crossing = moving([rect(4.6, 3.0, 5.4, 3.8)], [[0.0, 0.2]], start, goal)
    # A 4 m box closing on a UAV that faces into the corner: no way out before it arrives.
    corner = moving([rect(1.1, 1.1, 5.1, 5.1)], [[-0.2, -0.2]], np.array([0.6, 0.6]), goal, yaw=-2.4)
    clair, blind, still = _fly(stack(crossing, corner), P0)
    assert blind["collision"][0], "the blind reference should meet the crossing box (else the case tests nothing)"
    assert clair["goal"][0] and not clair["collision"][0]
    assert clair["collision"][1] and still["collision"][1] and blind["collision"][1]


@pytest.mark.slow
def test_on_static_maps_it_does_at_least_as_well_as_the_map_aware_reference_and_batching_changes_nothing():
    env, params = jaxnav.make("static3-v2")
    assert env == ENV  # one env for every scenario of a world: the programs are this module's
    keys = rollouts.episode_keys(5, 24)
    clair = rollouts.evaluate_clairvoyant(ENV, params, keys, slots=8)
    ref = rollouts.evaluate_reference(ENV, params, keys, slots=8)
    assert not clair["collision"].any() and not ref["collision"].any()
    assert clair["goal"].sum() >= ref["goal"].sum() >= 20
    both = clair["goal"] & ref["goal"]
    assert clair["length"][both].mean() <= 1.05 * ref["length"][both].mean()
    # Reproducible, and each episode's outcome is its own: other slot counts batch them otherwise.
    again = rollouts.evaluate_clairvoyant(ENV, params, keys[:9], slots=3)
    for k in ("goal", "collision", "length"):
        np.testing.assert_array_equal(again[k], clair[k][:9], err_msg=k)
    # The same flights; their summed rewards round differently in other batch shapes (float32).
    np.testing.assert_allclose(again["return"], clair["return"][:9], rtol=1e-6)


@pytest.mark.slow
def test_eval_cli_reports_the_ceiling_on_dynamic_scenarios_only(tmp_path):
    import json

    from jaxnav.cli import evaluate as eval_cli
    from jaxnav.rl import agents, policies

    hp = agents.HParams(algorithm="td3")
    stacked = jax.vmap(lambda k: policies.policy_params(agents.init(k, hp).params, hp))(
        jax.random.split(jax.random.PRNGKey(0), 2))
    policies.save_policies(str(tmp_path / "pol" / "td3"), stacked, {}, "td3", meta={"world": "v2"})
    assert eval_cli.main(["--episodes", "6", "--env", "static1-v2", "dynamic-v2", "--algos", "td3", "--policies",
                          str(tmp_path / "pol"), "--out", str(tmp_path / "out"), "--clairvoyant"]) == 0
    report = json.loads((tmp_path / "out" / "eval.json").read_text())
    assert set(report["avoidable"]) == {"dynamic-v2"} == set(report["clairvoyant"])  # static1 has nothing moving
    share = report["avoidable"]["dynamic-v2"]["share"]
    proven = report["avoidable"]["dynamic-v2"]["proven_by"]
    assert set(proven) == {"clairvoyant", "reference", "holding_still", "td3"} and share["n"] == 6
    assert max(proven.values()) <= share["avoidable"] <= sum(proven.values())
    clair = report["clairvoyant"]["dynamic-v2"]["summary"]
    assert proven["clairvoyant"] == round(6 * (1 - clair["collision_rate"]["mean"]))
    assert report["clairvoyant"]["dynamic-v2"]["settings"]["HORIZON"] == clairvoyant.HORIZON
    among = report["avoidable"]["dynamic-v2"]["among"]
    assert len(among["td3"]["per_seed"]["goal_rate"]) == 2
    assert among["clairvoyant"]["goal_rate"]["n"] == share["avoidable"]
    rows = (tmp_path / "out" / "eval.csv").read_text().splitlines()
    assert sum(r.startswith("dynamic-v2,clairvoyant,") for r in rows) == 1
    assert sum(r.startswith("dynamic-v2,holding_still,") for r in rows) == 1
    assert not any(r.startswith("static1-v2,clairvoyant,") for r in rows)
