"""Import-time hooks: run a function right after a module is first imported, without importing
it now (`after_import`), and give modules a second name (`alias`)."""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from typing import Callable


class _Loader(importlib.abc.Loader):
    """The module's own loader, then `then()`; everything else is the inner loader's."""

    def __init__(self, inner, then: Callable[[], None]):
        self._inner, self._then = inner, then

    def create_module(self, spec):
        return self._inner.create_module(spec)

    def exec_module(self, module) -> None:
        self._inner.exec_module(module)
        self._then()

    def __getattr__(self, name):
        return getattr(self._inner, name)


class _Finder(importlib.abc.MetaPathFinder):
    def __init__(self, name: str, then: Callable[[], None]):
        self.name, self.then = name, then

    def find_spec(self, fullname, path=None, target=None):
        if fullname != self.name:
            return None
        sys.meta_path.remove(self)  # one shot: the normal finders locate the module
        spec = importlib.util.find_spec(fullname)
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader, self.then)
        return spec


def after_import(name: str, then: Callable[[], None]) -> None:
    """Call `then()` once top-level module `name` has been imported (now if it already is)."""
    if sys.modules.get(name) is not None:
        then()
    elif not any(isinstance(f, _Finder) and f.name == name for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder(name, then))


class _AliasLoader(importlib.abc.Loader):
    """Loads a name as the module imported under another name: one module object, two names."""

    def __init__(self, target: str):
        self.target = target

    def create_module(self, spec):
        module = importlib.import_module(self.target)
        self._own_spec = module.__spec__
        return module

    def exec_module(self, module) -> None:
        module.__spec__ = self._own_spec  # the import system set the alias's spec on it


class _AliasFinder(importlib.abc.MetaPathFinder):
    def __init__(self, names: dict[str, str]):
        self.names = dict(names)

    def find_spec(self, fullname, path=None, target=None):
        for old, new in self.names.items():
            if fullname == old or fullname.startswith(old + "."):  # an aliased package's submodules too
                return importlib.util.spec_from_loader(fullname, _AliasLoader(new + fullname[len(old):]))
        return None


def alias(names: dict[str, str]) -> None:
    """Make `import old` (and `import old.sub`) give the module `new` itself, for each `old: new`.
    Nothing is imported now; `sys.modules[old] is sys.modules[new]` once either is used."""
    if not any(isinstance(f, _AliasFinder) and f.names == names for f in sys.meta_path):
        sys.meta_path.insert(0, _AliasFinder(names))
