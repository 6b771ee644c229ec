"""Monte Carlo evaluation: shared keys, scripted outcomes, agreement with a plain loop, eval.py errors."""
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.env import level_plans
from jaxnav.rl import agents, evaluation, tao
from jaxnav.rl.training import run_episode
from test_env import ENV, empty_state

ahead = lambda window, key: jnp.array([1.0, 0.0])  # v = 0.5 m/s straight on


@pytest.mark.slow
def test_identical_keys_give_identical_episodes_across_algorithms():
    env, params = jaxnav.make("static2", max_steps_in_episode=40)
    keys = evaluation.episode_keys(3, 6)
    starts = []
    for algo in ("tao_td3", "td3"):
        hp = agents.HParams(algorithm=algo, max_episode_steps=40)
        pol = evaluation.policy_fn(hp, agents.init(jax.random.PRNGKey(1), hp).params)
        eps = jax.jit(lambda k: evaluation.rollouts(env, params, pol, k, hp.history))(keys)
        starts.append(np.asarray(eps.obs[:, 0]))
    np.testing.assert_array_equal(starts[0], starts[1])  # same maps, starts, goals, first readings
    # The same policy on the same keys replays exactly; other keys give other maps.
    again = jax.jit(lambda k: evaluation.rollouts(env, params, ahead, k, 1))
    a, b = again(keys), again(keys)
    jax.tree.map(np.testing.assert_array_equal, a, b)
    assert not np.allclose(again(evaluation.episode_keys(4, 6)).obs[:, 0], a.obs[:, 0])


def scripted(state, params, steps=300):
    fn = jax.jit(lambda s: run_episode(ENV, params, ahead, jax.random.PRNGKey(0), ENV.get_obs(jax.random.PRNGKey(1), s, params), s, 1, steps))
    return fn(state)


def test_scripted_policies_give_the_metrics_they_must():
    params = jaxnav.make("training", num_static=0)[1]
    to_goal = scripted(empty_state(params, [5.05, 5.0], 0.0, [8.0, 5.0]), params)  # goal at step 17
    box = [[7.0, 4.0], [8.0, 4.0], [8.0, 6.0], [7.0, 6.0]]
    crash = scripted(empty_state(params, [1.05, 5.0], 0.0, [1.5, 8.5], [box]), params)  # obstacle at 39
    per_ep = jax.tree.map(lambda a, b: np.stack([np.stack([a, b])]),
                          evaluation.episode_metrics(to_goal), evaluation.episode_metrics(crash))  # (1 seed, 2 eps)
    m = evaluation.seed_metrics(per_ep, float(params.dt))
    assert m["goal_rate"][0] == 0.5 and m["collision_rate"][0] == 0.5 and m["timeout_rate"][0] == 0.0
    np.testing.assert_allclose(m["time_to_goal"][0], 17 * 0.3, rtol=1e-6)
    np.testing.assert_allclose(m["path_length"][0], 17 * 0.15, rtol=1e-5)
    np.testing.assert_allclose(m["velocity"][0], 0.5, rtol=1e-5)
    assert int(crash.length) == 39 and bool(crash.collision) and float(crash.rewards[38]) == -100.0
    np.testing.assert_allclose(float(crash.ret), float(crash.rewards[:39].sum()), rtol=1e-6)
    # A seed that never reaches the goal has no success metrics, and is left out across seeds.
    never = evaluation.seed_metrics(jax.tree.map(lambda x: x[:, 1:], per_ep), 0.3)
    assert math.isnan(never["velocity"][0])


