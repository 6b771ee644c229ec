"""Spaces in gymnax's shape: a box that can sample and check membership."""
from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp


class Box:
    """A box `[low, high]^shape` of `dtype`, the same interface as `gymnax.environments.spaces.Box`."""

    def __init__(self, low: float, high: float, shape: Sequence[int], dtype=jnp.float32):
        self.low = low
        self.high = high
        self.shape = tuple(shape)
        self.dtype = dtype

    def sample(self, rng: jax.Array) -> jax.Array:
        return jax.random.uniform(rng, self.shape, minval=self.low, maxval=self.high).astype(self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        return jnp.logical_and(jnp.all(x >= self.low), jnp.all(x <= self.high))

    def __repr__(self) -> str:
        return f"Box(low={self.low}, high={self.high}, shape={self.shape}, dtype={jnp.dtype(self.dtype).name})"
