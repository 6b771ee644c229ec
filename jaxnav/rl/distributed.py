"""Devices and processes: the seed rows sharded over the devices, and one process per host
(`jax.distributed` set-up and the few host-side helpers that differ).

On one machine, `use_every_core` gives XLA one host device per CPU core, `seed_sharding` shards
the seed (or sweep) rows over the devices and `on_each_device` runs each device's rows on their
own, with no communication.

A single-process run is the N = 1 case of the same code: every helper here is the plain
single-process operation when `jax.process_count() == 1`.

    distributed.initialize("10.0.0.1:1234", num_processes=2, process_id=0)   # before any jax work
    distributed.initialize(auto=True)       # what jax.distributed.initialize() detects (SLURM, ...)

The seed (and sweep) rows are then sharded over the global mesh (`seed_sharding`); each
process computes its own rows; `to_host` gathers results for logging; only the main process
(index 0) writes files and prints; checkpoints are orbax's multi-host checkpoints, written by all
processes into the run folder, which must therefore be on a file system every host sees.
"""
from __future__ import annotations

import hashlib
import os
import socket
import sys
import time
from typing import Any, Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def use_every_core() -> None:
    """Give XLA one host device per CPU core, so that `seed_sharding` runs the seeds' shards in
    parallel (XLA runs one program's many small ops on one thread; `bench/train_throughput.py`
    measures 1.7x for TD3 and 1.9x for TAO-TD3 updates on 2 cores). Takes effect only if called
    before jax's first computation; an `XLA_FLAGS` of the user's own wins; GPUs are unaffected."""
    os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}")


def seed_sharding(seeds: int, devices=None) -> NamedSharding:
    """Shard the leading (seed, or sweep row) axis over the most devices that divide `seeds`; on
    one device this is plain vmap. `on_each_device` then runs each device's rows on their own.
    `devices` defaults to every device of every process (`jax.distributed`): each process then
    holds an equal block of rows on the same number of its own devices."""
    devices = jax.devices() if devices is None else list(devices)
    processes = sorted({d.process_index for d in devices})
    if len(processes) == 1:
        n = max(d for d in range(1, len(devices) + 1) if seeds % d == 0)
        chosen = devices[:n]
    else:
        if seeds % len(processes):
            raise ValueError(f"{seeds} seeds (x configurations) do not divide over {len(processes)} processes; "
                             f"use a multiple of {len(processes)}")
        own = [[d for d in devices if d.process_index == p] for p in processes]
        per_process = seeds // len(processes)
        k = max(k for k in range(1, min(map(len, own)) + 1) if per_process % k == 0)
        chosen = [d for mine in own for d in mine[:k]]
    return NamedSharding(Mesh(np.array(chosen), ("seed",)), PartitionSpec("seed"))


def on_each_device(fn, sharding: NamedSharding, in_specs=None) -> Callable:
    """`fn` (vmapped over rows) run by each device of `sharding` on its own rows, with no
    communication (`shard_map`). Under plain sharding, a vmapped `while_loop` (an episode's steps)
    needs every device's rows at every iteration to decide whether to go on, so the devices
    wait for each other at every environment step; here each device's loop ends with its own
    rows. `in_specs` default: every argument sharded by rows like the outputs."""
    rows = sharding.spec
    return jax.shard_map(fn, mesh=sharding.mesh, in_specs=rows if in_specs is None else in_specs,
                         out_specs=rows, check_vma=False)


def initialize(coordinator: str | None = None, num_processes: int | None = None, process_id: int | None = None,
               auto: bool = False, timeout: int = 300, log=print) -> None:
    """Join (or, as process 0, host) the run's processes. No arguments: single process, nothing
    to do. `timeout` (s) bounds the wait for the coordinator and the other processes, and how
    long a lost process goes unnoticed; past it the run stops with an error instead of hanging.
    On CPUs the collectives go over gloo (TCP)."""
    explicit = (coordinator, num_processes, process_id)
    if auto and any(v is not None for v in explicit):
        raise ValueError("--distributed-auto detects the processes itself; "
                         "leave out --coordinator, --num-processes and --process-id")
    if not auto and all(v is None for v in explicit):
        return
    if not isinstance(timeout, int) or timeout < 1:
        raise ValueError(f"--distributed-timeout must be an integer >= 1 (seconds), got {timeout!r}")
    if not auto:
        if any(v is None for v in explicit):
            raise ValueError("a multi-process run needs all of --coordinator HOST:PORT, --num-processes N "
                             "and --process-id I")
        host, _, port = coordinator.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"--coordinator must be HOST:PORT (e.g. 10.0.0.1:1234), got {coordinator!r}")
        if not isinstance(num_processes, int) or num_processes < 1:
            raise ValueError(f"--num-processes must be an integer >= 1, got {num_processes!r}")
        if not isinstance(process_id, int) or not 0 <= process_id < num_processes:
            raise ValueError(f"--process-id must be in [0, {num_processes - 1}] for {num_processes} processes, "
                             f"got {process_id!r}")
        if num_processes == 1:
            return  # one process: the plain run
        if process_id > 0:
            # jax aborts the process (no Python error) when the coordinator cannot be reached; look first.
            _wait_for(host, int(port), timeout)
    # CPU collectives over TCP; only the CPU backend reads this, so accelerators are unaffected.
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    log(f"jax.distributed: process {process_id if not auto else '(auto)'} of {num_processes or '(auto)'}, coordinator "
        f"{coordinator or '(auto)'}; waiting up to {timeout} s for every process (a process count that differs "
        "between the commands, or a process that never starts, ends the wait with DEADLINE_EXCEEDED)", flush=True)
    kwargs = {} if auto else dict(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)
    jax.distributed.initialize(**kwargs, initialization_timeout=timeout, heartbeat_timeout_seconds=timeout,
                               shutdown_timeout_seconds=timeout)
    if not auto and jax.process_count() != num_processes:
        raise ValueError(f"--num-processes {num_processes}, but the coordinator {coordinator} "
                         f"runs {jax.process_count()} processes: give every process the same --num-processes")


