"""Registers ``subsume/LightSeek-v0`` with Gymnasium as Gymnasium is imported.

Installed beside the package as a top-level module and imported from ``subsume-gym.pth``
at interpreter start-up. Gymnasium 1.x loads no plug-ins, so without this a plain
``gymnasium.make("subsume/LightSeek-v0")`` would need ``import subsume.gym`` first.

It costs next to nothing until Gymnasium is imported: at start-up it imports only ``sys``
(``importlib.abc`` alone would cost milliseconds in every interpreter) and puts a finder
on ``sys.meta_path`` that answers only for ``gymnasium``. Asked for it, the finder takes
itself off the path, lets the real finders find it, and once its module has run imports
``subsume.gym`` (which registers the id). Any failure is swallowed: a broken hook must
never break the interpreter's start or Gymnasium's import.
"""

# No ``from __future__ import annotations``: importing ``__future__`` is a module load at
# every start-up; the annotations are strings instead.
import sys

TYPE_CHECKING = False
if TYPE_CHECKING:
    from collections.abc import Sequence
    from importlib.machinery import ModuleSpec
    from types import ModuleType

__all__ = ["install"]


def _register() -> None:
    try:
        import importlib

        importlib.import_module("subsume.gym")
    except Exception:  # see the module docstring
        pass


class _Loader:
    """Gymnasium's own loader, then the registration."""

    def __init__(self, inner: object) -> None:
        self._inner = inner

    def create_module(self, spec: "ModuleSpec") -> "ModuleType | None":
        module: ModuleType | None = self._inner.create_module(spec)  # type: ignore[attr-defined]
        return module

    def exec_module(self, module: "ModuleType") -> None:
        self._inner.exec_module(module)  # type: ignore[attr-defined]
        _register()


class _Finder:
    def find_spec(
        self, name: str, path: "Sequence[str] | None", target: "ModuleType | None" = None
    ) -> "ModuleSpec | None":
        if name != "gymnasium":
            return None
        _uninstall()  # before looking: the finders after this one find Gymnasium itself
        try:
            import importlib.util

            spec = importlib.util.find_spec(name)
        except Exception:
            return None
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader)  # type: ignore[assignment]
        return spec


def _uninstall() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _Finder)]


def install() -> None:
    """Put the finder on ``sys.meta_path`` (or register at once if Gymnasium is loaded)."""
    if "gymnasium" in sys.modules:
        _register()
    elif not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())


install()
