"""Test-session settings. Most of the suite's time is XLA compilation of small programs; LLVM's
optimisation level does not change what is computed, only how fast the compiled code runs, so
the tests compile at level 0 (benchmarks in bench/ do not).

Many tests compile the same program again (every module starts from cleared caches, and the
subprocess tests start new processes), so the session keeps JAX's persistent compilation cache in
a fresh folder of its own: a program compiled once is loaded, not recompiled, by later tests and
by the processes they start (they inherit the environment). A cached executable is the one that
was compiled, so nothing computed changes; the folder is new each session, so no test reads a
program compiled by an older checkout."""
import atexit
import os
import shutil
import tempfile

os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")
_cache = tempfile.mkdtemp(prefix="jaxnav-test-xla-cache-")
os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
atexit.register(shutil.rmtree, _cache, ignore_errors=True)

import jax  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _drop_compiled_programs_after_each_module():
    """Free every module's compiled programs when it ends. One pytest process compiles hundreds of
    programs; in session 8 a full-suite run aborted inside XLA's compiler (SIGABRT, no message) at
    a program that compiles fine when its module runs alone, so no module inherits the others'."""
    yield
    jax.clear_caches()
