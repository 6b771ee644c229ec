"""Sweeps: a grid of continuous settings x seeds trained in one program equals the runs made one
by one, and its run folder, CSVs and policies are keyed by configuration."""
import csv
import json

import jax
import numpy as np
import pytest
from test_training import MACHINERY_ENV, TINY

from jaxnav.rl import agents, policies
from jaxnav.rl.experiment import Run, RunConfig, run

BASE = dict(algorithm="td3", seeds=2, episodes=2, eval_every=2, eval_episodes=2, env=MACHINERY_ENV)
GRID = {"actor_lr": [1e-4, 1e-3], "critic_lr": [1e-4, 1e-3]}
quiet = lambda *a, **k: None


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "run"
    config = RunConfig(**BASE, hp=TINY, sweep=GRID)
    return config, run(config, str(out), log=quiet), out


@pytest.fixture(scope="module")
def alone(swept, tmp_path_factory):
    """The grid's four configurations, each trained as a plain run of its own: [(ts, folder)]."""
    root = tmp_path_factory.mktemp("alone")
    return [(run(RunConfig(**BASE, hp={**TINY, **setting}), str(root / str(c)), log=quiet), root / str(c))
            for c, setting in enumerate(swept[0].settings())]


@pytest.mark.slow
def test_a_2x2_sweep_equals_the_four_runs_made_separately(swept, alone):
    config, ts, out = swept
    assert config.rows == 8 and [s["critic_lr"] for s in config.settings()] == [1e-4, 1e-3, 1e-4, 1e-3]
    metrics = _rows(out / "metrics.csv")
    for c, (setting, (alone, alone_dir)) in enumerate(zip(config.settings(), alone)):
        mine = jax.tree.map(lambda x: x[2 * c:2 * c + 2], ts)
        np.testing.assert_array_equal(mine.replay.t_count, alone.replay.t_count)  # same episodes flown
        jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6), mine.agent, alone.agent)
        got = [r for r in metrics if int(r["config"]) == c]
        want = _rows(alone_dir / "metrics.csv")
        assert len(got) == len(want) == 2
        for g, w in zip(got, want):
            assert float(g["actor_lr"]) == setting["actor_lr"] and float(g["critic_lr"]) == setting["critic_lr"]
            # Rates are exact; the return may differ in its last bits, as vmapped seeds do (XLA's
            # kernels for 8 rows and for 2 round a reduction differently).
            assert {k: g[k] for k in w if k != "return"} == {k: v for k, v in w.items() if k != "return"}
            np.testing.assert_allclose(float(g["return"]), float(w["return"]), rtol=1e-5)


@pytest.mark.slow
def test_a_sweep_of_one_value_is_the_plain_run_bit_for_bit(alone, tmp_path):
    plain, plain_dir = alone[0]  # the grid's first configuration has the paper's rates
    assert RunConfig(**BASE, hp=TINY).hparams() == RunConfig(
        **BASE, hp={**TINY, "actor_lr": 1e-4, "critic_lr": 1e-4}).hparams()
    one = run(RunConfig(**BASE, hp=TINY, sweep={"tau": [0.005]}), str(tmp_path / "one"), log=quiet)
    jax.tree.map(np.testing.assert_array_equal, plain, one)
    got, want = _rows(tmp_path / "one" / "metrics.csv"), _rows(plain_dir / "metrics.csv")
    assert [{k: r[k] for k in w} for r, w in zip(got, want)] == want
    assert all(r["config"] == "0" and float(r["tau"]) == 0.005 for r in got)
    assert "config" not in want[0]  # plain runs keep their format


@pytest.mark.slow
def test_sweep_folders_are_keyed_by_configuration_and_evaluated_per_configuration(swept, tmp_path):
    config, ts, out = swept
    listing = json.loads((out / "policy" / "sweep.json").read_text())
    labels = [c["label"] for c in listing["configs"]]
    assert labels == ["actor_lr=0.0001,critic_lr=0.0001", "actor_lr=0.0001,critic_lr=0.001",
                      "actor_lr=0.001,critic_lr=0.0001", "actor_lr=0.001,critic_lr=0.001"]
    for c, (name, setting) in enumerate(zip(labels, config.settings())):
        hp, params, meta = policies.load_policies(str(out / "policy" / name))
        assert (hp.actor_lr, hp.critic_lr) == (setting["actor_lr"], setting["critic_lr"]) and meta["sweep"] == setting
        jax.tree.map(lambda p, t: np.testing.assert_array_equal(p, t[2 * c:2 * c + 2]),
                     params["actor"], jax.device_get(ts.agent.params["actor"]))
    log = _rows(out / "train_log.csv")
    assert list(log[0])[:5] == ["episode", "config", "actor_lr", "critic_lr", "seed"] and len(log) == 8

    from jaxnav.cli import evaluate as eval_cli

    assert eval_cli.main(["--policies", str(out), "--episodes", "3", "--env", "training", "--out", str(tmp_path),
                          "--no-reference"]) == 0
    report = json.loads((tmp_path / "eval.json").read_text())
    assert sorted(report["results"]["training-v1"]) == sorted(f"td3 {name}" for name in labels)  # the policies' world
    rows = _rows(tmp_path / "eval.csv")
    assert len(rows) == 8 and {r["config"] for r in rows} == set(labels) and {r["algo"] for r in rows} == {"td3"}


