"""Levels: reset = reset_to_level(sample_level), level files and their checks, evaluation on saved levels."""
import json
import os

import in_process
import jax
import numpy as np
import pytest

import jaxnav
from jaxnav.env import levels
from jaxnav.env.navenv import NavEnv
from jaxnav.rl import agents, policies, rollouts

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    env, params = jaxnav.make("dynamic-v1")
    lv = rollouts.episode_levels(env, params, rollouts.episode_keys(3, 5))  # the program of the test below
    path = str(tmp_path_factory.mktemp("levels") / "dynamic-v1.npz")
    levels.save(path, lv, levels.meta_for(env, "dynamic-v1", seed=3))
    return env, params, lv, path


def test_reset_is_reset_to_level_of_sample_level_bit_for_bit(saved):
    """Sampled and reset in separate programs, the reset is bit for bit the one-program reset
    (v0's resets are pinned by tests/test_worlds.py, through the same two halves)."""
    env, params, lv, _ = saved  # rollouts.episode_levels: sample_level of each key's reset half
    reset_keys = jax.vmap(lambda k: jax.random.split(k)[0])(rollouts.episode_keys(3, 5))
    want = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(reset_keys, params)
    got = jax.jit(jax.vmap(env.reset_to_level, in_axes=(0, None)))(lv, params)
    jax.tree.map(np.testing.assert_array_equal, got, want)
    assert isinstance(lv, levels.Level) and lv.shapes.shape == (5, env.max_obstacles, env.max_vertices, 2)
    assert lv.noise_key.dtype == np.uint32 and lv.dynamic.sum() > 0


def test_save_and_load_round_trip(saved):
    env, params, lv, path = saved
    got, meta = levels.load(path, env=env, scenario="dynamic")  # a bare name means the file's world
    jax.tree.map(np.testing.assert_array_equal, got, lv)
    assert meta == {"format": levels.FORMAT_VERSION, "world": "v1", "scenario": "dynamic-v1", "seed": 3, "levels": 5,
                    "env": {"num_beams": 180, "beam_groups": 20, "max_obstacles": 12, "max_vertices": 16,
                            "placement_tries": 16}}
    assert levels.num_levels(levels.take(got, slice(1, 3))) == 2


@pytest.mark.skipif(not os.path.isdir(os.path.join(ROOT, "results")),
                    reason="needs the committed results/ (a git clone, not the sdist)")
def test_committed_benchmark_levels_are_seed_0_of_every_v1_scenario(saved):
    env, params, _, _ = saved
    for name in jaxnav.scenario_names("v1"):
        lv, meta = levels.load(os.path.join(ROOT, "results", "levels", f"{name}.npz"), env=env, scenario=name)
        assert levels.num_levels(lv) == 1000 and meta["seed"] == 0, name
    # They are today's generator's levels (the first five, sampled here in a smaller batch: equal to rounding).
    first = levels.take(lv, slice(0, 5))
    want = rollouts.episode_levels(env, jaxnav.make(name)[1], rollouts.episode_keys(0, 5))
    for field in ("num_vertices", "active", "dynamic", "noise_key"):
        np.testing.assert_array_equal(getattr(first, field), getattr(want, field))
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, atol=1e-5), first, want)



