""" "Did you mean" for a name that is not one of the known ones (a key, a param, a move).

>>> did_you_mean("radius_mm", ["radius_m", "wheel_base_m", "max_speed_m_s"])
"; did you mean 'radius_m'?"
>>> did_you_mean("xyz", ["radius_m"])
''
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["did_you_mean"]


def did_you_mean(name: object, known: Iterable[object]) -> str:
    """``; did you mean 'x'?`` for the closest of ``known`` to ``name``, or ``''``."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=1)
    return f"; did you mean '{close[0]}'?" if close else ""
