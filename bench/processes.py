"""What several processes buy: training episodes per second with 1 and 2 `train.py` processes.

    python bench/processes.py                       # TAO-TD3, 10 seeds, 30 episodes
    python bench/processes.py --algo td3 --seeds 4 --episodes 60

Runs the same `train.py` command three ways, each process pinned to its own core (`taskset`) with
one host device: one process on core 0 (the baseline), two processes over `jax.distributed` on
cores 0 and 1 (the seeds split between them), and for reference one process on both cores with two
devices (what `train.py` does by default on one machine). The rate is seed-episodes per second
between the first and the last progress line, so compilation and the first chunk are left out.
Prints one line per way and the two-process speed-up as its last line.
"""
from __future__ import annotations

import argparse
import os
import re
import socket
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LINE = re.compile(r"^episode\s+(\d+)/")


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measure(args, processes: int, cores: list[str], devices: int) -> float:
    """Seed-episodes per second of one run."""
    out = tempfile.mkdtemp(prefix="jaxnav-bench-")
    base = [sys.executable, "train.py", "--algo", args.algo, "--seeds", str(args.seeds),
            "--episodes", str(args.episodes), "--eval-every", str(args.eval_every),
            "--eval-episodes", str(args.eval_episodes), "--out", os.path.join(out, "run")]
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}", PYTHONUNBUFFERED="1")
    port, procs = _port(), []
    for i in range(processes):
        flags = [] if processes == 1 else ["--coordinator", f"127.0.0.1:{port}", "--num-processes", str(processes),
                                           "--process-id", str(i)]
        procs.append(subprocess.Popen(["taskset", "-c", cores[i], *base, *flags], cwd=ROOT, env=env, text=True,
                                      stdout=subprocess.PIPE if i == 0 else subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
    stamps = []
    for line in procs[0].stdout:
        m = LINE.match(line)
        if m:
            stamps.append((int(m.group(1)), time.perf_counter()))
    codes = [p.wait() for p in procs]
    if any(codes) or len(stamps) < 2:
        raise SystemExit(f"run failed ({codes}); try it by hand: {' '.join(base)}")
    (e0, t0), (e1, t1) = stamps[0], stamps[-1]
    return args.seeds * (e1 - e0) / (t1 - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="tao_td3")
    p.add_argument("--seeds", type=int, default=10, help="seeds in total (split between the processes)")
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--eval-every", type=int, default=10, help="episodes per chunk (a progress line each)")
    p.add_argument("--eval-episodes", type=int, default=1,
                   help="maps per in-chunk evaluation (default 1, so that training, not evaluation, is timed)")
    args = p.parse_args()
    if (os.cpu_count() or 1) < 2:
        raise SystemExit("needs 2 cores")
    print(f"{args.algo}, {args.seeds} seeds, {args.episodes} episodes, chunks of {args.eval_every} "
          f"with {args.eval_episodes} evaluation map(s) each "
          f"(rate over chunks 2..{args.episodes // args.eval_every}), {os.cpu_count()} cores")
    one = measure(args, 1, ["0"], 1)
    print(f"1 process,  1 core  (1 device):          {one:7.2f} seed-episodes/s", flush=True)
    two = measure(args, 2, ["0", "1"], 1)
    print(f"2 processes, 1 core each (jax.distributed): {two:7.2f} seed-episodes/s", flush=True)
    both = measure(args, 1, ["0,1"], 2)
    print(f"1 process,  2 cores (2 devices):         {both:7.2f} seed-episodes/s", flush=True)
    print(f"2 processes / 1 process: {two / one:.2f}x (1 process on 2 devices: {both / one:.2f}x)")


if __name__ == "__main__":
    main()
