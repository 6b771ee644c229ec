"""Peer agents (rejax) trained on jaxnav in checkpointed chunks, and their policy files flown by
jaxnav alone: a resumed run equals the uninterrupted one, the learning curve counts every ended
episode, and an exported policy acts as rejax's own deterministic actor does."""
import csv
import dataclasses
import os

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav.env.worlds
from jaxnav.rl import peers

rejax = pytest.importorskip("rejax")

from jaxnav.rl import peer_training as pt  # noqa: E402  (needs rejax)

UPDATE = 256 * 128  # one PPO update of the committed settings


def tiny(agent="ppo", **kw):
    return pt.PeerConfig(agent=agent, seeds=2, total_steps=4 * UPDATE, log_every=UPDATE, chunk_logs=2,
                         budgets=(2 * UPDATE, 4 * UPDATE), **kw)


@pytest.fixture(scope="module")
def runner():
    return pt.Runner(tiny())


@pytest.fixture(scope="module")
def uninterrupted(runner, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("whole"))
    return out, pt.train(tiny(), out, log=lambda *_: None, runner=runner)


@pytest.mark.slow
def test_a_resumed_run_equals_the_uninterrupted_one(runner, uninterrupted, tmp_path):
    out, whole = uninterrupted
    pt.train(tiny(), str(tmp_path), log=lambda *_: None, until=2 * UPDATE, runner=runner)  # one chunk
    # the next chunk's rows are written before its checkpoint; a stop between the two leaves them
    with open(tmp_path / "curve.csv", "a") as f:
        f.write(f"0,{3 * UPDATE},1,0.5,0.5,0.0,1.0,1.0\n")
    with open(tmp_path / "chunks.csv", "a") as f:
        f.write(f"{4 * UPDATE},1.0,1,99999.0\n")
    resumed = pt.train(tiny(), str(tmp_path), log=lambda *_: None, runner=runner)
    # rejax makes a new state class per init, so the trees' leaves are compared, bit for bit
    chex.assert_trees_all_equal(jax.tree.leaves(whole), jax.tree.leaves(resumed))
    with open(os.path.join(out, "curve.csv")) as f, open(tmp_path / "curve.csv") as g:
        assert f.read() == g.read()
    assert sorted(p for p in os.listdir(tmp_path) if p.startswith("policy_")) == ["policy_131072", "policy_65536"]
    with pytest.raises(ValueError, match=r"at 131,072 steps per seed, past until \(65,536\)"):
        pt.train(tiny(), out, log=lambda *_: None, until=2 * UPDATE, runner=runner)


@pytest.mark.slow
def test_checkpointing_every_row_changes_no_result(uninterrupted, tmp_path):
    # ppo_tao's committed run checkpoints every row (pt.RUNS): the same run in other chunks
    out, whole = uninterrupted
    rowwise = dataclasses.replace(tiny(), chunk_logs=1)
    ts = pt.train(rowwise, str(tmp_path), log=lambda *_: None)
    chex.assert_trees_all_equal(jax.tree.leaves(whole), jax.tree.leaves(ts))
    with open(os.path.join(out, "curve.csv")) as f, open(tmp_path / "curve.csv") as g:
        assert sorted(f) == sorted(g)  # the same rows; each chunk writes its rows seed by seed
    with open(tmp_path / "chunks.csv") as f:
        assert len(f.readlines()) == 1 + 4  # four chunks of one row each


@pytest.mark.slow
def test_the_curve_counts_every_ended_episode(uninterrupted):
    out, whole = uninterrupted
    with open(os.path.join(out, "curve.csv")) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 4 and sorted({int(r["env_steps"]) for r in rows}) == [UPDATE * k for k in (1, 2, 3, 4)]
    totals = jax.device_get(whole.env_state.totals)
    for s in range(2):
        mine = [r for r in rows if int(r["seed"]) == s]
        assert sum(int(r["episodes"]) for r in mine) == int(np.asarray(totals.episodes)[s].sum())
        goals = sum(float(r["goal_rate"]) * int(r["episodes"]) for r in mine)
        assert goals == pytest.approx(float(np.asarray(totals.goals)[s].sum()))
        # `return` and `length` are per-episode means over the row's episodes
        for column, total in (("length", totals.length_sum), ("return", totals.return_sum)):
            summed = sum(float(r[column]) * int(r["episodes"]) for r in mine if int(r["episodes"]))
            assert summed == pytest.approx(float(np.asarray(total)[s].sum()), rel=1e-5)
        for r in mine:
            assert float(r["goal_rate"]) + float(r["collision_rate"]) + float(r["timeout_rate"]) == pytest.approx(1.0)


