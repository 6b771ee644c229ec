"""The runnable examples of docs/examples/, each run as a user runs it, at a small size."""
import json
import os
import subprocess
import sys

import pytest

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs", "examples")


def run_example(name, tmp_path, *args):
    out = subprocess.run([sys.executable, os.path.join(EXAMPLES, name), *args], cwd=tmp_path, capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


@pytest.mark.slow
def test_random_rollout_writes_a_gif(tmp_path):
    text = run_example("random_rollout.py", tmp_path, "--envs", "4", "--steps", "40", "--gif", "e.gif")
    assert "episodes ended" in text and os.path.getsize(tmp_path / "e.gif") > 1000


@pytest.mark.slow
def test_levels_and_pool_round_trip(tmp_path):
    text = run_example("levels_and_pool.py", tmp_path, "--levels", "12", "--envs", "4", "--steps", "40",
                       "--out", "l.npz")
    assert "identical True" in text and "reset from the pool" in text and (tmp_path / "l.npz").exists()


@pytest.mark.slow
def test_rejax_ppo_prints_its_goal_rate(tmp_path):
    pytest.importorskip("rejax")
    text = run_example("rejax_ppo.py", tmp_path, "--steps", "32768", "--episodes", "8")
    assert "rejax PPO, 32,768 steps on training-v2: goal rate" in text


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir(os.path.join(os.path.dirname(EXAMPLES), "..", "results", "policies")),
                    reason="needs the committed results/ (a git clone, not the sdist)")
def test_shipped_policy_loads_and_evaluates_from_python(tmp_path):
    text = run_example("shipped_policy.py", tmp_path, "--episodes", "4", "--seeds", "2", "--env", "training-v2")
    assert "tao_td3 on training-v2, 4 episodes: goal_rate" in text and "(2 seeds)" in text


@pytest.mark.slow
def test_an_outside_agents_policy_file_acts_as_its_network_and_eval_py_flies_it(tmp_path):
    text = run_example("outside_policy.py", tmp_path, "--out", "mine", "--episodes", "4", "--seeds", "2")
    assert "largest action difference from MyActor: 0.0e+00" in text, text
    assert "ppo env=training-v2" not in text and "ppo on training-v2, 4 episodes: goal_rate" in text
    eval_py = os.path.join(os.path.dirname(os.path.dirname(EXAMPLES)), "eval.py")
    out = subprocess.run([sys.executable, eval_py, "--policies", "mine", "--algos", "ppo", "--env", "training-v2",
                          "--episodes", "4", "--no-reference", "--out", "ev"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    with open(tmp_path / "ev" / "eval.json") as f:
        result = json.load(f)["results"]["training-v2"]["ppo"]
    assert result["summary"]["goal_rate"]["n"] == 2 and len(result["per_seed"]["goal_rate"]) == 2
