"""The reusable behaviour library; importing it registers every built-in type."""

from __future__ import annotations

from subsume.behaviours.bump_escape import BumpEscape
from subsume.behaviours.keep_clear import KeepClear
from subsume.behaviours.light_seek import LightSeek
from subsume.behaviours.line_follow import LineFollow
from subsume.behaviours.obstacle_detour import ObstacleDetour
from subsume.behaviours.passage import Passage
from subsume.behaviours.policy import Policy
from subsume.behaviours.proximity_avoid import ProximityAvoid
from subsume.behaviours.random_walk import RandomWalk
from subsume.behaviours.rear_guard import RearGuard
from subsume.behaviours.slip_recovery import SlipRecovery
from subsume.behaviours.wall_follow import WallFollow

__all__ = [
    "BumpEscape",
    "KeepClear",
    "LightSeek",
    "LineFollow",
    "ObstacleDetour",
    "Passage",
    "Policy",
    "ProximityAvoid",
    "RandomWalk",
    "RearGuard",
    "SlipRecovery",
    "WallFollow",
]