@pytest.mark.slow
def test_metrics_equal_a_plain_python_loop_over_the_same_episodes():
    env, params = jaxnav.make("dynamic", max_steps_in_episode=50)
    hp = agents.HParams(algorithm="tao_td3", history=5, max_episode_steps=50)
    stacked = jax.vmap(lambda k: evaluation.policy_params(agents.init(k, hp).params, hp))(
        jax.random.split(jax.random.PRNGKey(2), 2))
    keys = evaluation.episode_keys(7, 5)
    per_ep = evaluation.evaluate(env, params, hp, stacked, keys, slots=2)  # slots refill 3 times
    step = jax.jit(lambda k, s, a: env.step_env(k, s, a, params))
    reset = jax.jit(lambda k: env.reset_env(k, params))
    for s in range(2):
        one = jax.tree.map(lambda x: x[s], stacked)
        act = jax.jit(lambda w: agents.act(one, w, jax.random.PRNGKey(0), False, hp))
        for e, key in enumerate(keys):
            k_reset, key = jax.random.split(key)
            obs, state = reset(k_reset)
            window = tao.init_window(obs, hp.history)
            ret, path, n, info = 0.0, 0.0, 0, None
            while True:
                key, _, k_step = jax.random.split(key, 3)
                obs, new, r, done, info = step(k_step, state, act(window))
                ret += float(r)
                path += float(jnp.linalg.norm(new.pos - state.pos))
                n += 1
                state, window = new, tao.push_window(window, obs)
                if bool(done):
                    break
            assert per_ep["length"][s, e] == n and per_ep["goal"][s, e] == bool(info["goal"])
            assert per_ep["collision"][s, e] == bool(info["collision"])
            np.testing.assert_allclose(per_ep["return"][s, e], ret, rtol=1e-4, atol=1e-3)
            np.testing.assert_allclose(per_ep["path_length"][s, e], path, rtol=1e-4, atol=1e-5)
    m = evaluation.seed_metrics(per_ep, 0.3)
    np.testing.assert_allclose(m["collision_rate"], per_ep["collision"].mean(1))
    np.testing.assert_allclose(m["return"], per_ep["return"].mean(1))


def steer(window, key):  # reads the window, no matmul: bit-for-bit the same at any batch size
    beams = window[-1, 3:]
    return jnp.array([0.6, jnp.tanh(3.0 * (beams[:10].mean() - beams[10:].mean()))])


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["steer", "td3", "tao_td3"])
def test_streamed_slots_replay_the_batched_rollouts_episode_for_episode(algo):
    env, params = jaxnav.make("dynamic", max_steps_in_episode=60)
    if algo == "steer":
        hp, pol, tol = agents.HParams(algorithm="td3", history=4, max_episode_steps=60), steer, 1e-5
    else:
        hp = agents.HParams(algorithm=algo, history=4, max_episode_steps=60)
        pol = evaluation.policy_fn(hp, agents.init(jax.random.PRNGKey(5), hp).params)
        tol = 1e-2  # matmuls at batch 7 vs 40 round differently; trajectories drift by that much
    keys = evaluation.episode_keys(11, 40)
    eps = jax.jit(lambda k: evaluation.rollouts(env, params, pol, k, hp.history))(keys)
    want = jax.device_get(evaluation.episode_metrics(eps))
    got = jax.device_get(jax.jit(lambda k: evaluation.stream_episodes(env, params, pol, k, hp.history, 7))(keys))
    assert len(set(want["length"].tolist())) > 5  # episodes of many lengths, so slots refill out of step
    for name in ("goal", "collision", "timeout", "length"):
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    for name in ("path_length", "return"):
        np.testing.assert_allclose(got[name], want[name], rtol=tol, atol=tol, err_msg=name)


def test_across_seeds_interval():
    s = evaluation.across_seeds(np.array([0.8, 0.9, 1.0, np.nan]))
    assert s["n"] == 3 and abs(s["mean"] - 0.9) < 1e-12
    np.testing.assert_allclose(s["ci95"], 4.303 * 0.1 / math.sqrt(3), rtol=1e-4)
    # Textbook 97.5% t quantiles at 9 (ten seeds), 12 and 40 degrees of freedom, between and past
    # the rows such tables usually stop at.
    for n, t in ((10, 2.262), (13, 2.179), (41, 2.021)):
        v = np.arange(n, dtype=float)
        np.testing.assert_allclose(evaluation.across_seeds(v)["ci95"], t * v.std(ddof=1) / math.sqrt(n), rtol=3e-4)
    assert math.isnan(evaluation.across_seeds(np.array([0.5]))["ci95"])


