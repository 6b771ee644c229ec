"""Levels: the start of an episode as data, and level sets as files.

A `Level` is everything `NavEnv.reset_env` draws from its key: start, goal, heading, the obstacle
arrays, and the key of the reset observation's sensor noise. `reset_env(key)` is
`reset_to_level(sample_level(key))`, so

    env.reset(key, params) == env.reset_to_level(env.sample_level(key, params), params)

bit for bit (tested). The noise key is part of the level, so a level fixes the first observation
too; the noise of later observations comes from the step keys, as always.

A level set (a `Level` with a leading (N,) axis) is saved as a compressed `.npz`: one array per
field and a JSON `meta` entry with the format version, the world version, the scenario and the
env sizes (`meta_for`). `load` checks all of them and raises `ValueError` naming what is wrong.

    levels = jax.vmap(env.sample_level, in_axes=(0, None))(keys, params)
    jaxnav.env.levels.save("static3-v1.npz", levels, jaxnav.env.levels.meta_for(env, "static3-v1", seed=0))
    levels, meta = jaxnav.env.levels.load("static3-v1.npz", env=env, scenario="static3-v1")
"""
from __future__ import annotations

import json
import os
import zipfile
import zlib

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.env import scenarios
from jaxnav.env.navenv import Level, NavEnv

__all__ = ["FORMAT_VERSION", "Level", "check_meta", "field_specs", "from_polygons", "load", "meta_for", "num_levels",
           "save"]

FORMAT_VERSION = 1


def field_specs(max_obstacles: int, max_vertices: int) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Per-level shape and dtype of every field for these env sizes."""
    M, V = max_obstacles, max_vertices
    f32, i32, b = np.dtype(np.float32), np.dtype(np.int32), np.dtype(bool)
    return {"start": ((2,), f32), "goal": ((2,), f32), "yaw": ((), f32), "centres": ((M, 2), f32),
            "shapes": ((M, V, 2), f32), "num_vertices": ((M,), i32), "active": ((M,), b), "dynamic": ((M,), b),
            "velocity": ((M, 2), f32), "noise_key": ((2,), np.dtype(np.uint32))}


ENV_SIZES = ("num_beams", "beam_groups", "max_obstacles", "max_vertices", "placement_tries")


def meta_for(env: NavEnv, scenario: str, **extra) -> dict:
    """The metadata `save` needs: world, versioned scenario name, env sizes; plus `extra` (JSON)."""
    name = scenarios.full_name(scenario, env.world)
    if scenarios.world_of(name) != env.world:
        raise ValueError(f"scenario {name!r} belongs to world {scenarios.world_of(name)}, but env is world {env.world}")
    return {"world": env.world, "scenario": name, "env": {k: getattr(env, k) for k in ENV_SIZES}, **extra}


def num_levels(levels: Level) -> int:
    return int(np.shape(levels.start)[0])


def from_polygons(polygons, start, goal, max_obstacles: int = 12, max_vertices: int = 16, yaw: float = 0.0) -> Level:
    """A hand-built level: static obstacles from absolute counter-clockwise rings (a list of (n, 2),
    3 <= n <= max_vertices), start and goal (2,). Each obstacle's centre is its vertices' mean;
    the shapes are padded with vertex 0, as the environment's are."""
    M, V = max_obstacles, max_vertices
    if len(polygons) > M:
        raise ValueError(f"at most max_obstacles={M} polygons, got {len(polygons)}")
    centres, shapes, nv = np.zeros((M, 2), np.float32), np.zeros((M, V, 2), np.float32), np.full(M, 3, np.int32)
    for k, ring in enumerate(polygons):
        ring = np.asarray(ring, np.float64)
        if not 3 <= len(ring) <= V:
            raise ValueError(f"polygon {k} has {len(ring)} vertices; allowed 3..max_vertices={V}")
        centres[k] = ring.mean(0)
        shapes[k, : len(ring)] = ring - ring.mean(0)
        shapes[k, len(ring):] = shapes[k, 0]
        nv[k] = len(ring)
    active = np.arange(M) < len(polygons)
    return Level(start=jnp.asarray(start, jnp.float32), goal=jnp.asarray(goal, jnp.float32),
                 yaw=jnp.float32(yaw), centres=jnp.asarray(centres), shapes=jnp.asarray(shapes),
                 num_vertices=jnp.asarray(nv), active=jnp.asarray(active), dynamic=jnp.zeros(M, bool),
                 velocity=jnp.zeros((M, 2), jnp.float32), noise_key=jnp.zeros(2, jnp.uint32))


def take(levels: Level, index) -> Level:
    """Levels `index` (an int, slice or index array) of a level set."""
    return jax.tree.map(lambda x: x[index], levels)


def _key_data(x) -> np.ndarray:
    x = jnp.asarray(x) if not isinstance(x, np.ndarray) else x
    if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
        x = jax.random.key_data(x)
    return np.asarray(x)


