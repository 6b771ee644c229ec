"""Test-session settings. Most of the suite's time is XLA compilation of small programs; LLVM's
optimisation level does not change what is computed, only how fast the compiled code runs, so
the tests compile at level 0 (benchmarks in bench/ do not).

Many tests compile the same program again (in another module, or in the processes that the
subprocess tests start), so the session keeps JAX's persistent compilation cache in
a fresh folder of its own: a program compiled once is loaded, not recompiled, by later tests of the
same pytest process and by the processes they start (they inherit the environment); each
pytest-xdist worker has a sub-folder of its own. A cached executable is the one that was compiled, so nothing
computed changes; the folder is new each session, so no test reads a program compiled by an
older checkout.

Tiers: `-m "not slow"` leaves out the tests marked `slow` (whole training programs, several
processes, full-optimisation compiles): every module's unit tests stay in the fast tier."""
import atexit
import collections
import json
import os
import shutil
import tempfile
import time

os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")
if "JAXNAV_TEST_XLA_CACHE" not in os.environ:  # the first process of the session (not an xdist worker)
    os.environ["JAXNAV_TEST_XLA_CACHE"] = tempfile.mkdtemp(prefix="jaxnav-test-xla-cache-")
    atexit.register(shutil.rmtree, os.environ["JAXNAV_TEST_XLA_CACHE"], ignore_errors=True)
# Each xdist worker keeps its own sub-folder: a worker runs whole files one after another, so a
# test that counts the entries its programs add (test_chunks.py) sees only its own.
_worker = os.path.join(os.environ["JAXNAV_TEST_XLA_CACHE"], os.environ.get("PYTEST_XDIST_WORKER", "main"))
os.makedirs(_worker, exist_ok=True)
os.environ["JAX_COMPILATION_CACHE_DIR"] = _worker

import pytest  # noqa: E402


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: compiles a whole training program, starts processes, or compiles at "
                                       "full optimisation (left out by -m 'not slow')")


# JAXNAV_TEST_COMPILE_REPORT=FILE: one JSON line per test (setup, call and teardown together) with
# its wall-clock and JAX's own accounting of what it spent tracing, lowering and compiling, and its
# persistent-cache hits and misses: where the suite's time goes (docs/performance.md).
_REPORT = os.environ.get("JAXNAV_TEST_COMPILE_REPORT")
_EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace",
           "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
           "/jax/core/compile/backend_compile_duration": "compile",
           "/jax/compilation_cache/cache_hits": "cache_hits", "/jax/compilation_cache/cache_misses": "cache_misses"}
_totals: collections.Counter = collections.Counter()
if _REPORT:
    from jax import monitoring

    monitoring.register_event_duration_secs_listener(
        lambda event, secs, **_: _totals.update({_EVENTS[event]: secs}) if event in _EVENTS else None)
    monitoring.register_event_listener(
        lambda event, **_: _totals.update({_EVENTS[event]: 1}) if event in _EVENTS else None)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    if not _REPORT:
        yield
        return
    before, start = dict(_totals), time.perf_counter()
    yield
    row = {"test": item.nodeid, "wall": round(time.perf_counter() - start, 2),
           **{k: round(v - before.get(k, 0), 2) for k, v in _totals.items()}}
    with open(_REPORT, "a") as f:
        f.write(json.dumps(row) + "\n")