@pytest.mark.slow
def test_eval_cli_end_to_end_and_bad_input(tmp_path):
    import eval as eval_cli

    hp = agents.HParams(algorithm="td3")
    stacked = jax.vmap(lambda k: evaluation.policy_params(agents.init(k, hp).params, hp))(
        jax.random.split(jax.random.PRNGKey(0), 2))
    evaluation.save_policies(str(tmp_path / "pol" / "td3"), stacked, {}, "td3")
    out = tmp_path / "out"
    compiled = evaluation._evaluate._cache_size()
    assert eval_cli.main(["--episodes", "4", "--env", "static1", "dynamic", "--policies", str(tmp_path / "pol"),
                          "--out", str(out)]) == 0
    assert evaluation._evaluate._cache_size() == compiled + 1  # both scenarios share one program
    report = json.loads((out / "eval.json").read_text())
    res = report["results"]["static1-v0"]["td3"]  # a policy.json without a world is from v0
    assert len(res["per_seed"]["goal_rate"]) == 2
    assert "latency_ms" not in report  # timed by bench/latency.py
    for s in range(2):
        total = sum(res["per_seed"][m][s] for m in ("goal_rate", "collision_rate", "timeout_rate"))
        assert abs(total - 1.0) < 1e-9
    assert (out / "eval.csv").read_text().count("\n") == 7  # header + 2 scenarios x (2 seeds + the reference)
    assert set(res["per_seed"]) == set(evaluation.METRICS + evaluation.PLANNING_METRICS)
    ref = report["reference"]["dynamic-v0"]
    assert ref["blind_to_dynamic_obstacles"] and not report["reference"]["static1-v0"]["blind_to_dynamic_obstacles"]
    assert ref["summary"]["goal_rate"]["n"] == 4 and 0 <= ref["summary"]["goal_rate"]["low"] <= ref["summary"]["goal_rate"]["high"] <= 1
    assert report["planning"]["static1-v0"]["solvable_share"]["n"] == 4
    assert eval_cli.main(["--episodes", "2", "--env", "static1", "--policies", str(tmp_path / "pol"), "--out",
                          str(tmp_path / "out2"), "--no-reference"]) == 0
    assert "reference" not in json.loads((tmp_path / "out2" / "eval.json").read_text())
    pol = str(tmp_path / "pol")
    # Several folders side by side; one trained with other settings is named by them. TD3 reads only
    # the last row, so the same parameters with a window of 1 fly the same episodes.
    evaluation.save_policies(str(tmp_path / "h1" / "td3"), stacked, {"history": 1}, "td3")
    assert eval_cli.main(["--episodes", "2", "--env", "static1", "--policies", pol, str(tmp_path / "h1" / "td3"),
                          "--out", str(tmp_path / "out3"), "--no-reference"]) == 0
    both = json.loads((tmp_path / "out3" / "eval.json").read_text())["results"]["static1-v0"]
    assert sorted(both) == ["td3", "td3 history=1"] and both["td3"]["per_seed"] == both["td3 history=1"]["per_seed"]
    evaluation.save_policies(str(tmp_path / "again" / "td3"), stacked, {}, "td3")
    assert eval_cli.main(["--policies", pol, str(tmp_path / "again"), "--episodes", "2", "--env", "static1"]) == 2
    assert eval_cli.main(["--policies", str(tmp_path / "missing")]) == 2
    assert eval_cli.main(["--policies", pol, "--env", "mars"]) == 2
    assert eval_cli.main(["--policies", pol, "--algos", "ppo"]) == 2
    assert eval_cli.main(["--policies", pol, "--episodes", "0"]) == 2
    assert eval_cli.main(["--policies", pol, "--algos", "sac"]) == 2  # none of that algorithm there
    # A policy folder whose parameters do not fit its settings.
    meta = tmp_path / "pol" / "td3" / "policy.json"
    meta.write_text(json.dumps({"algorithm": "tao_td3", "hp": {}}))
    assert eval_cli.main(["--policies", pol, "--episodes", "2", "--env", "static1"]) == 2


