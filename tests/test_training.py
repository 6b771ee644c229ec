"""Training loop: vmapped seeds equal single seeds, interrupted runs resume exactly, sane short runs,
clear errors. The chunking of a run is in test_chunks.py, seeds over two devices in test_sharded.py."""
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.rl import agents, training
from jaxnav.rl.experiment import Run, RunConfig, run

TINY = dict(feature_sizes=(16, 16), lstm_size=8, head_sizes=(32, 32), history=4, batch_size=16,
            replay_capacity=2000)
# The run machinery (chunks, checkpoints, resumes, sweeps, devices, processes) does not depend on
# the world, and v1's programs compile faster than v2's: a TINY TD3 run takes 37 s against 52 s
# from cold (medians of 2, 2026-12-22, 2-core AMD EPYC beside a training run, LLVM level 0). Its
# tests run on v1; world v2's training is tested by the short runs below and by test_tour.
MACHINERY_ENV = "training-v1"


@pytest.fixture(scope="module")
def td3_runner():
    """The compiled programs of a 2-seed TINY TD3 run, evaluated every 2 episodes on 2 maps: the
    number of episodes and the chunk size do not enter them, so the runs below share one `Run`."""
    return Run(RunConfig(algorithm="td3", seeds=2, episodes=2, eval_every=2, eval_episodes=2, hp=TINY,
                         env=MACHINERY_ENV))


def tiny_trainer(algo):
    env, params = jaxnav.make("training", max_steps_in_episode=60)
    hp = agents.HParams(algorithm=algo, max_episode_steps=60, **TINY)
    return training.make_train(hp, env, params, eval_episodes=4)


@pytest.mark.slow
@pytest.mark.parametrize("algo", agents.PAPER_ALGORITHMS)  # td3_stacked: the loop is TD3's (its probe is test_agents')
def test_short_vmapped_runs_are_finite_sane_and_equal_single_seeds(algo):
    tr = tiny_trainer(algo)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    ts, log = jax.jit(jax.vmap(tr.train_chunk, in_axes=(0, None)), static_argnums=1)(jax.vmap(tr.init)(keys), 4)
    for name, value in log.items():
        assert np.all(np.isfinite(np.asarray(value, float))), name
    lengths = np.asarray(log["length"])
    assert np.all((lengths >= 1) & (lengths <= 60)) and int(ts.episode[0]) == 4
    assert np.any(np.asarray(log["critic_loss"]) != 0)  # updates ran
    ev = jax.jit(jax.vmap(tr.evaluate))(ts.agent.params, jax.random.split(jax.random.PRNGKey(2), 3))
    np.testing.assert_allclose(ev["goal_rate"] + ev["collision_rate"] + ev["timeout_rate"], 1.0, atol=1e-6)
    if algo == "tao_td3":  # the seed axis changes nothing: seed 1 trained alone gives the same
        ts_1, log_1 = jax.jit(tr.train_chunk, static_argnums=1)(tr.init(keys[1]), 4)
        np.testing.assert_array_equal(lengths[1], log_1["length"])
        jax.tree.map(lambda b, s: np.testing.assert_allclose(b[1], s, rtol=1e-4, atol=1e-5),
                     ts.agent.params, ts_1.agent.params)


@pytest.mark.slow
def test_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path, td3_runner):
    config = RunConfig(algorithm="td3", seeds=2, episodes=4, eval_every=2, eval_episodes=2, hp=TINY, env=MACHINERY_ENV)
    runner = td3_runner
    quiet = lambda *a, **k: None
    full = run(config, str(tmp_path / "full"), log=quiet, runner=runner)
    half = RunConfig(**{**config.to_json(), "episodes": 2})
    run(half, str(tmp_path / "split"), log=quiet, runner=runner)
    # Simulate a stop between logging a chunk and swapping in its checkpoint: a logged row the
    # checkpoint never saw, and only the old checkpoint left. Resuming must forget the row.
    with open(tmp_path / "split" / "metrics.csv", "a") as f:
        f.write("3,0,0.5,0.5,1.0,0.0\n")
    os.rename(tmp_path / "split" / "checkpoint", tmp_path / "split" / "checkpoint.old")
    resumed = run(config, str(tmp_path / "split"), resume=True, log=quiet, runner=runner)
    jax.tree.map(np.testing.assert_array_equal, full.agent.params, resumed.agent.params)
    jax.tree.map(np.testing.assert_array_equal, full.replay, resumed.replay)
    rows = open(tmp_path / "split" / "metrics.csv").read().splitlines()
    assert rows == open(tmp_path / "full" / "metrics.csv").read().splitlines()
    assert os.path.exists(tmp_path / "split" / "policy" / "params.msgpack")
    from jaxnav.rl import policies
    hp, params, meta = policies.load_policies(str(tmp_path / "split" / "policy"))
    assert hp == config.hparams() and meta["episodes"] == 4
    jax.tree.map(np.testing.assert_array_equal, params["actor"], full.agent.params["actor"])


