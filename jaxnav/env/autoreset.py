"""Auto-reset that costs what actually resets, under plain `jax.vmap`.

An auto-resetting `step` ends with "if done, start a new episode", written for one environment:

    obs, state = where_done(env.reset_env, done, key, obs, state, params)

Written naively (`select(done, reset_env(key, params), (obs, state))`), `jax.vmap` turns it into
a reset of *every* environment on *every* step, since a batched `select` evaluates both branches;
a reset here samples a whole map, several times dearer than a step. `where_done` gives that line a
batching rule (`jax.custom_batching.custom_vmap`): under `vmap` it gathers the environments that
finished, resets them `chunk` at a time in a `while_loop`, and scatters them back, so the cost
follows the number of episodes that end. Nested `vmap`s (seeds x environments) fold into one flat
batch first, so the chunks are shared by the whole grid. The results are those of the naive
`select`: the same `reset_fn` runs on the same keys and params, only on fewer rows. Discrete fields
agree exactly and floats to float32 rounding, because XLA may order a reduction inside the reset
differently for a different number of rows; with `chunk` equal to the batch it is bit for bit
(tests/test_env.py).

Reverse-mode autodiff flows through the kept branch (the cotangent of `obs`/`state` is zero where
an episode was reset); the reset branch gets none, as a fresh episode does not depend on the last.
"""
from __future__ import annotations

import functools
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp

from jaxnav._jaxutil import varying_like

# Resets per while-loop iteration, as a fraction of the flat batch. Smaller chunks waste fewer
# resets on environments that did not finish but pay the loop's per-iteration overhead more often.
# With random actions (3.8% of episodes end per step) at 1,024 environments on `training`, 1/16
# was the fastest of 1/8..1/128 in two runs (`python bench/env_throughput.py --chunks`: 84k and
# 83k steps/s, against 79k and 69k for 1/32, 61k and 52k for 1/8; the shared CPU is noisy).
CHUNK_FRACTION = 1 / 16


def where_done(reset_fn: Callable, done, key, obs, state, params, chunk: int | None = None) -> tuple[jax.Array, Any]:
    """`(obs, state)` where not `done`, else `reset_fn(key, params)`, for one environment.

    reset_fn(key, params) -> (obs, state), static and hashable (a bound method of a hashable env
    is); done () bool; key, obs, state, params: one environment's (params may hold Python
    scalars). `chunk` (static) overrides the resets per iteration under vmap (default: a
    `CHUNK_FRACTION` of the flat batch). -> obs, state."""
    if chunk is not None and (not isinstance(chunk, int) or chunk < 1):
        raise ValueError(f"chunk must be an integer >= 1 (resets per iteration) or None, got {chunk!r}")
    leaves, tree = jax.tree.flatten(params)
    return _single(reset_fn, chunk, tree)(done, key, obs, state, [jnp.asarray(p) for p in leaves])


@functools.lru_cache(maxsize=None)
def _single(reset_fn, chunk, tree):
    """The one-environment function over params' leaves: a `cond`, so that an unbatched step
    resets only when done."""

    @jax.custom_vjp
    @jax.custom_batching.custom_vmap
    def f(done, key, obs, state, leaves):
        return jax.lax.cond(done, lambda: reset_fn(key, jax.tree.unflatten(tree, leaves)), lambda: (obs, state))

    @f.def_vmap
    def rule(axis_size, in_batched, done, key, obs, state, leaves):
        b_done, b_key, b_obs, b_state, b_leaves = in_batched
        grow = lambda x, b: x if b else jnp.broadcast_to(x, (axis_size,) + jnp.shape(x))
        done, key = grow(done, b_done), grow(key, b_key)
        obs, state = jax.tree.map(grow, obs, b_obs), jax.tree.map(grow, state, b_state)
        axes = tuple(0 if b else None for b in b_leaves)
        out = _rows(reset_fn, chunk, tree, axes)(done, key, obs, state, leaves)
        return out, jax.tree.map(lambda _: True, out)

    def fwd(done, key, obs, state, leaves):
        return f(done, key, obs, state, leaves), done

    def bwd(done, g):
        # float0 is the cotangent type of integer and boolean leaves; it carries no values.
        keep = lambda t: t if t.dtype == jax.dtypes.float0 else jnp.where(done, jnp.zeros_like(t), t)
        return None, None, *jax.tree.map(keep, g), None

    f.defvjp(fwd, bwd)
    return f


