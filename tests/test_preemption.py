"""Preemption as a cluster does it: the same `train.py ... --resume` command, killed with SIGKILL
(inside a checkpoint write, between its two renames, and at a random moment) and started again
until it finishes, exports the policy and logs of an uninterrupted run, byte for byte."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# --env training-v1 as test_training.MACHINERY_ENV: the machinery is world-independent, v1 compiles faster
TINY = ["--algo", "td3", "--seeds", "2", "--episodes", "8", "--eval-every", "2", "--chunk-episodes", "2",
        "--eval-episodes", "2", "--feature-sizes", "16,16", "--head-sizes", "32,32", "--batch-size", "16",
        "--replay-capacity", "2000", "--env", "training-v1"]

# train.py, with save_checkpoint made to die by SIGKILL at its DIE_AT-th call, at stage DIE_STAGE:
# "tmp" once the new checkpoint is written beside the old one, "swap" once the old one has been
# renamed away and before the new one takes its place (the two windows a stop can hit).
DRIVER = r"""
import os, shutil, signal, sys
import orbax.checkpoint as ocp
from jaxnav.rl import experiment
from jaxnav.cli import train
calls, die_at, stage = [0], int(os.environ.get("DIE_AT", "0")), os.environ.get("DIE_STAGE", "")
original = experiment.save_checkpoint
def save(out_dir, ts):
    calls[0] += 1
    if calls[0] != die_at:
        return original(out_dir, ts)
    path = os.path.abspath(os.path.join(out_dir, "checkpoint"))
    shutil.rmtree(path + ".tmp", ignore_errors=True)
    ckpt = ocp.StandardCheckpointer()
    ckpt.save(path + ".tmp", ts)
    ckpt.wait_until_finished()
    if stage == "swap" and os.path.exists(path):
        os.rename(path, path + ".old")
    os.kill(os.getpid(), signal.SIGKILL)
experiment.save_checkpoint = save
sys.exit(train.main(sys.argv[1:]))
"""


def _start(out, tmp_path, log="log", **die):
    # The suite's persistent compilation cache (conftest, inherited) makes each restart cheap:
    # a program of one block holds no host callback, so the cache keeps it.
    env = {**os.environ, "JAX_PLATFORMS": "cpu", **{k: str(v) for k, v in die.items()}}
    return subprocess.Popen([sys.executable, "-c", DRIVER, *TINY, "--out", str(out), "--resume"],
                            cwd=ROOT, env=env, stdout=open(tmp_path / f"{log}.out", "w"), stderr=subprocess.PIPE,
                            text=True)


@pytest.mark.slow
def test_sigkill_inside_checkpoint_writes_and_at_random_then_resume_is_exact(tmp_path):
    full = _start(tmp_path / "full", tmp_path)
    assert full.wait(timeout=600) == 0, full.stderr.read()
    out = tmp_path / "killed"
    # 1. dies after writing its second checkpoint beside the first; 2. resumes from the first and
    # dies between the renames of its first save; 3. resumes from checkpoint.old and is killed at
    # a random moment; then runs to the end.
    for i, die in enumerate([dict(DIE_AT=2, DIE_STAGE="tmp"), dict(DIE_AT=1, DIE_STAGE="swap")]):
        proc = _start(out, tmp_path, f"killed{i}", **die)
        assert proc.wait(timeout=600) == -signal.SIGKILL, proc.stderr.read()
    assert "(resuming at episode 2)" in (tmp_path / "killed1.out").read_text()  # not the half-written 4
    assert (out / "checkpoint.old").is_dir() and (out / "checkpoint.tmp").is_dir()
    assert not (out / "checkpoint").exists()
    t0 = time.monotonic()
    timing = _start(tmp_path / "timing", tmp_path)  # how long a cached run takes here
    assert timing.wait(timeout=600) == 0, timing.stderr.read()
    proc = _start(out, tmp_path, "killed2")
    time.sleep(np.random.default_rng(0).uniform(0.3, 0.8) * (time.monotonic() - t0))
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert "(resuming at episode 2)" in (tmp_path / "killed2.out").read_text()  # from checkpoint.old
    for i in range(3):
        if (out / "policy" / "policy.json").exists():
            break
        proc = _start(out, tmp_path, f"again{i}")
        assert proc.wait(timeout=600) == 0, proc.stderr.read()
        assert "(resuming at episode " in (tmp_path / f"again{i}.out").read_text()
    for name in ["policy/params.msgpack", "policy/policy.json", "metrics.csv", "config.json"]:
        assert (out / name).read_bytes() == (tmp_path / "full" / name).read_bytes(), name
