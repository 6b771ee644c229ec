"""The repository's scripts (scripts/, bench/) run inside the test's own process: loaded from their
files and called as `python <path> ARGS` calls them, without an interpreter (and its imports of
jax and matplotlib) started per call."""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib.util
import io
import os
import sys
from types import ModuleType

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@functools.cache
def load(path: str) -> ModuleType:
    """The script at `path` (relative to the repository root) as a module, e.g. `load("scripts/census.py")`."""
    name = os.path.splitext(path.replace("/", "_"))[0]
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, path))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@dataclasses.dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


def run(path: str, *args: str, check: bool = True) -> Result:
    """`python <path> *args` in this process: its exit status and what it printed. With `check`,
    a non-zero status raises AssertionError with the script's error output."""
    main = load(path).main
    out, err = io.StringIO(), io.StringIO()
    argv, sys.argv = sys.argv, [path, *map(str, args)]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main() or 0
            except SystemExit as exit_:  # argparse's errors, and scripts that end with sys.exit
                code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
                if not isinstance(exit_.code, (int, type(None))):
                    print(exit_.code, file=sys.stderr)
    finally:
        sys.argv = argv
    result = Result(code, out.getvalue(), err.getvalue())
    if check and code != 0:
        raise AssertionError(f"{path} {' '.join(map(str, args))} exited with {code}:\n{result.stderr[-3000:]}")
    return result