@functools.lru_cache(maxsize=None)
def _rows(reset_fn, chunk, tree, axes):
    """The batched function over a flat batch of B environments: done (B,), key (B, ...), obs and
    state leaves (B, ...), params leaves (B, ...) where `axes` says 0, shared where None. Its own
    batching rule folds an outer vmap axis into B, so any nesting depth is one flat batch."""
    reset = jax.vmap(lambda k, leaves: reset_fn(k, jax.tree.unflatten(tree, leaves)), in_axes=(0, list(axes)))

    @jax.custom_batching.custom_vmap
    def rows(done, key, obs, state, leaves):
        B = done.shape[0]
        if B == 1:  # a cond; in the loop below XLA would see key[idx] = key[0] and hoist the reset out
            return jax.lax.cond(done[0], lambda: reset(key, leaves), lambda: (obs, state))
        C = min(B, chunk or max(1, math.ceil(B * CHUNK_FRACTION)))
        # The finished environments first (in order), then padding that the last chunk may read.
        order = jnp.concatenate([jnp.argsort(~done, stable=True), jnp.zeros(C, jnp.int32)])
        n_done = jnp.sum(done)

        def body(carry):
            i, obs, state = carry
            idx = jax.lax.dynamic_slice(order, (i * C,), (C,))
            obs_re, state_re = reset(key[idx], [p if a is None else p[idx] for p, a in zip(leaves, axes)])
            dest = jnp.where(i * C + jnp.arange(C) < n_done, idx, B)  # B is out of range: dropped
            put = lambda a, b: a.at[dest].set(b, mode="drop")
            return i + 1, jax.tree.map(put, obs, obs_re), jax.tree.map(put, state, state_re)

        start = varying_like((obs, state), done, key, obs, state, leaves)
        _, obs, state = jax.lax.while_loop(lambda c: c[0] * C < n_done, body, (jnp.int32(0), *start))
        return obs, state

    @rows.def_vmap
    def rule(axis_size, in_batched, done, key, obs, state, leaves):
        S, B = axis_size, done.shape[-1]
        b_done, b_key, b_obs, b_state, b_leaves = in_batched

        def fold(x, b):  # (S, B, ...) or (B, ...) -> (S·B, ...)
            x = x if b else jnp.broadcast_to(x, (S,) + jnp.shape(x))
            return x.reshape((S * B,) + x.shape[2:])

        def fold_leaf(p, b, a):  # -> leaf, its axis in the flat batch
            if a is None and not b:
                return p, None
            if a is None:  # one value per outer row: repeat it for the B inner rows
                p = jnp.broadcast_to(p[:, None], (S, B) + p.shape[1:])
                return p.reshape((S * B,) + p.shape[2:]), 0
            return fold(p, b), 0

        done, key = fold(done, b_done), fold(key, b_key)
        obs, state = jax.tree.map(fold, obs, b_obs), jax.tree.map(fold, state, b_state)
        folded = [fold_leaf(p, b, a) for p, b, a in zip(leaves, b_leaves, axes)]
        out = _rows(reset_fn, chunk, tree, tuple(a for _, a in folded))(
            done, key, obs, state, [p for p, _ in folded])
        out = jax.tree.map(lambda x: x.reshape((S, B) + x.shape[1:]), out)
        return out, jax.tree.map(lambda _: True, out)

    return rows
