"""Inference latency per action of each algorithm's deterministic policy, jitted and warm.

    python bench/latency.py [--rounds 5]

Latency does not depend on the weights' values, so freshly initialised policies of the paper's
sizes are timed, in float32 and in bfloat16 (`HParams.precision`) back to back. Each figure is an
action with the window's update that comes with it, what a UAV (and every episode loop here) pays:
"step" pushes the new observation's row into the window of rows and acts on it
(`agents.window_policy`, how the loops act since commit e21ea36, 2026-12-14); "window" pushes the observation into
the window of observations and runs `agents.act` on it (how they acted before; for feed-forward
agents the two are the same program). The last lines are the step / window speed-up and the
bfloat16 / float32 speed-up. The paper reports ≈0.3 ms for TD3 and SAC and ≈100x that for TAO-TD3 (A100).
"""
import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.rl import agents, networks, policies, tao


def action_latency(hp: agents.HParams, params: dict, batch: int, repeats: int = 200, stepwise: bool = True) -> float:
    """Median seconds of one jitted, warm deterministic action for each of `batch` UAVs, with the
    window's update that comes with it (what episode loops and a flying UAV pay). Independent of
    the weights' values. `stepwise`: the new observation's row pushed into the window of rows, then
    the action (`agents.window_policy`); else the observation pushed into the window of
    observations, then `agents.act` on it."""
    obs = jnp.full((batch, hp.obs_dim), 0.5)
    pi = agents.window_policy(params, False, hp) if stepwise else tao.as_window_policy(
        lambda window, key: agents.act(params, window, key, False, hp))

    def one(rows, o):
        rows = tao.push_window(rows, pi.row(o))
        return rows, pi.act(rows, jax.random.PRNGKey(0))

    step = jax.jit(jax.vmap(one))
    rows = jax.vmap(lambda o: tao.init_window(pi.row(o), hp.history))(obs)
    jax.block_until_ready(step(rows, obs))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(step(rows, obs))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=5,
                        help="alternating rounds of every variant; each figure is the median over rounds")
    args = parser.parse_args()
    print(f"# jax {jax.__version__}, {jax.devices()[0].device_kind}, {os.cpu_count()} cpus; per round the median of "
          f"200 calls (batch 1) or 50 (batch 1024), then the median of {args.rounds} alternating rounds")
    print(f"{'algo':>8} {'precision':>9} {'acting':>7} {'batch 1 (ms/action)':>20} {'batch 1024 (µs/action)':>24}")
    times = {}
    for algo in agents.ALGORITHMS:
        for precision in networks.PRECISIONS:
            hp = agents.HParams(algorithm=algo, precision=precision)
            params = policies.policy_params(agents.init(jax.random.PRNGKey(0), hp).params, hp)
            rounds = {acting: [] for acting in ("step", "window")}
            for _ in range(args.rounds):
                for acting in rounds:  # alternating, so that a slow stretch of a shared machine hits both
                    stepwise = acting == "step"
                    rounds[acting].append((action_latency(hp, params, 1, stepwise=stepwise),
                                           action_latency(hp, params, 1024, repeats=50, stepwise=stepwise)))
            for acting, r in rounds.items():
                one, many = np.median(np.array(r), axis=0)
                times[algo, precision, acting] = (one, many)
                print(f"{algo:>8} {precision:>9} {acting:>7} {one * 1e3:>20.3f} {many / 1024 * 1e6:>24.2f}", flush=True)
    ratio = lambda a, b: " ".join(f"{x / y:.2f}x" for x, y in zip(times[a], times[b]))
    print("step over window, float32 (batch 1, batch 1024): " + "; ".join(
        f"{a} " + ratio((a, "float32", "window"), (a, "float32", "step")) for a in agents.ALGORITHMS))
    print("bfloat16 speed-up over float32, step (batch 1, batch 1024): " + "; ".join(
        f"{a} " + ratio((a, "float32", "step"), (a, "bfloat16", "step")) for a in agents.ALGORITHMS))

if __name__ == "__main__":
    main()
