"""Spaces in gymnax's shape: a box that can sample and check membership, and a dict of spaces."""
from __future__ import annotations

from typing import Mapping, Sequence

import jax
import jax.numpy as jnp


class Box:
    """A box `[low, high]^shape` of `dtype`, the same interface as `gymnax.environments.spaces.Box`.

    Integer boxes sample uniformly from the integers in [low, high], boolean ones fair coins."""

    def __init__(self, low: float, high: float, shape: Sequence[int], dtype=jnp.float32):
        self.low = low
        self.high = high
        self.shape = tuple(shape)
        self.dtype = dtype

    def sample(self, rng: jax.Array) -> jax.Array:
        dtype = jnp.dtype(self.dtype)
        if dtype == jnp.bool_:
            return jax.random.bernoulli(rng, 0.5, self.shape)
        if jnp.issubdtype(dtype, jnp.integer):
            return jax.random.randint(rng, self.shape, self.low, self.high + 1, dtype)
        return jax.random.uniform(rng, self.shape, minval=self.low, maxval=self.high).astype(self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        x = jnp.asarray(x)
        return jnp.logical_and(jnp.all(x >= self.low), jnp.all(x <= self.high))

    def __repr__(self) -> str:
        return f"Box(low={self.low}, high={self.high}, shape={self.shape}, dtype={jnp.dtype(self.dtype).name})"


class Dict:
    """Named subspaces (`gymnax.environments.spaces.Dict`'s interface): `sample` gives a dict,
    `contains` takes a dict or an object with those attributes (an `EnvState`)."""

    def __init__(self, spaces: Mapping[str, Box]):
        self.spaces = dict(spaces)
        self.num_spaces = len(self.spaces)

    def sample(self, rng: jax.Array) -> dict:
        keys = jax.random.split(rng, self.num_spaces)
        return {name: space.sample(k) for (name, space), k in zip(self.spaces.items(), keys)}

    def contains(self, x) -> jax.Array:
        get = (lambda k: x[k]) if isinstance(x, Mapping) else (lambda k: getattr(x, k))
        inside = [space.contains(get(name)) for name, space in self.spaces.items()]
        return jnp.all(jnp.stack(inside))

    def __repr__(self) -> str:
        return f"Dict({self.spaces!r})"
