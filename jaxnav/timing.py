"""Timing helpers shared by the benchmarks (the bench/ scripts): `from jaxnav.timing import median_time`."""
from __future__ import annotations

import statistics
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp


def median_time(fn, *args, repeats: int) -> float:
    """Median wall-clock seconds of `fn(*args)` over `repeats` runs, after one warm-up (compile)."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def per_call_time(fn, *inputs, calls: int, repeats: int) -> float:
    """Median wall-clock seconds of one `fn(*inputs, key)` among `calls` calls inside one jitted
    `lax.scan`, each call with a fresh key (so that `fn` can vary its inputs and XLA cannot hoist
    it out of the loop) and every floating output summed (so that XLA cannot delete it)."""

    def f(*inputs):
        def body(acc, key):
            leaves = [x for x in jax.tree.leaves(fn(*inputs, key)) if jax.numpy.issubdtype(x.dtype, jax.numpy.floating)]
            return acc + sum(x.sum() for x in leaves), None
        return jax.lax.scan(body, 0.0, jax.random.split(jax.random.PRNGKey(3), calls))[0]

    return median_time(jax.jit(f), *inputs, repeats=repeats) / calls


def local_rollout(env, step, n: int, steps: int, env_reset=None) -> Callable[[jax.Array, Any], jax.Array]:
    """key, params -> the sum of every observation, reward and done of `steps` steps of n envs
    (reset by `env_reset`, default `env.reset`)."""
    env_reset = env.reset if env_reset is None else env_reset

    def rollout(key, params):
        k0, k1 = jax.random.split(key)
        _, state = jax.vmap(env_reset, in_axes=(0, None))(jax.random.split(k0, n), params)
        vstep = jax.vmap(step, in_axes=(0, 0, 0, None))

        def body(carry, k):
            state, total = carry
            ka, ks = jax.random.split(k)
            actions = jax.random.uniform(ka, (n, 2), minval=-1.0, maxval=1.0)
            obs, state, reward, done = vstep(jax.random.split(ks, n), state, actions, params)[:4]
            return (state, total + obs.sum() + reward.sum() + done.sum()), None

        return jax.lax.scan(body, (state, jnp.float32(0.0)), jax.random.split(k1, steps))[0][1]

    return rollout
