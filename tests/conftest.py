"""Test-session settings. Most of the suite's time is XLA compilation of small programs; LLVM's
optimisation level does not change what is computed, only how fast the compiled code runs, so
the tests compile at level 0 (benchmarks in bench/ do not)."""
import os

os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")

import jax  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _drop_compiled_programs_after_each_module():
    """Free every module's compiled programs when it ends. One pytest process compiles hundreds of
    programs; in session 8 a full-suite run aborted inside XLA's compiler (SIGABRT, no message) at
    a program that compiles fine when its module runs alone, so no module inherits the others'."""
    yield
    jax.clear_caches()