def save(path: str, levels: Level, meta: dict) -> None:
    """Write a level set (leading (N,) axis; one unbatched level is saved as N = 1) to `path`
    (a compressed .npz). `meta` is `meta_for(env, scenario, ...)`: world, scenario, env sizes and
    anything else JSON can hold (seed, command); the format version is added here."""
    missing = [k for k in ("world", "scenario", "env") if k not in meta]
    if missing:
        raise ValueError(f"meta lacks {missing}; build it with jaxnav.env.levels.meta_for(env, scenario, ...)")
    arrays = {k: np.asarray(getattr(levels, k)) for k in Level.__dataclass_fields__ if k != "noise_key"}
    arrays["noise_key"] = _key_data(levels.noise_key)
    if arrays["start"].ndim == 1:
        arrays = {k: v[None] for k, v in arrays.items()}
    specs = field_specs(meta["env"]["max_obstacles"], meta["env"]["max_vertices"])
    _check_arrays(arrays, specs, "levels")
    meta = {"format": FORMAT_VERSION, **meta, "levels": int(arrays["start"].shape[0])}
    arrays["meta"] = np.array(json.dumps(meta))
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "wb") as f:  # np.savez_compressed would append .npz to a path without it
        np.savez_compressed(f, **arrays)


def load(path: str, env: NavEnv | None = None, scenario: str | None = None) -> tuple[Level, dict]:
    """Read a level set -> (Level with a leading (N,) axis, meta). With `env` (and `scenario`),
    the file must belong to that env's world and sizes (and that scenario). Raises ValueError
    naming the problem: not a file, not a level file, another format version, a missing field,
    a wrong shape or dtype, another world, sizes or scenario."""
    if not os.path.isfile(path):
        raise ValueError(f"{path!r} is not a file (a level set is one .npz file)")
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError("it holds a single array, not a .npz archive")
        with data:
            arrays = {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, zlib.error) as err:
        raise ValueError(f"{path!r} is not a level file (a .npz written by jaxnav.env.levels.save): {err}") from None
    if "meta" not in arrays:
        raise ValueError(f"{path!r} is not a level file: it has no 'meta' entry")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except json.JSONDecodeError as err:
        raise ValueError(f"{path!r}: its 'meta' entry is not JSON: {err}") from None
    if meta.get("format") != FORMAT_VERSION:
        raise ValueError(f"{path!r}: level format {meta.get('format')!r}, this jaxnav reads format {FORMAT_VERSION}")
    check_meta(meta, env, scenario, path)
    sizes = meta["env"]
    _check_arrays(arrays, field_specs(sizes["max_obstacles"], sizes["max_vertices"]), repr(path))
    levels = Level(**{k: jnp.asarray(v) for k, v in arrays.items() if k in Level.__dataclass_fields__})
    nv = np.asarray(levels.num_vertices)
    if nv.size and (nv.min() < 3 or nv.max() > sizes["max_vertices"]):
        raise ValueError(f"{path!r}: num_vertices must lie in [3, {sizes['max_vertices']}], "
                         f"got values in [{nv.min()}, {nv.max()}]")
    return levels, meta


def check_meta(meta: dict, env: NavEnv | None = None, scenario: str | None = None, path: str = "levels") -> None:
    """Raise ValueError unless `meta` (of a level file) is complete and, when given, belongs to
    `env`'s world and sizes and to `scenario` (a bare name: the file's world)."""
    for k in ("world", "scenario", "env"):
        if k not in meta:
            raise ValueError(f"{path!r}: meta lacks {k!r}")
    sizes = meta["env"]
    for k in ("max_obstacles", "max_vertices"):
        if not isinstance(sizes, dict) or not isinstance(sizes.get(k), int):
            raise ValueError(f"{path!r}: meta['env'] lacks the integer {k!r}")
    if env is not None:
        if meta["world"] != env.world:
            raise ValueError(f"{path!r} holds levels of world {meta['world']}, but the env is world {env.world}")
        for k in ENV_SIZES:
            if sizes.get(k) != getattr(env, k):
                raise ValueError(f"{path!r} was saved for {k}={sizes.get(k)}, but the env has {k}={getattr(env, k)}")
    if scenario is not None:
        want = scenarios.full_name(scenario, meta["world"])
        if meta["scenario"] != want:
            raise ValueError(f"{path!r} holds levels of {meta['scenario']}, not {want}")


def _check_arrays(arrays: dict, specs: dict, what: str) -> None:
    missing = [k for k in specs if k not in arrays]
    if missing:
        raise ValueError(f"{what}: missing field(s) {missing}")
    n = arrays["start"].shape[0] if arrays["start"].ndim else None
    for k, (shape, dtype) in specs.items():
        a = arrays[k]
        if a.shape != (n,) + shape:
            raise ValueError(f"{what}: field {k!r} has shape {a.shape}, expected (N,) + {shape} with N = {n}")
        if a.dtype != dtype:
            raise ValueError(f"{what}: field {k!r} has dtype {a.dtype}, expected {dtype}")
