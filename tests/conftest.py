"""Test-session settings. Most of the suite's time is XLA compilation of small programs; LLVM's
optimisation level does not change what is computed, only how fast the compiled code runs, so
the tests compile at level 0 (benchmarks in bench/ do not).

Many tests compile the same program again (every module starts from cleared caches, and the
subprocess tests start new processes), so the session keeps JAX's persistent compilation cache in
a fresh folder of its own: a program compiled once is loaded, not recompiled, by later tests of the
same pytest process and by the processes they start (they inherit the environment); each
pytest-xdist worker has a sub-folder of its own. A cached executable is the one that was compiled, so nothing
computed changes; the folder is new each session, so no test reads a program compiled by an
older checkout.

Tiers: `-m "not slow"` leaves out the tests marked `slow` (whole training programs, several
processes, full-optimisation compiles): every module's unit tests stay in the fast tier."""
import atexit
import os
import shutil
import tempfile

os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")
if "JAXNAV_TEST_XLA_CACHE" not in os.environ:  # the first process of the session (not an xdist worker)
    os.environ["JAXNAV_TEST_XLA_CACHE"] = tempfile.mkdtemp(prefix="jaxnav-test-xla-cache-")
    atexit.register(shutil.rmtree, os.environ["JAXNAV_TEST_XLA_CACHE"], ignore_errors=True)
# Each xdist worker keeps its own sub-folder: a worker runs whole files one after another, so a
# test that counts the entries its programs add (test_chunks.py) sees only its own.
_worker = os.path.join(os.environ["JAXNAV_TEST_XLA_CACHE"], os.environ.get("PYTEST_XDIST_WORKER", "main"))
os.makedirs(_worker, exist_ok=True)
os.environ["JAX_COMPILATION_CACHE_DIR"] = _worker

import jax  # noqa: E402
import pytest  # noqa: E402


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: compiles a whole training program, starts processes, or compiles at "
                                       "full optimisation (left out by -m 'not slow')")


@pytest.fixture(autouse=True, scope="module")
def _drop_compiled_programs_after_each_module():
    """Free every module's compiled programs when it ends. One pytest process compiles hundreds of
    programs; once a full-suite run aborted inside XLA's compiler (SIGABRT, no message) at a
    program that compiles fine when its module runs alone, so no module inherits the others'."""
    yield
    jax.clear_caches()
