"""subsume-beacon: an infrared beacon finder, a behaviour that homes on it, and a backend
that replays a recorded run's sensor readings.

Installed, these are the sensor kind ``beacon``, the behaviour type ``home_on_beacon`` and
the backend ``replay`` (entry points in this package's ``pyproject.toml``).
"""

from __future__ import annotations
