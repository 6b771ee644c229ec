"""Monte Carlo episodes and the per-scenario evaluation: shared keys, scripted outcomes, agreement
with a plain loop, streamed slots, the past cut off, eval.py end to end and its errors."""
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_env import ENV, empty_state

import jaxnav
from jaxnav.rl import agents, evaluation, policies, rollouts, statistics, tao
from jaxnav.rl.training import run_episode

ahead = lambda window, key: jnp.array([1.0, 0.0])  # v = 0.5 m/s straight on


@pytest.mark.slow
def test_identical_keys_give_identical_episodes_across_algorithms():
    env, params = jaxnav.make("static2", max_steps_in_episode=40)
    keys = rollouts.episode_keys(3, 6)
    starts = []
    for algo in ("tao_td3", "td3"):
        hp = agents.HParams(algorithm=algo, max_episode_steps=40)
        pol = policies.policy_fn(hp, agents.init(jax.random.PRNGKey(1), hp).params)
        eps = jax.jit(lambda k: rollouts.rollouts(env, params, pol, k, hp.history))(keys)
        starts.append(np.asarray(eps.obs[:, 0]))
    np.testing.assert_array_equal(starts[0], starts[1])  # same maps, starts, goals, first readings
    # The same policy on the same keys replays exactly; other keys give other maps.
    again = jax.jit(lambda k: rollouts.rollouts(env, params, ahead, k, 1))
    a, b = again(keys), again(keys)
    jax.tree.map(np.testing.assert_array_equal, a, b)
    assert not np.allclose(again(rollouts.episode_keys(4, 6)).obs[:, 0], a.obs[:, 0])


def scripted(state, params, steps=300):
    fn = jax.jit(lambda s: run_episode(ENV, params, ahead, jax.random.PRNGKey(0),
                                       ENV.get_obs(jax.random.PRNGKey(1), s, params), s, 1, steps))
    return fn(state)


def test_scripted_policies_give_the_metrics_they_must():
    params = jaxnav.make("training", num_static=0)[1]
    to_goal = scripted(empty_state(params, [5.05, 5.0], 0.0, [8.0, 5.0]), params)  # goal at step 17
    box = [[7.0, 4.0], [8.0, 4.0], [8.0, 6.0], [7.0, 6.0]]
    crash = scripted(empty_state(params, [1.05, 5.0], 0.0, [1.5, 8.5], [box]), params)  # obstacle at 39
    per_ep = jax.tree.map(lambda a, b: np.stack([np.stack([a, b])]),
                          rollouts.episode_metrics(to_goal), rollouts.episode_metrics(crash))  # (1 seed, 2 eps)
    m = statistics.seed_metrics(per_ep, float(params.dt))
    assert m["goal_rate"][0] == 0.5 and m["collision_rate"][0] == 0.5 and m["timeout_rate"][0] == 0.0
    np.testing.assert_allclose(m["time_to_goal"][0], 17 * 0.3, rtol=1e-6)
    np.testing.assert_allclose(m["path_length"][0], 17 * 0.15, rtol=1e-5)
    np.testing.assert_allclose(m["velocity"][0], 0.5, rtol=1e-5)
    assert int(crash.length) == 39 and bool(crash.collision) and float(crash.rewards[38]) == -100.0
    np.testing.assert_allclose(float(crash.ret), float(crash.rewards[:39].sum()), rtol=1e-6)
    # A seed that never reaches the goal has no success metrics, and is left out across seeds.
    never = statistics.seed_metrics(jax.tree.map(lambda x: x[:, 1:], per_ep), 0.3)
    assert math.isnan(never["velocity"][0])