def test_save_levels_band_keeps_the_first_solvable_levels_in_the_band(tmp_path, capsys):
    """--band LO HI: the first N of the seed's episode levels that are solvable with LO <= l-hat <= HI,
    in episode order, drawn in batches; the meta records the filter."""
    from jaxnav.env import level_plans

    save_levels = in_process.load("scripts/save_levels.py")
    out, lo, hi = str(tmp_path / "band.npz"), 3.0, 6.0
    assert save_levels.main(["--env", "static3-v2", "--episodes", "3", "--seed", "1", "--band", str(lo), str(hi),
                             "--batch", "4", "--out", out]) == 0
    env, params = jaxnav.make("static3-v2")
    lv, meta = levels.load(out, env=env, scenario="static3-v2")
    band = meta["filter"]
    assert meta["seed"] == 1 and meta["levels"] == 3 and band["band"] == [lo, hi] and "--band 3 6" in meta["command"]
    idx = np.array(band["episode_indices"])
    assert len(idx) == 3 and np.all(np.diff(idx) > 0) and band["candidates"] % 4 == 0 and band["candidates"] > idx[-1]
    assert 3 <= band["in_band"] <= band["candidates"] and band["acceptance"] == band["in_band"] / band["candidates"]
    assert "plan_levels" in band["method"]
    plans = level_plans.plan_levels(params, lv)
    assert plans["solvable"].all() and np.all((plans["shortest"] >= lo) & (plans["shortest"] <= hi))
    # The kept levels are the episode levels of the recorded indices, and every candidate before the last
    # kept one that was left out lies outside the band (the first N, in order).
    keys = rollouts.episode_keys(1, band["candidates"])  # drawn as the script draws them, 4 at a time
    every = jax.tree.map(lambda *x: np.concatenate(x), *[rollouts.episode_levels(env, params, keys[k:k + 4])
                                                         for k in range(0, len(keys), 4)])
    jax.tree.map(np.testing.assert_array_equal, lv, levels.take(every, idx))
    all_plans = level_plans.plan_levels(params, every)
    inside = np.flatnonzero(all_plans["solvable"] & (all_plans["shortest"] >= lo) & (all_plans["shortest"] <= hi))
    assert len(inside) == band["in_band"]
    np.testing.assert_array_equal(inside[:3], idx)
    assert save_levels.main(["--env", "static3-v2", "--episodes", "3", "--band", "6", "5", "--out", out]) == 2
    assert save_levels.main(["--env", "static3-v2", "--survey", "--band", "3", "6"]) == 2
    assert save_levels.main(["--env", "static3-v2", "training-v2", "--band", "3", "6", "--out", out]) == 2
    assert save_levels.main(["--env", "static3-v2", "--episodes", "3", "--band", "99", "100", "--batch", "4",
                             "--max-candidates", "4", "--out", str(tmp_path / "none.npz")]) == 1
    assert "only 0 of 4 candidates" in capsys.readouterr().err and not os.path.exists(tmp_path / "none.npz")


def _rewrite(src, dst, change):
    with np.load(src) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    with open(dst, "wb") as f:
        np.savez_compressed(f, **arrays)
    return dst


def _meta(change):
    def f(arrays):
        meta = json.loads(str(arrays["meta"]))
        change(meta)
        arrays["meta"] = np.array(json.dumps(meta))
    return f


def test_bad_level_files_raise_a_clear_error(saved, tmp_path):
    env, params, lv, path = saved
    bad = lambda name, change: _rewrite(path, str(tmp_path / name), change)
    cases = [
        (str(tmp_path), "is not a file"),
        (str(tmp_path / "missing.npz"), "is not a file"),
        (bad("shape.npz", lambda a: a.update(shapes=a["shapes"][:, :, :10])),
         r"field 'shapes' has shape \(5, 12, 10, 2\)"),
        (bad("count.npz", lambda a: a.update(goal=a["goal"][:4])), r"field 'goal' has shape \(4, 2\)"),
        (bad("dtype.npz", lambda a: a.update(active=a["active"].astype(np.int32))), "field 'active' has dtype int32"),
        (bad("field.npz", lambda a: a.pop("velocity")), r"missing field\(s\) \['velocity'\]"),
        (bad("nometa.npz", lambda a: a.pop("meta")), "no 'meta' entry"),
        (bad("format.npz", _meta(lambda m: m.update(format=99))), "level format 99"),
        (bad("verts.npz", lambda a: a.update(num_vertices=a["num_vertices"] * 0 + 17)),
         r"num_vertices must lie in \[3, 16\]"),
    ]
    text = tmp_path / "text.npz"
    text.write_text("not a zip")
    cases.append((str(text), "is not a level file"))
    np.save(tmp_path / "single.npy", np.zeros(3))
    cases.append((str(tmp_path / "single.npy"), "is not a level file.*single array"))
    for p, needle in cases:
        with pytest.raises(ValueError, match=needle):
            levels.load(p, env=env)
    with pytest.raises(ValueError, match="holds levels of world v1, but the env is world v0"):
        levels.load(path, env=NavEnv(world="v0"))
    with pytest.raises(ValueError, match="saved for max_obstacles=12, but the env has max_obstacles=14"):
        levels.load(path, env=NavEnv(world="v1", max_obstacles=14))
    with pytest.raises(ValueError, match="holds levels of dynamic-v1, not static3-v1"):
        levels.load(path, env=env, scenario="static3-v1")
    with pytest.raises(ValueError, match="meta lacks"):
        levels.save(str(tmp_path / "x.npz"), lv, {"world": "v1"})
    with pytest.raises(ValueError, match="belongs to world v0, but env is world v1"):
        levels.meta_for(env, "static3-v0")


