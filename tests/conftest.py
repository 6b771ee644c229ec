"""Test-session settings. Most of the suite's time is XLA compilation of small programs; LLVM's
optimisation level does not change what is computed, only how fast the compiled code runs, so
the tests compile at level 0 (benchmarks in bench/ do not)."""
import os

os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")
