"""Inference latency per action of each algorithm's deterministic policy, jitted and warm.

    python bench/latency.py

Latency does not depend on the weights' values, so freshly initialised policies of the paper's
sizes are timed, in float32 and in bfloat16 (`HParams.precision`) back to back; the last line is
the bfloat16 / float32 speed-up. The paper reports ≈0.3 ms for TD3 and SAC and ≈100x that for TAO-TD3 (A100).
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402

from jaxnav import agents, evaluation, networks  # noqa: E402


def main() -> None:
    print(f"# jax {jax.__version__}, {jax.devices()[0].device_kind}, {os.cpu_count()} cpus; medians of 200 calls")
    print(f"{'algo':>8} {'precision':>9} {'batch 1 (ms/action)':>20} {'batch 1024 (µs/action)':>24}")
    times = {}
    for algo in agents.ALGORITHMS:
        for precision in networks.PRECISIONS:
            hp = agents.HParams(algorithm=algo, precision=precision)
            params = evaluation.policy_params(agents.init(jax.random.PRNGKey(0), hp).params, hp)
            one = evaluation.action_latency(hp, params, 1)
            many = evaluation.action_latency(hp, params, 1024, repeats=20)
            times[algo, precision] = (one, many)
            print(f"{algo:>8} {precision:>9} {one * 1e3:>20.3f} {many / 1024 * 1e6:>24.2f}", flush=True)
    print("bfloat16 speed-up over float32 (batch 1, batch 1024): " + "; ".join(
        f"{a} " + " ".join(f"{f / b:.2f}x" for f, b in zip(times[a, "float32"], times[a, "bfloat16"]))
        for a in agents.ALGORITHMS))


if __name__ == "__main__":
    main()