def test_bench_latency_times_one_action_of_a_policy():
    import importlib.util
    import os

    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bench", "latency.py")
    spec = importlib.util.spec_from_file_location("bench_latency", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    hp = agents.HParams(algorithm="td3", feature_sizes=(8,), head_sizes=(8,))
    params = evaluation.policy_params(agents.init(jax.random.PRNGKey(0), hp).params, hp)
    for stepwise in (True, False):
        assert 0 < bench.action_latency(hp, params, 2, repeats=3, stepwise=stepwise) < 1.0


def test_a_policy_is_named_by_its_algorithm_and_the_settings_that_are_not_the_defaults():
    assert evaluation.policy_name({"algorithm": "td3", "hp": {}}) == "td3"
    assert evaluation.policy_name({"algorithm": "td3"}) == "td3"
    assert evaluation.policy_name({"algorithm": "tao_td3", "hp": {"history": 1}}) == "tao_td3 history=1"
    assert evaluation.policy_name({"algorithm": "tao_td3", "hp": {"history": 20, "head_sizes": [400, 300]}}) == "tao_td3"
    named = evaluation.policy_name({"algorithm": "sac", "hp": {"feature_sizes": [16, 16], "backbone": "separate"}})
    assert named == "sac backbone=separate,feature_sizes=16-16"
    import eval as eval_cli
    assert eval_cli.algorithm_of(named) == "sac"
    # every recorded setting counts: a file whose window was a default of its day, not of today's
    assert evaluation.policy_name({"algorithm": "tao_td3", "hp": {}, "hparams": {"algorithm": "tao_td3", "history": 8}}) \
        == "tao_td3 history=8"


def test_a_policy_file_rebuilds_its_settings_even_after_a_default_changes(tmp_path):
    hp = agents.HParams(algorithm="tao_td3", feature_sizes=(8,), lstm_size=4, head_sizes=(8,))
    given = {"feature_sizes": (8,), "lstm_size": 4, "head_sizes": (8,)}
    params = evaluation.policy_params(agents.init(jax.random.PRNGKey(0), hp).params, hp)
    stacked = jax.tree.map(lambda x: x[None], params)
    evaluation.save_policies(str(tmp_path / "p"), stacked, given, "tao_td3")
    meta_path = tmp_path / "p" / "policy.json"
    meta = json.loads(meta_path.read_text())
    assert meta["hp"] == {"feature_sizes": [8], "lstm_size": 4, "head_sizes": [8]}
    assert meta["hparams"]["history"] == 20 and meta["hparams"]["algorithm"] == "tao_td3"
    assert evaluation.load_policies(str(tmp_path / "p"))[0] == hp
    # The window length written as the default of the day it was exported (8): loaded as 8, not
    # as today's 20, which the LSTM would accept without a word.
    meta["hparams"]["history"] = 8
    meta_path.write_text(json.dumps(meta))
    assert evaluation.load_policies(str(tmp_path / "p"))[0].history == 8
    # A file from before `hparams` was recorded: today's defaults with the settings given.
    meta_path.write_text(json.dumps({k: v for k, v in meta.items() if k != "hparams"}))
    assert evaluation.load_policies(str(tmp_path / "p"))[0] == hp
    meta["hparams"]["dropout"] = 0.1
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="dropout"):
        evaluation.load_policies(str(tmp_path / "p"))


def test_bare_scenario_names_mean_the_policys_own_world():
    v0, v1 = {"env": "training"}, {"env": "training-v1", "world": "v1"}
    assert evaluation.policy_world(v0) == "v0" and evaluation.policy_world({}) == "v0"
    assert evaluation.policy_world(v1) == "v1"
    assert evaluation.scenarios_for(["training"], v0) == ["training-v0"]
    assert evaluation.scenarios_for(["training", "static3-v0"], v1) == ["training-v1", "static3-v0"]
    assert evaluation.scenarios_for(["all"], v1) == jaxnav.scenario_names("v1")
    assert evaluation.scenarios_for(["all-v0", "static1-v0"], v1) == jaxnav.scenario_names("v0")
    with pytest.raises(ValueError, match="unknown scenario"):
        evaluation.scenarios_for(["all-v7"], v1)


