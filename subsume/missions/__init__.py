"""Missions: what a run scores, declared by the arena (``mission: {type: ...}``).

Built-ins: ``lamps`` (robot4's bulbs, bucket contacts, stuck and trapped), ``explore`` (rooms
visited and floor covered), ``course`` (laps of a taped course, time on the line,
collisions) and ``none``. A third-party package adds one under the entry-point group
``subsume.missions``.
"""

from __future__ import annotations

from subsume.missions.base import Metric, Mission, MissionConfig

__all__ = ["Metric", "Mission", "MissionConfig"]
