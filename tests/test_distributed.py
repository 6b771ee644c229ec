"""Several processes (jax.distributed over gloo, on this one machine): two processes train and
evaluate exactly what one process does, a run that loses a process resumes to the same result, and
set-up mistakes end with a clear error instead of a hang."""
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# --env training-v1 as test_training.MACHINERY_ENV: the machinery is world-independent, v1 compiles faster
RUN = ["--algo", "td3", "--seeds", "4", "--episodes", "4", "--eval-every", "1", "--chunk-episodes", "1",
       "--eval-episodes", "2", "--feature-sizes", "16,16", "--head-sizes", "32,32", "--batch-size", "16",
       "--replay-capacity", "2000", "--env", "training-v1"]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(devices: int) -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_backend_optimization_level=0 --xla_force_host_platform_device_count={devices}"
    return env


def _launch(out, port, n=2, extra=(), ids=None, timeout=10):
    """Start the processes of one run -> [Popen], each logging to out.pI.log."""
    procs = []
    for i in range(n) if ids is None else ids:
        flags = ["--coordinator", f"127.0.0.1:{port}", "--num-processes", str(n), "--process-id", str(i),
                 "--distributed-timeout", str(timeout)]
        log = open(f"{out}.p{i}.log", "a")
        procs.append(subprocess.Popen([sys.executable, "train.py", *RUN, *extra, "--out", str(out), *flags],
                                      cwd=ROOT, env=_env(1), stdout=log, stderr=subprocess.STDOUT))
    return procs


def _wait(procs, limit):
    deadline = time.time() + limit
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(timeout=max(1, deadline - time.time())))
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            raise AssertionError(f"processes still running after {limit} s (a hang)")
    return codes


def _files(folder):
    return {name: open(os.path.join(folder, name), "rb").read()
            for name in ("metrics.csv", "train_log.csv", os.path.join("policy", "params.msgpack"))}


@pytest.mark.slow
def test_two_processes_equal_one_and_a_lost_process_resumes_to_the_same_result(tmp_path):
    one = tmp_path / "one"
    ref = subprocess.run([sys.executable, "train.py", *RUN, "--out", str(one)], cwd=ROOT, env=_env(2),
                         capture_output=True, text=True, timeout=600)
    assert ref.returncode == 0, ref.stderr[-3000:]

    two = tmp_path / "two"
    procs = _launch(two, _port())
    while not (two / "checkpoint").is_dir():  # kill process 1 as soon as one checkpoint exists
        assert all(p.poll() is None for p in procs), open(f"{two}.p0.log").read()[-3000:]
        time.sleep(0.05)
    procs[1].send_signal(signal.SIGKILL)
    codes = _wait(procs, 120)  # process 0 notices within the timeout and stops: no hang
    assert codes[0] != 0 and not (two / "policy").exists()

    resumed = _launch(two, _port(), extra=["--resume"])
    assert _wait(resumed, 600) == [0, 0], open(f"{two}.p0.log").read()[-3000:]
    log = open(f"{two}.p0.log").read()
    assert "(resuming at episode" in log and "2 processes" in log
    assert "episode" not in open(f"{two}.p1.log").read().replace("resuming at episode", "")  # one writer
    assert _files(two) == _files(one)  # bit for bit: rows, per-chunk logs and every seed's policy

    # eval.py the same way: each process evaluates its seeds, process 0 writes the one report.
    flags = ["eval.py", "--policies", str(one), "--algos", "td3", "--episodes", "4", "--env", "training"]
    alone = subprocess.run([sys.executable, *flags, "--out", str(tmp_path / "e1")], cwd=ROOT, env=_env(2),
                           capture_output=True, text=True, timeout=600)
    assert alone.returncode == 0, alone.stderr[-3000:]
    port = _port()
    evals = [subprocess.Popen([sys.executable, *flags, "--out", str(tmp_path / "e2"),
                               "--coordinator", f"127.0.0.1:{port}",
                               "--num-processes", "2", "--process-id", str(i), "--distributed-timeout", "10"],
                              cwd=ROOT, env=_env(1), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for i in range(2)]
    assert _wait(evals, 600) == [0, 0]
    assert (tmp_path / "e2" / "eval.csv").read_bytes() == (tmp_path / "e1" / "eval.csv").read_bytes()


@pytest.mark.slow
def test_setup_mistakes_end_with_a_clear_error_not_a_hang(tmp_path):
    # No process 0: process 1 gives up after the timeout.
    alone = subprocess.run([sys.executable, "train.py", *RUN, "--out", str(tmp_path / "a"), "--coordinator",
                            f"127.0.0.1:{_port()}", "--num-processes", "2", "--process-id", "1",
                            "--distributed-timeout", "2"], cwd=ROOT, env=_env(1), capture_output=True, text=True,
                           timeout=120)
    assert alone.returncode == 2 and "cannot reach the coordinator" in alone.stderr

    # Process counts that differ between the commands: the odd one out says so, the other stops.
    port = _port()
    procs = _launch(tmp_path / "b", port, n=2, ids=[0], timeout=5)
    time.sleep(1)
    odd = subprocess.run([sys.executable, "train.py", *RUN, "--out", str(tmp_path / "b"), "--coordinator",
                          f"127.0.0.1:{port}", "--num-processes", "3", "--process-id", "1",
                          "--distributed-timeout", "5"],
                         cwd=ROOT, env=_env(1), capture_output=True, text=True, timeout=120)
    assert odd.returncode == 2 and "give every process the same --num-processes" in odd.stderr
    assert _wait(procs, 120)[0] != 0

    # Different settings on the two hosts: both refuse before training.
    port = _port()
    procs = _launch(tmp_path / "c", port, n=2, ids=[0], timeout=10)
    other = subprocess.run([sys.executable, "train.py", *RUN, "--seed", "3", "--out", str(tmp_path / "c"),
                            "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", "1",
                            "--distributed-timeout", "10"], cwd=ROOT, env=_env(1), capture_output=True, text=True,
                           timeout=120)
    assert other.returncode == 2 and "different run settings" in other.stderr
    assert _wait(procs, 120) == [2] and "different run settings" in open(f"{tmp_path / 'c'}.p0.log").read()

    # Bad flags, before anything starts.
    from jaxnav.cli import train
    from jaxnav.rl import distributed

    for argv, message in ((["--coordinator", "h:1"], "needs all of"),
                          (["--coordinator", "nohost", "--num-processes", "2", "--process-id", "0"], "HOST:PORT"),
                          (["--coordinator", "h:1", "--num-processes", "2", "--process-id", "2"],
                           r"--process-id must be in \[0, 1\]"),
                          (["--distributed-auto", "--process-id", "0"], "detects the processes itself")):
        with pytest.raises(ValueError, match=message):
            distributed.initialize_from(train.build_parser().parse_args(argv))
