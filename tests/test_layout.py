"""The package's layout: the environment side imports nothing of the learning side, no module
imports itself back through others (counting `TYPE_CHECKING` and function-local imports), and the
flat names of before the env/rl split still give the same module objects."""
import ast
import importlib
import os

import pytest

ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "jaxnav")


def _modules():
    """{dotted name: path} of every module of the package."""
    out = {}
    for folder, _, files in os.walk(ROOT):
        for f in files:
            if f.endswith(".py"):
                rel = os.path.relpath(os.path.join(folder, f), os.path.dirname(ROOT))[:-3].split(os.sep)
                out[".".join(rel[:-1] if rel[-1] == "__init__" else rel)] = os.path.join(folder, f)
    return out


def _imports(name, path, known):
    """The package's modules that `name` imports anywhere in its file (top level, functions,
    `if TYPE_CHECKING:`), resolved to real modules: `from a import b` counts `a.b` when b is a module."""
    package = name if path.endswith("__init__.py") else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(open(path).read())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            found |= {base} | {f"{base}.{a.name}" for a in node.names}
    return {m for m in found if m in known and m != name}


def _graph():
    mods = _modules()
    return {name: _imports(name, path, mods) for name, path in mods.items()}


def test_the_environment_side_imports_nothing_of_the_learning_side():
    graph = _graph()
    env_side = [m for m in graph if m == "jaxnav.env" or m.startswith("jaxnav.env.")]
    assert len(env_side) >= 10 and "jaxnav.rl.agents" in graph
    for m in env_side:
        assert not {i for i in graph[m] if i == "jaxnav.rl" or i.startswith("jaxnav.rl.")}, m
        # nor through the package's flat names (jaxnav.agents is jaxnav.rl.agents)
        assert "jaxnav" not in graph[m], m


def test_no_import_cycles():
    graph = _graph()
    # A package's __init__ runs before its submodules, so a submodule importing its own package
    # (or jaxnav's top level) is not a cycle; every other edge counts.
    edges = {m: {i for i in deps if not m.startswith(i + ".")} for m, deps in graph.items()}
    state, path = {}, []

    def visit(m):
        state[m] = "open"
        path.append(m)
        for i in sorted(edges[m]):
            if state.get(i) == "open":
                pytest.fail("import cycle: " + " -> ".join(path[path.index(i):] + [i]))
            if i not in state:
                visit(i)
        path.pop()
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m)


@pytest.mark.parametrize("old", ["geometry", "levels", "scenarios", "agents", "training", "evaluation"])
def test_there_are_no_flat_aliases_of_before_the_split(old):
    # One import path per module: `jaxnav.levels` and the like were aliases until 0.2.0 (CHANGELOG).
    import jaxnav

    with pytest.raises(ModuleNotFoundError):
        importlib.import_module(f"jaxnav.{old}")
    assert not hasattr(jaxnav, old)


def test_importing_any_module_or_the_command_lines_starts_no_xla_backend():
    # train.py sets the host device count and jax.distributed.initialize must come before the
    # backend starts: a jnp constant at module level anywhere in the package breaks both.
    import subprocess
    import sys

    # gymnax_env and peer_training are left out: `import gymnax` (rejax imports it) starts the backend.
    names = [n for n in sorted(_modules()) if n not in ("jaxnav.env.gymnax_env", "jaxnav.rl.peer_training")]
    names += ["train", "eval"]
    probe = ("import importlib, jax._src.xla_bridge as xb\n"
             f"for n in {names!r}:\n"
             "    importlib.import_module(n)\n"
             "    assert not xb.backends_are_initialized(), n\n")
    root = os.path.dirname(ROOT)
    done = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