@pytest.mark.slow
def test_evaluation_on_saved_levels_gives_the_seeded_numbers(tmp_path, capsys):
    """save_levels.py writes the maps of a seeded evaluation; evaluate(levels=...) and eval.py
    --levels on them give that evaluation's numbers, episode for episode."""
    hp = agents.HParams(algorithm="td3")
    stacked = jax.vmap(lambda k: policies.policy_params(agents.init(k, hp).params, hp))(
        jax.random.split(jax.random.PRNGKey(0), 2))
    pol = str(tmp_path / "pol" / "td3")
    policies.save_policies(pol, stacked, {}, "td3", {"world": "v1"})
    out = str(tmp_path / "static1-v1.npz")
    assert in_process.load("scripts/save_levels.py").main(
        ["--env", "static1-v1", "--episodes", "5", "--seed", "4", "--out", out]) == 0
    env, params = jaxnav.make("static1-v1")
    lv, meta = levels.load(out, env=env, scenario="static1-v1")
    assert meta["seed"] == 4 and meta["levels"] == 5
    keys = rollouts.episode_keys(4, 5)
    jax.tree.map(np.testing.assert_array_equal, lv, rollouts.episode_levels(env, params, keys))
    want = rollouts.evaluate(env, params, hp, stacked, keys)
    got = rollouts.evaluate(env, params, hp, stacked, keys, levels=lv)
    jax.tree.map(np.testing.assert_array_equal, got, want)
    other = rollouts.evaluate(env, params, hp, stacked, rollouts.episode_keys(5, 5), levels=lv)
    assert not np.array_equal(other["return"], want["return"])  # same maps, other step noise
    with pytest.raises(ValueError, match="5 levels for 4 episode keys"):
        rollouts.evaluate(env, params, hp, stacked, keys[:4], levels=lv)

    from jaxnav.cli import evaluate as cli

    assert cli.main(["--policies", pol, "--env", "static1-v1", "--episodes", "5", "--seed", "4",
                     "--out", str(tmp_path / "a")]) == 0
    assert cli.main(["--policies", pol, "--levels", out, "--seed", "4", "--out", str(tmp_path / "b")]) == 0
    a, b = (json.load(open(tmp_path / d / "eval.json")) for d in "ab")
    assert b["levels"] == {"static1-v1": out} and b["episodes"] == 5
    assert a["results"]["static1-v1"]["td3"]["per_seed"] == b["results"]["static1-v1"]["td3"]["per_seed"]
    # The new figures come from the levels too: the same from the file as from the seed.
    assert "spl" in b["results"]["static1-v1"]["td3"]["per_seed"]
    share = lambda r: r["planning"]["static1-v1"]["solvable_share"]
    assert share(a) == share(b) and share(b)["n"] == 5
    assert a["reference"]["static1-v1"]["summary"] == b["reference"]["static1-v1"]["summary"]
    rows = (tmp_path / "b" / "eval.csv").read_text().splitlines()
    assert rows[0].endswith("spl,goal_rate_solvable,goal_rate_unsolvable,solvable_share")
    assert rows[-1].startswith("static1-v1,reference,,")
    np.testing.assert_allclose(b["results"]["static1-v1"]["td3"]["per_seed"]["goal_rate"], want["goal"].mean(1))
    assert cli.main(["--policies", pol, "--levels", out, "--env", "static2"]) == 2
    assert cli.main(["--policies", pol, "--levels", out, "--episodes", "6"]) == 2
    assert cli.main(["--policies", pol, "--levels", str(tmp_path)]) == 2
    assert "is not a file" in capsys.readouterr().err