@pytest.mark.slow
def test_evaluate_with_the_past_cut_off_is_the_policy_on_the_reset_form_of_the_present():
    env, params = jaxnav.make("static3", max_steps_in_episode=60)
    hp = agents.HParams(algorithm="tao_td3", history=4, max_episode_steps=60)
    one = evaluation.policy_params(agents.init(jax.random.PRNGKey(5), hp).params, hp)
    keys = evaluation.episode_keys(3, 24)
    run = lambda keep: evaluation.evaluate(env, params, hp, jax.tree.map(lambda x: x[None], one), keys, slots=8, keep=keep)
    full, present = run(None), run(1)
    for name, v in run(4).items():  # keeping all H is plain evaluation, bit for bit
        np.testing.assert_array_equal(v, full[name], err_msg=name)
    # written independently: the stateless act on observation windows, without the rows
    pol = lambda window, key: agents.act(one, tao.init_window(window[-1], hp.history), key, False, hp)
    want = jax.device_get(evaluation.episode_metrics(
        jax.jit(lambda k: evaluation.rollouts(env, params, pol, k, hp.history))(keys)))
    for name in ("goal", "collision", "timeout", "length"):
        np.testing.assert_array_equal(present[name][0], want[name], err_msg=name)
    np.testing.assert_allclose(present["return"][0], want["return"], rtol=1e-2, atol=1e-2)
    assert not np.allclose(present["return"], full["return"])  # the past mattered to this policy
    with pytest.raises(ValueError, match="keep must lie in"):
        run(5)


@pytest.mark.slow
def test_one_compiled_evaluation_serves_every_configuration_of_a_sweep():
    ev = evaluation
    env, params = jaxnav.make("training", max_steps_in_episode=20)
    hp = agents.HParams(algorithm="td3", history=4, max_episode_steps=20, feature_sizes=(8,), head_sizes=(8,))
    stacked = jax.vmap(lambda k: ev.policy_params(agents.init(k, hp).params, hp))(jax.random.split(jax.random.PRNGKey(0), 2))
    keys = ev.episode_keys(0, 3)
    first = ev.evaluate(env, params, hp, stacked, keys, slots=3)
    compiled = ev._evaluate._cache_size()
    other = ev.evaluate(env, params, hp.replace(actor_lr=3e-4, tau=0.01, exploration_std=0.3), stacked, keys, slots=3)
    assert ev._evaluate._cache_size() == compiled  # no new program for other learning rates or noise
    for name in first:
        np.testing.assert_array_equal(first[name], other[name])


# ---------------------------------------------------------------- solvable, SPL, the reference row

PLANS = {"solvable": np.array([True, True, False, True]), "shortest": np.array([4.0, 5.0, np.inf, 2.0])}


def synthetic(goal, path):
    goal = np.asarray(goal, bool)
    collision = np.zeros_like(goal)
    return {"goal": goal, "collision": collision, "timeout": ~goal, "length": np.full(goal.shape, 10),
            "path_length": np.asarray(path, float), "return": np.zeros(goal.shape)}


