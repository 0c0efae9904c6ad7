"""Many robots in one arena: the robots an arena file places, each its own session, on one
clock and in one simulated world (docs/multi-robot.md)."""

from __future__ import annotations

from subsume.team.run import Member, TeamResult, TeamRun, member_seed

__all__ = ["Member", "TeamResult", "TeamRun", "member_seed"]