@pytest.mark.slow
def test_resume_before_the_first_checkpoint_starts_afresh_and_still_checks_settings(tmp_path, td3_runner):
    """A requeued job repeats its command, --resume included, whenever it was stopped."""
    config = RunConfig(algorithm="td3", seeds=2, episodes=2, eval_every=2, eval_episodes=2, hp=TINY, env=MACHINERY_ENV)
    runner = td3_runner
    quiet = lambda *a, **k: None
    full = run(config, str(tmp_path / "full"), log=quiet, runner=runner)
    lines = []
    # Stopped after config.json and a logged row but before the first checkpoint (the row was cut short).
    (tmp_path / "early").mkdir()
    (tmp_path / "early" / "config.json").write_text(json.dumps(config.to_json()))
    (tmp_path / "early" / "metrics.csv").write_text("episode,seed,goal_rate\n2,0,0.")
    again = run(config, str(tmp_path / "early"), resume=True, log=lambda m, **k: lines.append(m), runner=runner)
    assert "no checkpoint yet, starting at episode 0" in lines[0]
    jax.tree.map(np.testing.assert_array_equal, full.agent.params, again.agent.params)
    assert (tmp_path / "early" / "metrics.csv").read_text() == (tmp_path / "full" / "metrics.csv").read_text()
    # Nothing there at all: the same command starts the run.
    run(config, str(tmp_path / "empty"), resume=True, log=quiet, runner=runner)
    assert (tmp_path / "empty" / "policy" / "policy.json").exists()
    other = RunConfig(**{**config.to_json(), "seed": 1})
    with pytest.raises(ValueError, match="differ: seed"):
        run(other, str(tmp_path / "early"), resume=True, log=quiet)


def test_runs_name_their_world_and_old_run_folders_are_v0():
    assert RunConfig().env == "training-v2" and RunConfig().world == "v2"
    assert RunConfig(env="static3-v0").world == "v0"
    old = RunConfig.from_json({"algorithm": "td3", "seeds": 2, "episodes": 4, "env": "training", "hp": {}})
    assert old.env == "training-v0"  # config.json written before world versions


def test_bad_run_settings_fail_clearly(tmp_path):
    with pytest.raises(ValueError, match="algorithm"):
        RunConfig(algorithm="ppo").validate()
    with pytest.raises(ValueError, match="episodes"):
        RunConfig(episodes=0).validate()
    with pytest.raises(ValueError, match="unknown scenario"):
        RunConfig(env="moon").validate()
    with pytest.raises(ValueError, match="batch_size"):
        RunConfig(hp={"batch_size": 100, "replay_capacity": 50}).validate()
    (tmp_path / "orphan" / "checkpoint").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="no config.json"):
        run(RunConfig(), str(tmp_path / "orphan"), resume=True)


def test_cli_errors_exit_nonzero_without_overwriting(tmp_path):
    from jaxnav.cli import train

    out = tmp_path / "r"
    out.mkdir()
    (out / "config.json").write_text('{"algorithm": "sac"}')
    assert train.main(["--out", str(out), "--resume", "--seeds", "1"]) == 2
    assert (out / "config.json").read_text() == '{"algorithm": "sac"}'
    assert train.main(["--out", str(tmp_path / "h"), "--history", "0"]) == 2
    # Flags of settings whose default is None parse to their real type.
    args = train.build_parser().parse_args(["--replay-extra-slots", "100", "--target-entropy", "-1.5"])
    assert args.hp_replay_extra_slots == 100 and isinstance(args.hp_replay_extra_slots, int)
    assert args.hp_target_entropy == -1.5


