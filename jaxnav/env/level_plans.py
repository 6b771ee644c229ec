"""Planning every level of a set, once and off the step path: what each level allows.

    plans = plan_levels(params, levels)          # {"solvable": (E,) bool, "shortest": (E,) m}
    ref = reference_plans(params, levels)        # `reference.Plan` of each level, NumPy leaves

`plan_levels` says whether each level can be won at all among its static obstacles
(`planning.reachable`, conservative) and how long its shortest path is
(`planning.shortest_path_length`); evaluations read SPL and the goal rate among the solvable
episodes off it. `reference_plans` are the plans the map-aware reference (`jaxnav.env.reference`)
flies. Both run one level function over the set with `map_levels`.
"""
from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.env import planning, reference
from jaxnav.env.levels import Level, num_levels
from jaxnav.env.navenv import EnvParams


def _level_figures(level, params):
    solvable = planning.reachable(level, params)
    # The field is the cost (10-20 ms a level on one CPU core); a closed level skips it.
    shortest = jax.lax.cond(solvable, lambda: planning.shortest_path_length(level, params),
                            lambda: jnp.float32(jnp.inf))
    return {"solvable": solvable, "shortest": shortest}


_level_figures_jit = jax.jit(_level_figures)
_reference_plan_jit = jax.jit(reference.plan)


def map_levels(fn, levels: Level, params: EnvParams, batch: int = 1) -> Any:
    """`fn(level, params)` of every level of a set (leading (E,) axis) -> its outputs stacked, NumPy.
    `batch` levels at a time under `vmap` (the last batch padded by repeating a level); batch 1 runs
    one jitted level after another. On the CPU one at a time is fastest: planning's fields are
    `while_loop`s, which under `vmap` run every level as long as the slowest one and slowed a
    batch of 16 to 4-5x the time per level (128 training-v1 levels; 2026-12-22, AMD EPYC). Compiled once per env
    sizes whatever E is."""
    host = jax.device_get(levels)
    E = num_levels(host)
    if batch <= 1:
        outs = [fn(jax.tree.map(lambda x: x[i], host), params) for i in range(E)]
        return jax.tree.map(lambda *xs: np.stack(xs), *jax.device_get(outs))
    many = jax.jit(jax.vmap(fn, in_axes=(0, None)))
    outs = []
    for lo in range(0, E, batch):
        idx = np.minimum(np.arange(lo, lo + batch), E - 1)
        outs.append(jax.tree.map(lambda x: x[: min(batch, E - lo)], many(jax.tree.map(lambda x: x[idx], host), params)))
    return jax.tree.map(lambda *xs: np.concatenate(xs), *jax.device_get(outs))


def plan_levels(params: EnvParams, levels: Level, batch: int = 1) -> dict:
    """Per level of a set (E,): `solvable` (bool, `planning.reachable`: True proves the level
    solvable among its static obstacles; conservative, so a level called closed may be open) and
    `shortest` (float, m: `planning.shortest_path_length`, ℓ̂ ≥ ℓ*, inf where not solvable).
    Computed once per level, off the step path; see `map_levels` for `batch`."""
    return map_levels(_level_figures_jit, levels, params, batch)


def reference_plans(params: EnvParams, levels: Level, batch: int = 1) -> reference.Plan:
    """`reference.plan` of every level (E,) -> a stack of plans (NumPy leaves); see `map_levels`."""
    return map_levels(_reference_plan_jit, levels, params, batch)