@pytest.mark.slow
def test_metrics_equal_a_plain_python_loop_over_the_same_episodes():
    env, params = jaxnav.make("dynamic", max_steps_in_episode=50)
    hp = agents.HParams(algorithm="tao_td3", history=5, max_episode_steps=50)
    stacked = jax.vmap(lambda k: policies.policy_params(agents.init(k, hp).params, hp))(
        jax.random.split(jax.random.PRNGKey(2), 2))
    keys = rollouts.episode_keys(7, 5)
    per_ep = rollouts.evaluate(env, params, hp, stacked, keys, slots=2)  # slots refill 3 times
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
    m = statistics.seed_metrics(per_ep, 0.3)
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
        pol = policies.policy_fn(hp, agents.init(jax.random.PRNGKey(5), hp).params)
        tol = 1e-2  # matmuls at batch 7 vs 40 round differently; trajectories drift by that much
    keys = rollouts.episode_keys(11, 40)
    eps = jax.jit(lambda k: rollouts.rollouts(env, params, pol, k, hp.history))(keys)
    want = jax.device_get(rollouts.episode_metrics(eps))
    got = jax.device_get(jax.jit(lambda k: rollouts.stream_episodes(env, params, pol, k, hp.history, 7))(keys))
    assert len(set(want["length"].tolist())) > 5  # episodes of many lengths, so slots refill out of step
    for name in ("goal", "collision", "timeout", "length"):
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    for name in ("path_length", "return"):
        np.testing.assert_allclose(got[name], want[name], rtol=tol, atol=tol, err_msg=name)


@pytest.mark.slow
def test_evaluate_with_the_past_cut_off_is_the_policy_on_the_reset_form_of_the_present():
    env, params = jaxnav.make("static3", max_steps_in_episode=60)
    hp = agents.HParams(algorithm="tao_td3", history=4, max_episode_steps=60)
    one = policies.policy_params(agents.init(jax.random.PRNGKey(5), hp).params, hp)
    keys = rollouts.episode_keys(3, 24)
    run = lambda keep: rollouts.evaluate(env, params, hp, jax.tree.map(lambda x: x[None], one), keys, slots=8,
                                         keep=keep)
    full, present = run(None), run(1)
    for name, v in run(4).items():  # keeping all H is plain evaluation, bit for bit
        np.testing.assert_array_equal(v, full[name], err_msg=name)
    # written independently: the stateless act on observation windows, without the rows
    pol = lambda window, key: agents.act(one, tao.init_window(window[-1], hp.history), key, False, hp)
    want = jax.device_get(rollouts.episode_metrics(
        jax.jit(lambda k: rollouts.rollouts(env, params, pol, k, hp.history))(keys)))
    for name in ("goal", "collision", "timeout", "length"):
        np.testing.assert_array_equal(present[name][0], want[name], err_msg=name)
    np.testing.assert_allclose(present["return"][0], want["return"], rtol=1e-2, atol=1e-2)
    assert not np.allclose(present["return"], full["return"])  # the past mattered to this policy
    with pytest.raises(ValueError, match="keep must lie in"):
        run(5)


@pytest.mark.slow
def test_one_compiled_evaluation_serves_every_configuration_of_a_sweep():
    env, params = jaxnav.make("training", max_steps_in_episode=20)
    hp = agents.HParams(algorithm="td3", history=4, max_episode_steps=20, feature_sizes=(8,), head_sizes=(8,))
    stacked = jax.vmap(lambda k: policies.policy_params(agents.init(k, hp).params, hp))(
        jax.random.split(jax.random.PRNGKey(0), 2))
    keys = rollouts.episode_keys(0, 3)
    first = rollouts.evaluate(env, params, hp, stacked, keys, slots=3)
    compiled = rollouts._evaluate._cache_size()
    other = rollouts.evaluate(env, params, hp.replace(actor_lr=3e-4, tau=0.01, exploration_std=0.3), stacked, keys,
                              slots=3)
    assert rollouts._evaluate._cache_size() == compiled  # no new program for other learning rates or noise
    for name in first:
        np.testing.assert_array_equal(first[name], other[name])


