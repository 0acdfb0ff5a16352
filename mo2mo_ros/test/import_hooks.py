"""Run a function on a module the moment it is first imported, not before: the suite's settings
for torch and its guard on rclpy cost nothing to a run that never imports them."""
from __future__ import annotations

from collections.abc import Callable
import importlib.abc
import sys
from types import ModuleType


def when_imported(name: str, callback: Callable[[ModuleType], None]) -> None:
    """callback(module) once `name` is imported: now if it already is, else right after the
    import that first loads it has run the module (whoever imports it, whenever)."""
    if name in sys.modules:
        callback(sys.modules[name])
    else:
        sys.meta_path.insert(0, _AfterImport(name, callback))


class _AfterImport(importlib.abc.MetaPathFinder):
    """Finds `name` as the other finders do and has its loader call back after running it."""

    def __init__(self, name: str, callback: Callable[[ModuleType], None]):
        self.name, self.callback = name, callback

    def find_spec(self, fullname, path, target=None):
        if fullname != self.name:
            return None
        sys.meta_path.remove(self)      # once: and the finders below must not find this one
        for finder in sys.meta_path:
            spec = finder.find_spec(fullname, path, target) if hasattr(finder, 'find_spec') \
                else None
            if spec is not None:
                break
        else:
            return None
        loader, callback = spec.loader, self.callback
        exec_module = loader.exec_module

        def exec_then_call(module):
            exec_module(module)
            callback(module)
        loader.exec_module = exec_then_call     # this module's own loader object
        return spec
