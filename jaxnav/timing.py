"""Timing helper shared by the benchmarks."""
import statistics
import time

import jax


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
