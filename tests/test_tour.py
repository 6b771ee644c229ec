"""The README's five-minute tour, run as a reader runs it: its shell commands in order from the
repository root, compiled as a reader's are (not at the suite's LLVM level 0, at which these
full-size programs run slower than they compile), with the tour's `runs/tour` folder moved into a
temporary one; and its Python block verbatim."""
import json
import os
import re
import shlex
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _tour():
    text = open(os.path.join(ROOT, "README.md")).read()
    section = re.search(r"^## Five-minute tour\n(.*?)^## ", text, re.S | re.M)
    assert section, "README.md lost its five-minute tour"
    return section.group(1)


@pytest.mark.slow
def test_the_tour_commands_train_plot_and_evaluate(tmp_path):
    blocks = re.findall(r"```bash\n(.*?)```", _tour(), re.S)
    commands = [line for block in blocks for line in block.splitlines() if line.strip()]
    assert [c.split()[:2] for c in commands] == [["python", "train.py"], ["python", "scripts/plot_learning_curves.py"],
                                                 ["python", "eval.py"]], commands
    out = tmp_path / "tour"
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    for command in commands:
        argv = [str(out) if a == "runs/tour" else a.replace("runs/tour/", f"{out}/") for a in shlex.split(command)]
        done = subprocess.run([sys.executable, *argv[1:]], cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=900)
        assert done.returncode == 0, (command, done.stdout[-2000:], done.stderr[-4000:])
    rows = (out / "metrics.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 2  # header + 2 evaluations x 2 seeds
    assert (out / "policy" / "policy.json").exists() and (out / "curves.png").stat().st_size > 10_000
    report = json.loads((out / "eval" / "eval.json").read_text())
    assert sorted(report["results"]["dynamic-v2"]) == ["sac", "tao_td3", "td3"]


def test_the_tour_environment_example_runs_verbatim():
    block = re.search(r"### Using the environment in your own training code\n.*?```python\n(.*?)```", _tour(), re.S)
    assert block, "the tour lost its environment example"
    code = block.group(1)
    assert len(code.strip().splitlines()) <= 16
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    obs, reward, done = (np.asarray(scope[k]) for k in ("obs", "reward", "done"))
    assert obs.shape == (100, 16, 23) and reward.shape == done.shape == (100, 16)
    assert np.isfinite(obs).all() and ((obs >= 0) & (obs <= 1)).all() and done.any()