@pytest.mark.slow
def test_an_exported_policy_acts_as_rejaxs_deterministic_actor(runner, uninterrupted):
    out, whole = uninterrupted
    spec, stacked, meta = peers.load_policies(os.path.join(out, "policy_131072"))
    assert meta["env_steps"] == 4 * UPDATE and spec.history == 1 and spec.normalize
    obs = jax.random.uniform(jax.random.PRNGKey(3), (7, 23))
    one = jax.tree.map(lambda x: x[1], stacked)
    ours = jax.vmap(lambda o: peers.policy_fn(spec, one).act(o[None], jax.random.PRNGKey(0)))(obs)
    ts = jax.tree.map(lambda x: x[1], whole)
    algo = runner.algo
    normed = algo.normalize_obs(ts.obs_rms_state, obs)
    mean = algo.actor.apply(ts.actor_ts.params, normed, method="_action_dist").mean()
    np.testing.assert_allclose(np.asarray(ours), np.clip(np.asarray(mean), -1, 1), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("agent", list(pt.AGENTS))
def test_every_agent_has_a_committed_run_that_chunks(agent):
    config = pt.PeerConfig.for_agent(agent)  # __post_init__ checks the chunking against the agent's update
    if agent in pt.OFF_POLICY:
        assert (config.total_steps, config.chunk_steps, config.budgets) == (2**20, 2**17, (2**20,))
        assert config.update_steps == (32 if agent == "rejax_td3" else 16)  # TD3: two steps of 16 envs
    else:
        assert config.budgets == (5_242_880, 20_971_520, 52_428_800) and config.total_steps == 52_428_800
        assert config.chunk_steps == (524_288 if agent == "ppo_tao" else 2_621_440)


@pytest.mark.slow
@pytest.mark.parametrize("agent", pt.OFF_POLICY)
def test_an_exported_sac_or_td3_policy_acts_as_rejaxs_actor(agent, tmp_path, monkeypatch):
    # Past the replay fill, so that the actor and the normalisation have moved from init; the fill
    # is cut from the runs' 10,000 steps to 1,024 (each env step of v2 costs a planned reset).
    monkeypatch.setitem(pt.SETTINGS[agent], "fill_buffer", 1024)
    steps = 96 * 16
    config = pt.PeerConfig.for_agent(agent, seeds=2, total_steps=steps, log_every=steps, chunk_logs=1, budgets=(steps,))
    runner = pt.Runner(config)
    ts = pt.train(config, str(tmp_path), log=lambda *_: None, runner=runner)
    spec, stacked, meta = peers.load_policies(str(tmp_path / f"policy_{steps}"))
    assert meta["env_steps"] == steps and spec.network == pt.AGENTS[agent][1] and spec.hidden == (256, 256)
    kernels = [x.shape for x in jax.tree.leaves(stacked["actor"]) if x.ndim == 3]  # (seeds, in, out)
    assert (2, 23, 256) in kernels and sorted({k[2] for k in kernels}) == [2, 256]
    obs = jax.random.uniform(jax.random.PRNGKey(3), (7, 23), minval=0.0, maxval=2.0)
    algo = runner.algo
    for seed in range(2):
        one, state = (jax.tree.map(lambda x: x[seed], t) for t in (stacked, ts))
        ours = jax.vmap(lambda o: peers.policy_fn(spec, one).act(o[None], jax.random.PRNGKey(0)))(obs)
        normed = algo.normalize_obs(state.obs_rms_state, obs)
        if agent == "rejax_sac":  # the deterministic action: the squashed mean (action box [-1, 1])
            theirs = jnp.tanh(algo.actor.apply(state.actor_ts.params, normed, method="_action_dist").mean())
        else:
            theirs = algo.actor.apply(state.actor_ts.params, normed)
        np.testing.assert_allclose(np.asarray(ours), np.asarray(theirs), rtol=1e-5, atol=1e-6)
    init = runner.init()  # the same seeds' states before training: every seed's actor has moved
    for before, after in zip(jax.tree.leaves(init.actor_ts.params), jax.tree.leaves(ts.actor_ts.params)):
        if before.ndim == 3:
            assert all(not np.allclose(before[s], after[s]) for s in range(2))


def test_peer_config_refuses_what_it_cannot_chunk():
    with pytest.raises(ValueError, match="agent must be one of"):
        pt.PeerConfig(agent="dqn")
    with pytest.raises(ValueError, match="multiple of log_every x chunk_logs"):
        pt.PeerConfig(total_steps=3 * UPDATE, log_every=UPDATE, chunk_logs=2, budgets=())
    with pytest.raises(ValueError, match="budgets"):
        pt.PeerConfig(total_steps=4 * UPDATE, log_every=UPDATE, chunk_logs=2, budgets=(3 * UPDATE,))
    with pytest.raises(ValueError, match="one update's steps"):
        pt.PeerConfig(total_steps=4 * 1000, log_every=1000, chunk_logs=2, budgets=())
    with pytest.raises(ValueError, match=r"one update's steps \(32\)"):  # rejax's TD3 steps 2 x 16 envs at a time
        pt.PeerConfig.for_agent("rejax_td3", total_steps=4 * 48, log_every=48, chunk_logs=2, budgets=())


@pytest.mark.parametrize("until", [UPDATE, 6 * UPDATE, 0, -2 * UPDATE])
def test_train_refuses_to_stop_between_chunks_or_past_the_run(until, tmp_path):
    with pytest.raises(ValueError, match=r"until must be a multiple of 65,536 steps in \(0, total_steps = 131,072\]"):
        pt.train(tiny(), str(tmp_path), until=until)
    assert not os.listdir(tmp_path)  # refused before anything was written


def test_peer_spec_refuses_an_unknown_network():
    with pytest.raises(ValueError, match="network must be one of"):
        peers.PeerSpec("ppo", "lstm", (64,), "swish", 1, True)
    with pytest.raises(ValueError, match="history must be"):
        peers.PeerSpec("ppo", "gaussian_mlp", (64,), "swish", 0, True)
    with pytest.raises(ValueError, match="algorithm must be one of"):  # eval.py would skip it unflown
        peers.PeerSpec("dqn", "gaussian_mlp", (64,), "swish", 1, True)
    for hidden in [(), (64, 0), (64.0,)]:
        with pytest.raises(ValueError, match="hidden must be one or more layer sizes"):
            peers.PeerSpec("ppo", "gaussian_mlp", hidden, "swish", 1, True)
    with pytest.raises(ValueError, match="activation is TAO-TD3's, leaky_relu"):  # Backbone fixes it
        peers.PeerSpec("ppo_tao", "tao_gaussian", (128, 64), "tanh", 20, True, lstm_size=64)


def test_the_flown_peers_are_the_trained_ones():
    assert set(peers.ALGORITHMS) == set(pt.AGENTS)
    assert {pt.AGENTS[a][1] for a in pt.AGENTS} == set(peers.NETWORKS)


def _rewrite_spec(folder, **changes):
    import json
    with open(folder / "policy.json") as f:
        meta = json.load(f)
    with open(folder / "policy.json", "w") as f:
        json.dump({**meta, **changes}, f)


@pytest.mark.skipif(not os.path.isdir(os.path.join(os.path.dirname(__file__), "..", "results", "policies",
                                                   "v2_peers")), reason="needs the committed results/")
def test_a_policy_file_whose_params_are_another_network_is_refused(tmp_path):
    import shutil
    shipped = os.path.join(os.path.dirname(__file__), "..", "results", "policies", "v2_peers")
    for name, changes, what in [
        ("ppo-training-v2", {"hidden": [64]}, "layers"),  # Dense_1 would be skipped unflown
        ("ppo-training-v2", {"hidden": [64, 32]}, "hidden"),
        ("ppo-training-v2", {"history": 20}, "obs_mean"),  # reads 20 rows, was trained on one
        ("ppo_window-training-v2", {"history": 1}, "obs_mean"),
        ("ppo-training-v2", {"network": "deterministic_mlp", "algorithm": "rejax_td3"}, "not a deterministic_mlp"),
    ]:
        folder = tmp_path / f"{name}-{what}"
        shutil.copytree(os.path.join(shipped, name, "policy_5242880"), folder)
        peers.load_policies(str(folder))  # as shipped: loads
        _rewrite_spec(folder, **changes)
        with pytest.raises(ValueError, match=what):
            peers.load_policies(str(folder))


def test_peer_config_names_its_world_and_refuses_what_it_would_ignore():
    assert pt.PeerConfig(env="training").env == f"training-{jaxnav.env.worlds.LATEST}"  # policy files name it
    with pytest.raises(ValueError, match="history is the window of ppo_window and ppo_tao"):
        pt.PeerConfig(agent="ppo", history=5)
    assert pt.PeerConfig(agent="ppo_window", history=5).window == 5
    with pytest.raises(ValueError, match=r"total_steps must be below 2\^31"):
        pt.PeerConfig(total_steps=2**31, budgets=())


def test_a_run_ends_with_a_policy_at_its_steps():
    config = pt.run_config("ppo", "dynamic-v2", 4, steps=10_485_760)
    assert config.budgets == (5_242_880, 10_485_760) and config.total_steps == 10_485_760 and config.seeds == 4
    assert pt.run_config("rejax_sac").budgets == (2**20,) and pt.run_config("ppo") == pt.PeerConfig.for_agent("ppo")


def test_a_folder_of_another_run_or_another_runner_is_refused(runner, tmp_path):
    import json
    with pytest.raises(ValueError, match="runner is for"):
        pt.train(dataclasses.replace(tiny(), seed=1), str(tmp_path), runner=runner)
    record = {"config": dataclasses.asdict(tiny()), "rejax_settings": {**pt.rejax_settings(runner.algo),
                                                                       "learning_rate": 1e-3},
              "changed_from_rejax_defaults": tiny().settings()}
    with open(tmp_path / "config.json", "w") as f:
        json.dump(record, f)
    with pytest.raises(ValueError, match="holds a run of another rejax_settings"):
        pt.train(tiny(), str(tmp_path), runner=runner)
    assert os.listdir(tmp_path) == ["config.json"]


def test_non_finite_parameters_are_refused_naming_the_steps_and_the_seed():
    from types import SimpleNamespace
    fine = SimpleNamespace(params={"w": np.ones((2, 3))})  # (seeds, ...)
    pt._check_finite(SimpleNamespace(actor_ts=fine, critic_ts=fine), 7)
    nan = SimpleNamespace(params={"w": np.array([[1.0, 2.0], [1.0, np.nan]])})
    with pytest.raises(FloatingPointError, match=r"after 7 steps per seed, seed\(s\) 1;"):
        pt._check_finite(SimpleNamespace(actor_ts=fine, critic_ts=nan), 7)


def test_a_window_policy_reads_the_whole_window_and_a_plain_one_the_last_row(tmp_path):
    key = jax.random.PRNGKey(0)
    actor = {"params": {"features": {"Dense_0": {"kernel": jax.random.normal(key, (3 * 4, 8)), "bias": jnp.zeros(8)}},
                        "action_mean": {"kernel": jax.random.normal(key, (8, 2)), "bias": jnp.zeros(2)},
                        "action_log_std": jnp.zeros(2)}}
    spec = peers.PeerSpec("ppo_window", "gaussian_mlp", (8,), "swish", 3, True)
    params = {"actor": actor, "obs_mean": jnp.full((3, 4), 0.5), "obs_var": jnp.full((3, 4), 4.0)}
    window = jax.random.uniform(key, (3, 4))
    x = ((window - 0.5) / jnp.sqrt(4.0 + 1e-8)).reshape(-1)
    want = jnp.clip(jax.nn.swish(x @ actor["params"]["features"]["Dense_0"]["kernel"])
                    @ actor["params"]["action_mean"]["kernel"], -1, 1)
    np.testing.assert_allclose(peers.policy_fn(spec, params).act(window, key), want, rtol=1e-6)
    peers.save_policies(str(tmp_path), spec, jax.tree.map(lambda x: x[None], params))
    spec2, stacked, _ = peers.load_policies(str(tmp_path))
    assert spec2 == spec and stacked["obs_mean"].shape == (1, 3, 4)
    with pytest.raises(FileNotFoundError, match="not a peer policy folder"):
        peers.load_policies(str(tmp_path / "nothing"))


@pytest.mark.slow
def test_ppo_with_the_tao_encoder_trains_and_its_file_acts_as_its_module(tmp_path):
    config = pt.PeerConfig(agent="ppo_tao", seeds=1, history=4, total_steps=4 * UPDATE, log_every=UPDATE,
                           chunk_logs=2, budgets=())
    algo = pt.make_algo(config)
    assert isinstance(algo.actor, pt.TaoGaussianPolicy) and isinstance(algo.critic, pt.TaoValue)
    small = algo.replace(num_envs=8, num_steps=16, num_minibatches=2, num_epochs=1, total_timesteps=256, eval_freq=256)
    ts, _ = jax.jit(small.train)(jax.random.PRNGKey(0))
    init = small.init_state(jax.random.PRNGKey(0))
    moved = [not np.allclose(a, b) for a, b in zip(jax.tree.leaves(init.actor_ts.params),
                                                   jax.tree.leaves(ts.actor_ts.params))]
    assert any(moved) and int(ts.global_step) == 256
    stacked = jax.tree.map(lambda x: x[None], ts)
    pt.export(str(tmp_path), config, stacked, 256)
    spec, params, _ = peers.load_policies(str(tmp_path))
    assert spec.network == "tao_gaussian" and spec.lstm_size == 64 and spec.history == 4
    window = jax.random.uniform(jax.random.PRNGKey(2), (4, 23))
    ours = peers.policy_fn(spec, jax.tree.map(lambda x: x[0], params)).act(window, jax.random.PRNGKey(0))
    normed = small.normalize_obs(ts.obs_rms_state, window)
    mean = small.actor.apply(ts.actor_ts.params, normed[None], method="_mean")[0]
    np.testing.assert_allclose(np.asarray(ours), np.clip(np.asarray(mean), -1, 1), rtol=1e-5, atol=1e-6)


SHIPPED = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "results", "policies", "v2_peers")


