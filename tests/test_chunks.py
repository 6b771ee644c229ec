"""A run's results do not depend on how many episodes (and evaluations) one compiled program holds."""
import os

import chex
import pytest
from test_training import MACHINERY_ENV, TINY

from jaxnav.rl.experiment import Run, RunConfig, run


@pytest.mark.slow
def test_evaluations_inside_the_program_give_the_same_run_whatever_the_chunk(tmp_path):
    """A run's results do not depend on how many episodes (and evaluations) one program holds: one
    evaluation per program, all of them in one, and a stop-and-resume between programs of a third
    size give the same CSVs and final state; every evaluation prints its progress line in order,
    from inside the program or, for a program of one block, on its return. JAX's persistent cache
    (the suite keeps one, see conftest) refuses programs with host callbacks, so it keeps the
    one-block programs (reporting on return) and not the others (printing from inside)."""
    # eval_episodes=3: programs no other test compiles, so the cache entries counted are this test's
    base = dict(algorithm="td3", seeds=2, episodes=7, eval_every=2, eval_episodes=3, hp=TINY, env=MACHINERY_ENV)
    cache = os.environ["JAX_COMPILATION_CACHE_DIR"]
    kept = lambda: {f for f in os.listdir(cache) if f.startswith("jit__train_and_evaluate-")}
    # Episodes and chunks do not enter the compiled functions, so the three runs share them; each
    # program shape (blocks x block) still compiles on its own.
    runner = Run(RunConfig(**base))
    outputs = {}
    # per_eval: programs (1 x 2) and (1 x 1), both new and kept; one_program: (3 x 2), not kept,
    # then (1 x 1) again; resumed: (2 x 2), not kept, then (1 x 2) and (1 x 1) again.
    for (name, chunk), new_entries in zip([("per_eval", 2), ("one_program", None), ("resumed", 4)], [2, 0, 0]):
        before = kept()
        config = RunConfig(**base, chunk_episodes=chunk)
        lines = []
        out = str(tmp_path / name)
        if name == "resumed":  # stopped after its first program (4 episodes), resumed with another chunk
            run(RunConfig(**{**base, "episodes": 4}, chunk_episodes=4), out, log=lambda *a, **k: None, runner=runner)
            config = RunConfig(**base, chunk_episodes=6)
            ts = run(config, out, resume=True, log=lambda m, **k: lines.append(m), runner=runner)
        else:
            ts = run(config, out, log=lambda m, **k: lines.append(m), runner=runner)
        progress = [int(m.split()[1].split("/")[0]) for m in lines if m.startswith("episode")]
        assert progress == ([6, 7] if name == "resumed" else [2, 4, 6, 7]), lines
        outputs[name] = (ts, *(open(os.path.join(out, f)).read() for f in ("metrics.csv", "train_log.csv")))
        assert len(kept() - before) == new_entries, (name, sorted(kept() - before))
    ref = outputs["per_eval"]
    assert ref[1].count("\n") == 1 + 4 * 2  # header + 4 evaluations x 2 seeds
    for name in ("one_program", "resumed"):
        assert outputs[name][1:] == ref[1:], name
        chex.assert_trees_all_equal(outputs[name][0], ref[0])  # bit for bit, leaf by leaf, with the same structure
    assert [RunConfig(eval_every=e).chunk_size for e in (100, 300, 2000)] == [1000, 900, 2000]
    with pytest.raises(ValueError, match=r"chunk_episodes must be a positive multiple of eval_every \(100\), got 250"):
        RunConfig(chunk_episodes=250).validate()