@pytest.mark.slow
def test_eval_cli_end_to_end_and_bad_input(tmp_path):
    from jaxnav.cli import evaluate as eval_cli

    hp = agents.HParams(algorithm="td3")
    stacked = jax.vmap(lambda k: policies.policy_params(agents.init(k, hp).params, hp))(
        jax.random.split(jax.random.PRNGKey(0), 2))
    policies.save_policies(str(tmp_path / "pol" / "td3"), stacked, {}, "td3")
    out = tmp_path / "out"
    compiled = rollouts._evaluate._cache_size()
    assert eval_cli.main(["--episodes", "4", "--env", "static1", "dynamic", "--policies", str(tmp_path / "pol"),
                          "--out", str(out)]) == 0
    assert rollouts._evaluate._cache_size() == compiled + 1  # both scenarios share one program
    report = json.loads((out / "eval.json").read_text())
    res = report["results"]["static1-v0"]["td3"]  # a policy.json without a world is from v0
    assert len(res["per_seed"]["goal_rate"]) == 2
    assert "latency_ms" not in report  # timed by bench/latency.py
    for s in range(2):
        total = sum(res["per_seed"][m][s] for m in ("goal_rate", "collision_rate", "timeout_rate"))
        assert abs(total - 1.0) < 1e-9
    assert (out / "eval.csv").read_text().count("\n") == 7  # header + 2 scenarios x (2 seeds + the reference)
    assert set(res["per_seed"]) == set(statistics.METRICS + statistics.PLANNING_METRICS)
    ref = report["reference"]["dynamic-v0"]
    assert ref["blind_to_dynamic_obstacles"] and not report["reference"]["static1-v0"]["blind_to_dynamic_obstacles"]
    assert ref["summary"]["goal_rate"]["n"] == 4
    assert 0 <= ref["summary"]["goal_rate"]["low"] <= ref["summary"]["goal_rate"]["high"] <= 1
    assert report["planning"]["static1-v0"]["solvable_share"]["n"] == 4
    # The library function eval.py runs per scenario, called directly: the same figures.
    direct = evaluation.evaluate_scenario("static1-v0", {"td3": policies.load_policies(str(tmp_path / "pol" / "td3"))},
                                          seed=0, episodes=4, reference=False)
    assert "reference" not in direct
    assert direct["planning"]["solvable_share"] == report["planning"]["static1-v0"]["solvable_share"]
    for m in ("goal_rate", "collision_rate", "timeout_rate", "return"):
        assert direct["results"]["td3"]["per_seed"][m] == res["per_seed"][m], m
    with pytest.raises(ValueError, match="needs episodes"):
        evaluation.evaluate_scenario("static1-v0", {}, seed=0)
    assert eval_cli.main(["--episodes", "2", "--env", "static1", "--policies", str(tmp_path / "pol"), "--out",
                          str(tmp_path / "out2"), "--no-reference"]) == 0
    assert "reference" not in json.loads((tmp_path / "out2" / "eval.json").read_text())
    pol = str(tmp_path / "pol")
    # Several folders side by side; one trained with other settings is named by them. TD3 reads only
    # the last row, so the same parameters with a window of 1 fly the same episodes.
    policies.save_policies(str(tmp_path / "h1" / "td3"), stacked, {"history": 1}, "td3")
    assert eval_cli.main(["--episodes", "2", "--env", "static1", "--policies", pol, str(tmp_path / "h1" / "td3"),
                          "--out", str(tmp_path / "out3"), "--no-reference"]) == 0
    both = json.loads((tmp_path / "out3" / "eval.json").read_text())["results"]["static1-v0"]
    assert sorted(both) == ["td3", "td3 history=1"] and both["td3"]["per_seed"] == both["td3 history=1"]["per_seed"]
    policies.save_policies(str(tmp_path / "again" / "td3"), stacked, {}, "td3")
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
    import in_process

    bench = in_process.load("bench/latency.py")
    hp = agents.HParams(algorithm="td3", feature_sizes=(8,), head_sizes=(8,))
    params = policies.policy_params(agents.init(jax.random.PRNGKey(0), hp).params, hp)
    for stepwise in (True, False):
        assert 0 < bench.action_latency(hp, params, 2, repeats=3, stepwise=stepwise) < 1.0