def add_arguments(parser) -> None:
    """The command-line flags of `initialize` (train.py and eval.py)."""
    g = parser.add_argument_group("several processes, one per host "
                                  "(jax.distributed; docs/training.md, \"Several processes, several machines\")")
    g.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="process 0's address, the same for every process")
    g.add_argument("--num-processes", type=int, default=None, help="processes in the run")
    g.add_argument("--process-id", type=int, default=None, help="this process, 0 .. N-1 (0 writes the files)")
    g.add_argument("--distributed-auto", action="store_true",
                   help="let jax.distributed.initialize() detect the processes (SLURM, ...)")
    g.add_argument("--distributed-timeout", type=int, default=300,
                   help="seconds to wait for the other processes, and to notice a lost one (default: 300)")


def initialize_from(args) -> None:
    """`initialize` with the flags of `add_arguments`; its messages go to stderr."""
    initialize(args.coordinator, args.num_processes, args.process_id, args.distributed_auto, args.distributed_timeout,
               log=lambda *a, **k: print(*a, **k, file=sys.stderr))


def place(tree, sharding) -> Any:
    """`jax.device_put` of values that every process holds alike (host or local arrays) onto a
    sharding that may span processes; each process keeps its own part. Arrays that already span
    processes are left to `device_put` as they are."""
    def host(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return x
        x = np.asarray(x)  # in jax's own dtype: device_put compares the processes' values after the cast
        return x.astype(jax.dtypes.canonicalize_dtype(x.dtype))
    return jax.device_put(jax.tree.map(host, tree), sharding)


def replicate(tree, mesh) -> Any:
    """Every process's identical values replicated over `mesh`; unchanged in a single process."""
    return tree if jax.process_count() == 1 else place(tree, NamedSharding(mesh, PartitionSpec()))


def _wait_for(host: str, port: int, timeout: int) -> None:
    deadline = time.time() + timeout
    while True:
        try:
            socket.create_connection((host, port), timeout=2).close()
            return
        except OSError as err:
            if time.time() > deadline:
                raise ConnectionError(f"cannot reach the coordinator {host}:{port} within {timeout} s ({err}); start "
                                      "process 0 with the same --coordinator, or raise --distributed-timeout") from None
            time.sleep(0.5)


def is_main() -> bool:
    """The process that writes files and prints (process 0; the only one in a plain run)."""
    return jax.process_index() == 0


def to_host(tree) -> Any:
    """Every row of (possibly) sharded arrays as numpy, on every process."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)


def barrier(name: str) -> None:
    """Wait until every process gets here (nothing to wait for in a plain run)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def check_same(text: str, what: str) -> None:
    """Raise ValueError unless every process passes the same `text` (e.g. its run settings)."""
    if jax.process_count() == 1:
        return
    from jax.experimental import multihost_utils

    digest = np.frombuffer(hashlib.sha256(text.encode()).digest()[:8], np.int32)
    every = multihost_utils.process_allgather(digest)
    if not (every == every[0]).all():
        differ = sorted({int(i) for i in np.nonzero((every != every[0]).any(-1))[0]})
        raise ValueError(f"the processes were started with different {what} "
                         f"(process(es) {differ} differ from process 0); "
                         "run the same command on every host, changing only --process-id")


def exit_code(code: int) -> int:
    """Flush and leave; in a multi-process run that failed, skip jax's shutdown barrier (it would
    wait for the other processes' timeout)."""
    sys.stdout.flush()
    sys.stderr.flush()
    if code and jax.process_count() > 1:
        os._exit(code)
    return code
