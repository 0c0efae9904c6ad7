"""Registers ``subsume/LightSeek-v0`` with Gymnasium as Gymnasium is imported.

Installed beside the package as a top-level module and imported from ``subsume-gym.pth``
at interpreter start-up. Gymnasium 1.x loads no plug-ins, so without this a plain
``gymnasium.make("subsume/LightSeek-v0")`` would need ``import subsume.gym`` first.

It costs nothing until Gymnasium is imported: a finder on ``sys.meta_path`` answers only
for ``gymnasium``, lets the real finders find it, and once its module has run, imports
``subsume.gym`` (which registers the id) and takes itself off the path. Any failure is
swallowed: a broken hook must never break the interpreter's start or Gymnasium's import.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import Any

__all__ = ["install"]


class _Loader(importlib.abc.Loader):
    def __init__(self, inner: importlib.abc.Loader) -> None:
        self._inner = inner

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self._inner.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._inner.exec_module(module)
        with contextlib.suppress(Exception):  # see the module docstring
            importlib.import_module("subsume.gym")


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(
        self, name: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if name != "gymnasium":
            return None
        _uninstall()  # before looking: the finders after this one find Gymnasium itself
        try:
            spec = importlib.util.find_spec(name)
        except Exception:
            return None
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader)
        return spec


def _uninstall() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _Finder)]


def install() -> Any:
    """Put the finder on ``sys.meta_path`` (or register at once if Gymnasium is loaded)."""
    if "gymnasium" in sys.modules:
        with contextlib.suppress(Exception):  # see the module docstring
            importlib.import_module("subsume.gym")
        return None
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
    return None


install()