def test_spl_and_the_solvable_only_goal_rate_by_hand():
    # Two seeds on four episodes; episode 2 is not solvable (ℓ̂ = inf), so it counts for neither.
    per_ep = synthetic([[1, 0, 1, 1], [0, 1, 0, 0]], [[5.0, 3.0, 6.0, 1.5], [2.0, 10.0, 1.0, 1.0]])
    m = evaluation.seed_metrics(per_ep, 0.3, PLANS)
    # seed 0: 4/max(5, 4) + 0 + 2/max(1.5, 2) over 3 solvable episodes; seed 1: 5/max(10, 5) over 3
    np.testing.assert_allclose(m["spl"], [(0.8 + 0.0 + 1.0) / 3, 0.5 / 3])
    np.testing.assert_allclose(m["goal_rate_solvable"], [2 / 3, 1 / 3])
    np.testing.assert_allclose(m["goal_rate_unsolvable"], [1.0, 0.0])
    np.testing.assert_allclose(m["goal_rate"], [0.75, 0.25])  # the old metrics do not move
    assert set(evaluation.seed_metrics(per_ep, 0.3)) == set(evaluation.METRICS)  # without plans: as before
    closed = {"solvable": np.zeros(4, bool), "shortest": np.full(4, np.inf)}
    assert np.isnan(evaluation.seed_metrics(per_ep, 0.3, closed)["spl"]).all()
    share = evaluation.solvable_share(PLANS)
    assert share["mean"] == 0.75 and share["solvable"] == 3 and share["n"] == 4


def test_wilson_intervals_and_the_single_run_summary():
    np.testing.assert_allclose(evaluation.wilson(16, 20), (0.5840, 0.9193), atol=1e-4)  # textbook values
    np.testing.assert_allclose(evaluation.wilson(0, 20), (0.0, 3.8415 / 23.8415), atol=1e-4)
    assert evaluation.wilson(20, 20)[1] == 1.0 and all(math.isnan(x) for x in evaluation.wilson(0, 0))
    one = jax.tree.map(lambda x: x[0], synthetic([[1, 0, 1, 1]], [[5.0, 3.0, 6.0, 1.5]]))
    s = evaluation.episode_summary(one, 0.3, PLANS)
    assert s["goal_rate"]["n"] == 4 and s["goal_rate_solvable"]["n"] == 3 and s["spl"]["n"] == 3
    np.testing.assert_allclose([s["goal_rate_solvable"]["low"], s["goal_rate_solvable"]["high"]], evaluation.wilson(2, 3))
    np.testing.assert_allclose(s["spl"]["mean"], 0.6)
    half = evaluation.Z95 * np.std([0.8, 0.0, 1.0], ddof=1) / math.sqrt(3)
    np.testing.assert_allclose([s["spl"]["low"], s["spl"]["high"]], [0.6 - half, 0.6 + half])


def test_plan_levels_on_maps_with_a_known_answer():
    from jaxnav.env import levels

    env = jaxnav.NavEnv(world="v1")
    box = [np.array([[6.5, 5.5], [9.5, 5.5], [9.5, 5.7], [6.5, 5.7]]), np.array([[6.5, 8.3], [9.5, 8.3], [9.5, 8.5], [6.5, 8.5]]),
           np.array([[6.5, 5.5], [6.7, 5.5], [6.7, 8.5], [6.5, 8.5]]), np.array([[9.3, 5.5], [9.5, 5.5], [9.5, 8.5], [9.3, 8.5]])]
    lvs = [levels.from_polygons(polys, (1.5, 2.0), (8.0, 7.0), env.max_obstacles, env.max_vertices) for polys in ([], box)]
    got = level_plans.plan_levels(env.default_params, jax.tree.map(lambda *x: jnp.stack(x), *lvs))
    np.testing.assert_array_equal(got["solvable"], [True, False])
    straight = math.hypot(6.5, 5.0) - 0.5  # to the goal disk
    assert straight <= got["shortest"][0] <= 1.03 * straight + 0.2 and got["shortest"][1] == np.inf


@pytest.mark.slow
def test_plan_levels_in_vmapped_batches_equals_one_level_at_a_time():
    env, params = jaxnav.make("static3-v1")
    lv = evaluation.episode_levels(env, params, evaluation.episode_keys(2, 5))
    one, batched = level_plans.plan_levels(params, lv), level_plans.plan_levels(params, lv, batch=2)  # padded tail
    for name in one:
        np.testing.assert_array_equal(batched[name], one[name], err_msg=name)
