"""Inference latency per action of each algorithm's deterministic policy, jitted and warm.

    python bench/latency.py

Latency does not depend on the weights' values, so freshly initialised policies of the paper's
sizes are timed. The paper reports ≈0.3 ms for TD3 and SAC and ≈100x that for TAO-TD3 (A100).
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402

from jaxnav import agents, evaluation  # noqa: E402


def main() -> None:
    print(f"# jax {jax.__version__}, {jax.devices()[0].device_kind}, {os.cpu_count()} cpus; medians of 200 calls")
    print(f"{'algo':>8} {'batch 1 (ms/action)':>20} {'batch 1024 (µs/action)':>24}")
    for algo in agents.ALGORITHMS:
        hp = agents.HParams(algorithm=algo)
        params = evaluation.policy_params(agents.init(jax.random.PRNGKey(0), hp).params, hp)
        one = evaluation.action_latency(hp, params, 1)
        many = evaluation.action_latency(hp, params, 1024, repeats=20)
        print(f"{algo:>8} {one * 1e3:>20.3f} {many / 1024 * 1e6:>24.2f}", flush=True)


if __name__ == "__main__":
    main()
