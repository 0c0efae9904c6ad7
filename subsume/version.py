"""The versions a run records: subsume's own and those of the libraries that shape a trace.

A leaf: it imports nothing of subsume, so any module may ask it.

>>> versions()["subsume"] == __version__
True
"""

from __future__ import annotations

import importlib.metadata

__all__ = ["__version__", "versions"]

__version__ = "0.1.0"


def _version_of(distribution: str) -> str:
    # From the installed metadata: importing numpy or pymunk here would cost the header
    # (written as the run's clock starts) a tenth of a second.
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def versions() -> dict[str, str]:
    """subsume's version and those of pymunk, numpy and pydantic (``unknown`` if absent)."""
    return {
        "subsume": __version__,
        **{name: _version_of(name) for name in ("pymunk", "numpy", "pydantic")},
    }
