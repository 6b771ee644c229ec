"""Small JAX helpers shared by modules that otherwise know nothing of each other."""
from __future__ import annotations

import functools
import math

import jax
import jax.extend.random
import jax.numpy as jnp
import numpy as np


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


# ----------------------------------------------------------------------------- random numbers
# jax's threefry2x32 is lowered on the CPU as a rolled loop (5 iterations of 4 rounds), which XLA
# does not fuse: every iteration writes its arrays to memory, and drawing the sensor's 180 normals
# for 1,024 environments cost half as much as casting their rays. The same hash unrolled is one fused
# elementwise loop (the sensor's normals 2.2x faster in bench/env_profile.py, which times both),
# with identical bits
# (the 32-bit words are exact integers whatever the order; tests/test_env.py compares every
# sampler the environment uses against jax.random on the same keys). `threefry(key)` wraps a key
# in an implementation that shares jax's seed and fold_in and replaces the hash under split and
# random_bits; jax.random.normal / uniform / randint then transform those bits as always.


def _rotl(x, r: int):
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def _hash(k1, k2, x0, x1):
    """Threefry-2x32, 20 rounds, written out (the arithmetic of jax's unrolled lowering)."""
    rotations = ((13, 15, 26, 6), (17, 29, 16, 24))
    ks = (k1, k2, k1 ^ k2 ^ np.uint32(0x1BD11BDA))
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for i in range(5):
        for r in rotations[i % 2]:
            x0 = x0 + x1
            x1 = x0 ^ _rotl(x1, r)
        x0, x1 = x0 + ks[(i + 1) % 3], x1 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x0, x1


def _counters(shape):
    """The flat index of every element as (high, low) 32-bit words, as jax counts them."""
    n = math.prod(shape)
    if n >= 2**32:
        raise NotImplementedError(f"more than 2**32 random words in one draw: shape {shape}")
    return jnp.zeros(shape, jnp.uint32), jax.lax.iota(jnp.uint32, n).reshape(shape)


def _split(key, shape):
    a, b = _hash(key[0], key[1], *_counters(shape))
    return jnp.stack([a, b], axis=-1)


def _random_bits(key, bit_width, shape):
    a, b = _hash(key[0], key[1], *_counters(shape))
    if bit_width == 64:
        return (a.astype(jnp.uint64) << np.uint64(32)) | b.astype(jnp.uint64)
    bits = a ^ b
    return bits if bit_width == 32 else bits.astype({8: jnp.uint8, 16: jnp.uint16}[bit_width])


_TF = jax.extend.random.threefry_prng_impl
_UNROLLED = jax.extend.random.define_prng_impl(
    key_shape=(2,), seed=_TF.seed, split=_split, random_bits=_random_bits, fold_in=_TF.fold_in,
    name="threefry2x32_unrolled", tag="jaxnav_fry")


def threefry(key):
    """A raw uint32 key (..., 2) or a typed threefry key -> the same key as a typed key whose
    draws equal jax.random's on it bit for bit, computed faster on the CPU. Keys of another
    implementation come back unchanged. Needs jax's default `jax_threefry_partitionable=True`
    (with it off, jax's own draws are used)."""
    if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
        if jax.random.key_impl(key) != _TF.name:
            return key
        key = jax.random.key_data(key)
    if not jax.config.jax_threefry_partitionable:
        return jax.random.wrap_key_data(key, impl=_TF.name)
    return jax.random.wrap_key_data(key, impl=_UNROLLED)