def test_cli_help_shows_every_hyperparameter_with_its_default():
    import dataclasses

    from jaxnav.cli import train

    text = " ".join(train.build_parser().format_help().split())
    for field in dataclasses.fields(agents.HParams):
        if field.name in train._SKIP:
            continue
        flag = "--" + field.name.replace("_", "-")
        assert f"{flag} " in text, flag
        assert f"default: {field.default}" in text, field.name
    assert "(paper: 20); default: 20" in text  # --history
    assert "(default: None)" not in text


@pytest.mark.slow
def test_cli_uses_one_host_device_per_core_unless_xla_flags_are_set():
    import subprocess
    import sys

    probe = "import os, jaxnav.cli.train, jax; print(jax.local_device_count(), os.cpu_count())"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    got, cores = subprocess.run([sys.executable, "-c", probe], cwd=root, env=env, capture_output=True,
                                text=True, check=True).stdout.split()[-2:]
    assert got == cores
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=1"
    out = subprocess.run([sys.executable, "-c", probe], cwd=root, env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split()[-2] == "1"  # the user's own XLA_FLAGS win


@pytest.mark.slow
def test_nan_loss_stops_the_run_naming_episode_and_seed_and_keeps_last_good_checkpoint(tmp_path, td3_runner,
                                                                                       monkeypatch):
    from jaxnav.rl.experiment import load_checkpoint

    config = RunConfig(algorithm="td3", seeds=2, episodes=6, eval_every=2, chunk_episodes=2, eval_episodes=2, hp=TINY,
                       env=MACHINERY_ENV)
    runner = td3_runner
    real_chunk, calls = runner.train_and_evaluate, []

    def chunk_with_nan_in_second(ts, first, blocks, block):  # a loss going NaN in episode 4 (2nd of chunk 2), seed 1
        ts, log, ev = real_chunk(ts, first, blocks, block)
        calls.append(first)
        if len(calls) == 2:
            log = {**log, "critic_loss": log["critic_loss"].at[1, 1].set(jnp.nan)}
        return ts, log, ev

    monkeypatch.setattr(runner, "train_and_evaluate", chunk_with_nan_in_second)
    with pytest.raises(FloatingPointError, match="critic_loss is not finite at episode 4, seed 1"):
        run(config, str(tmp_path), log=lambda *a, **k: None, runner=runner)
    assert not os.path.exists(tmp_path / "policy")
    saved = load_checkpoint(str(tmp_path), runner.initial_state())
    assert int(saved.episode[0]) == 2  # the last good chunk's checkpoint, not the poisoned one
    assert open(tmp_path / "metrics.csv").read().count("\n") == 1 + 2  # header + 2 seeds at episode 2


def test_runs_share_programs_exactly_when_their_static_structure_matches():
    """`experiment.programs_for`: runs that differ only in tunable settings, episodes or seed share
    one set of compiled programs; a static setting, the scenario, the evaluation size or the seed
    count gives programs of their own (building a Run traces nothing, so this compiles nothing)."""
    base = dict(algorithm="td3", seeds=2, episodes=2, eval_every=2, eval_episodes=2, hp=TINY, env=MACHINERY_ENV)
    first = Run(RunConfig(**base))
    same = [RunConfig(**{**base, "hp": {**TINY, "actor_lr": 1e-3}}), RunConfig(**{**base, "episodes": 4}),
            RunConfig(**{**base, "seed": 7})]
    assert all(Run(c).programs is first.programs for c in same)
    other = [RunConfig(**{**base, "hp": {**TINY, "head_sizes": (16, 16)}}), RunConfig(**{**base, "env": "static1-v1"}),
             RunConfig(**{**base, "eval_episodes": 3}), RunConfig(**{**base, "seeds": 4}),
             RunConfig(**{**base, "algorithm": "sac"})]
    assert all(Run(c).programs is not first.programs for c in other)
    # the progress reporter belongs to the shared programs: the run that calls sets it
    runs = Run(RunConfig(**base)), Run(RunConfig(**{**base, "seed": 7}))
    runs[0].progress = print
    assert runs[1].progress is print
    runs[1].progress = None
