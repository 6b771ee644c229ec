"""Inference latency per action of each algorithm's deterministic policy, jitted and warm.

    python bench/latency.py

Latency does not depend on the weights' values, so freshly initialised policies of the paper's
sizes are timed, in float32 and in bfloat16 (`HParams.precision`) back to back. "step" is what a
UAV (and every episode loop here) pays per action: the new observation's row, its push into the
window of rows, the action (`agents.window_policy`); "window" is `agents.act` on a whole window of
observations. The last lines are the step / window speed-up and the bfloat16 / float32 speed-up. The paper reports ≈0.3 ms for TD3 and SAC and ≈100x that for TAO-TD3 (A100).
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402

from jaxnav import agents, evaluation, networks  # noqa: E402


def main() -> None:
    print(f"# jax {jax.__version__}, {jax.devices()[0].device_kind}, {os.cpu_count()} cpus; medians of 200 calls")
    print(f"{'algo':>8} {'precision':>9} {'acting':>7} {'batch 1 (ms/action)':>20} {'batch 1024 (µs/action)':>24}")
    times = {}
    for algo in agents.ALGORITHMS:
        for precision in networks.PRECISIONS:
            hp = agents.HParams(algorithm=algo, precision=precision)
            params = evaluation.policy_params(agents.init(jax.random.PRNGKey(0), hp).params, hp)
            for acting in ("step", "window"):
                stepwise = acting == "step"
                one = evaluation.action_latency(hp, params, 1, stepwise=stepwise)
                many = evaluation.action_latency(hp, params, 1024, repeats=20, stepwise=stepwise)
                times[algo, precision, acting] = (one, many)
                print(f"{algo:>8} {precision:>9} {acting:>7} {one * 1e3:>20.3f} {many / 1024 * 1e6:>24.2f}", flush=True)
    ratio = lambda a, b: " ".join(f"{x / y:.2f}x" for x, y in zip(times[a], times[b]))
    print("step over window, float32 (batch 1, batch 1024): " + "; ".join(
        f"{a} " + ratio((a, "float32", "window"), (a, "float32", "step")) for a in agents.ALGORITHMS))
    print("bfloat16 speed-up over float32, step (batch 1, batch 1024): " + "; ".join(
        f"{a} " + ratio((a, "float32", "step"), (a, "bfloat16", "step")) for a in agents.ALGORITHMS))

if __name__ == "__main__":
    main()
