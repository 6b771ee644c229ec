"""Small JAX helpers shared by modules that otherwise know nothing of each other."""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def varying_like(tree, *sources):
    """`tree`, unchanged in value, typed as depending on every array in `sources`.

    Inside `shard_map` a loop's initial carry must vary over the same mesh axes as the values the
    loop computes from its inputs; a constant start (zeros, a step counter's reset value) does not,
    and `while_loop` refuses it. `select(flag, x, x)` with a flag computed from the sources is `x`
    whatever the flag, carries the sources' axes, and XLA deletes it."""
    def probe(x):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            x = jax.random.key_data(x)
        first = jnp.ravel(x)[:1]
        return jnp.any(first != first)

    leaves = [x for x in jax.tree.leaves(sources) if jnp.size(x)]
    flag = functools.reduce(jnp.logical_or, map(probe, leaves), jnp.bool_(False))
    return jax.tree.map(lambda x: jnp.where(flag, x, x), tree)