@pytest.mark.slow
def test_resuming_a_sweep_refuses_another_grid(swept):
    config, _, out = swept
    other = RunConfig(**{**config.to_json(), "sweep": {"actor_lr": [1e-4, 1e-3]}})
    with pytest.raises(ValueError, match="differ: sweep"):
        run(other, str(out), resume=True, log=quiet)


def test_bad_sweeps_fail_clearly_naming_the_setting():
    cases = [({"history": [4, 8]}, "not a tunable setting of td3"),  # structure: one program per shape
             ({"alpha_lr": [1e-4]}, "not a tunable setting of td3"),  # SAC's, unused by TD3
             ({"actor_lr": []}, "non-empty list"),
             ({"actor_lr": [1e-4, 1e-4]}, "twice"),
             ({"gamma": [0.9, 1.5]}, r"gamma must be in \(0.0, 1.0\]"),
             ({"tau": ["a"]}, "must be numbers")]
    for sweep, message in cases:
        with pytest.raises(ValueError, match=message):
            RunConfig(**BASE, sweep=sweep).validate()
    with pytest.raises(ValueError, match="also set as a hyperparameter"):
        RunConfig(**BASE, hp={"actor_lr": 3e-4}, sweep={"actor_lr": [1e-4]}).validate()
    RunConfig(**{**BASE, "algorithm": "sac"},
              sweep={"alpha_lr": [1e-4, 3e-4], "target_entropy": [-2.0, -1.0]}).validate()
    # A setting whose default is None (target_entropy) becomes a leaf once swept; the run must
    # still build (it once failed here with "differs in a static field").
    sac = Run(RunConfig(**{**BASE, "algorithm": "sac"}, sweep={"target_entropy": [-2.0, -1.0]}))
    sac.initial_state()
    np.testing.assert_array_equal(np.asarray(sac.row_hp.target_entropy), [-2.0, -2.0, -1.0, -1.0])

    from jaxnav.cli import train

    for argv, message in ((["--sweep", "actor_lr"], "NAME=VALUE"), (["--sweep", "actor_lr=1e-4,x"], "numbers"),
                          (["--sweep", "tau=0.1", "tau=0.2"], "twice")):
        with pytest.raises(ValueError, match=message):
            train._parse_sweep(train.build_parser().parse_args(argv).sweep)
    assert train._parse_sweep(["actor-lr=1e-4,3e-4", "gamma=0.9"]) == {"actor_lr": [1e-4, 3e-4], "gamma": [0.9]}


def test_algo_all_checks_every_run_before_training_any(tmp_path):
    from jaxnav.cli import train

    # exploration_std is TD3's and TAO-TD3's, not SAC's: nothing may train before SAC's run refuses.
    assert train.main(["--algo", "all", "--sweep", "exploration_std=0.1,0.2", "--out", str(tmp_path / "r")]) == 2
    assert not (tmp_path / "r").exists()


def test_stacked_settings_vmap_and_must_share_their_structure():
    hp = agents.HParams(algorithm="td3")
    stacked = agents.stack_hparams([hp, hp.replace(actor_lr=3e-4)])
    assert stacked.actor_lr.shape == (2,) and stacked.history == hp.history
    np.testing.assert_allclose(jax.vmap(lambda h: h.actor_lr * h.gamma)(stacked), [0.99e-4, 2.97e-4], rtol=1e-6)
    assert jax.tree.leaves(hp) == [getattr(hp, n) for n in agents.TUNABLE if getattr(hp, n) is not None]
    with pytest.raises(ValueError, match="differ in static fields \\(history\\)"):
        agents.stack_hparams([hp, hp.replace(history=8)])
    with pytest.raises(ValueError, match="actor_lr must be in"):
        agents.HParams(actor_lr=np.array([1e-4, -1.0], np.float32))
    assert hash(hp) == hash(agents.HParams(algorithm="td3"))  # still a static argument for jit