@pytest.mark.skipif(not os.path.isdir(SHIPPED), reason="needs the committed results/ (a git clone, not the sdist)")
def test_eval_flies_a_shipped_peer_policy_without_rejax(tmp_path):
    import subprocess
    import sys

    code = ("import sys; sys.modules['rejax'] = None\n"  # `import rejax` now raises ImportError
            "from jaxnav.cli import evaluate\n"
            f"sys.exit(evaluate.main(['--episodes', '3', '--env', 'training-v2', '--algos', 'ppo', '--no-reference', "
            f"'--policies', {os.path.join(SHIPPED, 'ppo-training-v2')!r}, '--out', {str(tmp_path)!r}]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "ppo steps=5242880" in out.stdout and (tmp_path / "eval.json").exists()


@pytest.mark.parametrize("agent", ["rejax_sac", "rejax_td3"])
def test_rejax_sac_and_td3_get_their_stated_widths(agent):
    # rejax 0.1.3's SAC ignores agent_kwargs' widths (a policy file would name widths its params
    # do not have) and its TD3 refuses them: make_algo sets them on the modules.
    algo = pt.make_algo(pt.PeerConfig(agent=agent, seeds=2, total_steps=768 * 16, log_every=384 * 16, chunk_logs=1,
                                      budgets=(768 * 16,)))
    widths = tuple(pt.SETTINGS[agent]["agent_kwargs"]["hidden_layer_sizes"])
    assert widths == (256, 256)
    assert algo.actor.hidden_layer_sizes == algo.critic.hidden_layer_sizes == widths
    assert algo.actor.activation is algo.critic.activation is jax.nn.relu
