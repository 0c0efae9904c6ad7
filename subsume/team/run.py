"""A team run: every robot an arena places, each its own :class:`~subsume.core.session.Session`
on one virtual-time loop and one shared simulated world.

Each robot has its own stack of behaviour tasks, its own bus and its own motor output, as a
one-robot run has; they share the loop (so one clock) and the world (so they see and push
each other). The sessions run side by side in placement order, and the loop runs their
callbacks in the order they were scheduled, so the same arena and seed give the same
traces, byte for byte. A robot whose run fails stops alone: the others run on.

>>> # TeamRun("examples/07_swarm/swarm.yaml", seed=1, duration_s=30).run_sync().to_json()
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import math
import signal
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from subsume.core.observer import Observer
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.errors import ConfigError
from subsume.schema.arena import ArenaConfig
from subsume.schema.robot import RobotConfig

__all__ = ["Member", "TeamResult", "TeamRun", "member_seed"]


def member_seed(seed: int, name: str) -> int:
    """The seed of robot ``name`` in a team run with ``seed``: its own random streams.

    >>> member_seed(1, "robot4_1") != member_seed(1, "robot4_2")
    True
    """
    digest = hashlib.sha256(f"{seed}:{name}".encode()).digest()
    return int.from_bytes(digest[:4], "big")


@dataclass(frozen=True)
class Member:
    """One robot of the team, as the arena file names it."""

    name: str
    file: Path
    config: RobotConfig
    pose: tuple[float, float, float] | None


def _where(doc: Any, arena_file: Path, loc: tuple[str | int, ...], message: str) -> str:
    if doc is not None:
        return str(doc.problem(loc, message))
    return f"{arena_file}: {'.'.join(str(p) for p in loc)}: {message}"


def team_members(arena: ArenaConfig, arena_file: Path, doc: Any = None) -> list[Member]:
    """The robots ``arena`` places, named and loaded (a bad robot file is a ConfigError;
    ``doc``, the arena file's document, locates the problem in it)."""
    from subsume.core.files import load_robot, resolve_relative

    members: list[Member] = []
    loaded: dict[Path, RobotConfig] = {}
    seen: set[str] = set()
    for i, entry in enumerate(arena.robots):
        path = resolve_relative(arena_file, entry.file)
        if path not in loaded:
            if not path.is_file():
                raise ConfigError(
                    [
                        _where(
                            doc,
                            arena_file,
                            ("robots", i, "file"),
                            f"no robot file {path} (paths are relative to the arena file)",
                        )
                    ]
                )
            loaded[path] = load_robot(path)
        config = loaded[path]
        base = entry.name or config.robot
        names = [base] if entry.count == 1 else [f"{base}_{i + 1}" for i in range(entry.count)]
        for name in names:
            if name in seen:
                raise ConfigError(
                    [
                        _where(
                            doc,
                            arena_file,
                            ("robots", i),
                            f"two robots are named {name}; give one another name:",
                        )
                    ]
                )
            seen.add(name)
            pose = None
            if entry.pose is not None:
                p = entry.pose
                pose = (p.x_m, p.y_m, math.radians(p.heading_deg))
            members.append(Member(name, path, config, pose))
    if not members:
        raise ConfigError(
            [_where(doc, arena_file, (), "this arena places no robots (add robots: [{file: ...}])")]
        )
    return members


@dataclass
class TeamResult:
    """What a team run did: each robot's result, and the team's figures."""

    seed: int
    arena: str
    robots: dict[str, RunResult]
    team: dict[str, Any]
    crashed: dict[str, str] = field(default_factory=dict)
    trace: str | None = None
    trace_sha256: str | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "seed": self.seed,
            "arena": self.arena,
            "robots": {name: r.to_json() for name, r in self.robots.items()},
            "team": self.team,
        }
        if self.trace is not None:
            out["trace"] = self.trace
            out["trace_sha256"] = self.trace_sha256
        return out


class _Figures(Observer):
    """One robot's share of the team figures: which lamps it reached, and when first."""

    def __init__(self, stop_on_failure: Any) -> None:
        self.lamps: set[int] = set()
        self.first_bulb_s: float | None = None
        self.failure: str | None = None
        #: The run's result, however it ended (a run that raised returns none).
        self.result: RunResult | None = None
        self._stop = stop_on_failure

    def end(self, result: RunResult) -> None:
        self.result = result

    def event(self, event: Any) -> None:
        kind = event.kind
        if kind == "bulb_reached":
            self.lamps.add(int(event.data.get("lamp", -1)))
            if self.first_bulb_s is None:
                self.first_bulb_s = event.time_s
        elif kind == "behaviour_failed" and self.failure is None:
            self.failure = f"{event.data.get('behaviour')}: {event.data.get('error')}"
            self._stop()


class TeamRun:
    """Every robot ``arena_file`` places, run together for ``duration_s`` seconds.

    ``trace``: a path for the team trace (see docs/multi-robot.md). ``stop_on_failure``: a
    behaviour that fails stops its robot (its body stays where it is, motors off); the
    others run on.
    """

    def __init__(
        self,
        arena_file: str | Path,
        *,
        seed: int = 0,
        duration_s: float = 300.0,
        trace: str | Path | None = None,
        force: bool = False,
        stop_on_failure: bool = True,
        arena: ArenaConfig | None = None,
        members: Sequence[Member] | None = None,
        observers: dict[str, Sequence[Observer]] | None = None,
    ) -> None:
        from subsume.backends.sim.sensors import derive_rng
        from subsume.backends.sim.team import TeamStepper, TeamWorld
        from subsume.team.placement import PlacementError, place_discs

        self.arena_file = Path(arena_file)
        from subsume.core.files import validate_arena
        from subsume.schema.loader import read_document

        # The arena file's document, to point at the line of a robot that does not load or fit.
        doc: Any = None
        if arena is None:
            doc = read_document(self.arena_file)
            arena = validate_arena(doc)
        elif members is None and self.arena_file.is_file():
            doc = read_document(self.arena_file)
        self.arena = arena
        self.seed = seed
        self.duration_s = duration_s
        self.members = (
            list(members) if members is not None else team_members(arena, self.arena_file, doc)
        )
        physics_dt_s = getattr(self.members[0].config.backend, "physics_dt_s", 0.01)
        self.world = world = TeamWorld(
            arena, seed, physics_dt_s=physics_dt_s, first_body=self.members[0].config.body
        )
        built = world.built
        obstacles = [
            *(
                (x, y, lamp.base_radius_m)
                for lamp, (x, y) in zip(arena.lamps, built.lamp_xy, strict=True)
            ),
            *(
                (x, y, b.footprint_radius_m())
                for b, (x, y) in zip(arena.buckets, built.bucket_xy, strict=True)
            ),
            *(
                (x, y, r.footprint_radius_m())
                for r, (x, y) in zip(arena.rocks, built.rock_xy, strict=True)
            ),
        ]
        walls = [(w.from_m, w.to_m, 0.5 * w.thickness_m) for w in arena.walls]
        try:
            poses = place_discs(
                arena.size_m,
                obstacles,
                walls,
                [m.pose for m in self.members],
                [m.config.body.radius_m for m in self.members],
                arena.placement.clearance_m,
                arena.placement.attempts,
                derive_rng(seed, "placement"),
                [m.name for m in self.members],
            )
        except PlacementError as exc:
            raise ConfigError([_where(doc, self.arena_file, ("robots",), str(exc))]) from None
        for m, pose in zip(self.members, poses, strict=True):
            world.add_robot(m.name, m.config, pose, member_seed(seed, m.name))
        self.stepper = stepper = TeamStepper(world)
        self._trace_target = None if trace is None else Path(trace)
        self._force = force
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self._traces: list[Any] = []
        if self._trace_target is not None:
            from subsume.team.trace import check_team_trace_target

            check_team_trace_target(self._trace_target, force=force, inputs=[self.arena_file])
            self._tmp = tempfile.TemporaryDirectory(prefix=".team-trace-")
        self.figures: dict[str, _Figures] = {}
        self.sessions: dict[str, Session] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        size = len(self.members)
        for i, (m, robot) in enumerate(zip(self.members, world.robots, strict=True)):
            backend = stepper.member(robot)
            backend.arena_file = str(self.arena_file)
            writer = None
            if self._tmp is not None:
                from subsume.core.trace import TraceWriter

                writer = TraceWriter(Path(self._tmp.name) / f"{i}.jsonl")
                self._traces.append(writer)
            figures = _Figures(self._stopper(m.name) if stop_on_failure else _nothing)
            self.figures[m.name] = figures
            session = Session(
                m.config,
                backend=backend,
                seed=member_seed(seed, m.name),
                duration_s=duration_s,
                trace=writer,
                robot_file=m.file,
                header={"team": {"robot": m.name, "index": i, "size": size, "seed": seed}},
                observers=[figures, *((observers or {}).get(m.name, ()))],
            )
            # One hang watchdog per robot would be one thread and one SIGUSR1 handler each,
            # put back out of order as the robots end: a team runs without them.
            session.runtime.watchdog.start = _not_armed  # type: ignore[method-assign]
            self.sessions[m.name] = session

    def request_stop_threadsafe(self, reason: str = "stopped") -> None:
        """End every robot's run at the next opportunity; callable from any thread."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        for session in self.sessions.values():
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
                loop.call_soon_threadsafe(session.request_stop, reason)

    def _stop_all(self, reason: str) -> None:
        for session in self.sessions.values():
            session.request_stop(reason)

    def _stopper(self, name: str) -> Any:
        def stop() -> None:
            self.sessions[name].request_stop("behaviour_failed")

        return stop

    async def _run_all(self) -> list[RunResult | BaseException]:
        # Not a TaskGroup: one robot's failure must not cancel the others.
        return await asyncio.gather(
            *(s.run() for s in self.sessions.values()), return_exceptions=True
        )

    def run_sync(self, *, handle_signals: bool = False, realtime: bool = False) -> TeamResult:
        """Run every robot on a loop of its own. ``handle_signals``: SIGHUP, SIGINT, SIGQUIT
        and SIGTERM stop every robot's run (each trace gets its end), as for one robot;
        ``realtime``: paced to the wall clock."""
        from subsume.backends.sim.team import TeamLoop

        loop = self._loop = TeamLoop(self.stepper, pace=1.0 if realtime else None)
        if handle_signals:
            asyncio.set_event_loop(loop)
            for sig in (signal.SIGHUP, signal.SIGINT, signal.SIGQUIT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    loop.add_signal_handler(sig, self._stop_all, sig.name.lower())
        wall0 = time.perf_counter()
        try:
            outcomes = loop.run_until_complete(self._run_all())
        finally:
            if handle_signals:
                asyncio.set_event_loop(None)
            loop.close()
        wall_s = time.perf_counter() - wall0
        robots: dict[str, RunResult] = {}
        crashed: dict[str, str] = {}
        for name, outcome in zip(self.sessions, outcomes, strict=True):
            if isinstance(outcome, RunResult):
                robots[name] = outcome
            else:
                crashed[name] = f"{type(outcome).__name__}: {outcome}"
                partial = self.figures[name].result
                if partial is not None:
                    robots[name] = partial
        result = TeamResult(
            seed=self.seed,
            arena=self.arena.name,
            robots=robots,
            team=self._team_figures(robots, crashed, wall_s),
            crashed=crashed,
        )
        if self._trace_target is not None:
            from subsume.team.trace import write_team_trace

            assert self._tmp is not None
            try:
                result.trace_sha256 = write_team_trace(
                    self._trace_target,
                    self,
                    [Path(w.path) for w in self._traces],
                    force=self._force,
                )
                result.trace = str(self._trace_target)
            finally:
                self._tmp.cleanup()
        return result

    def _team_figures(
        self, robots: dict[str, RunResult], crashed: dict[str, str], wall_s: float
    ) -> dict[str, Any]:
        lamps: set[int] = set()
        firsts: list[float | None] = []
        for f in self.figures.values():
            lamps |= f.lamps
            firsts.append(f.first_bulb_s)
        sim_s = max((r.sim_time_s for r in robots.values()), default=0.0)
        every = (
            None
            if any(t is None for t in firsts)
            else round(max(t for t in firsts if t is not None), 6)
        )
        stopped = {name: f.failure for name, f in self.figures.items() if f.failure is not None}
        return {
            "size": len(self.members),
            "sim_time_s": round(sim_s, 6),
            "wall_time_s": round(wall_s, 6),
            "realtime_factor": round(sim_s / wall_s, 3) if wall_s > 0 else None,
            "iterations": sum(r.iterations for r in robots.values()),
            "bulbs_reached": sum(
                int(r.metrics.get("bulbs_reached", 0) or 0) for r in robots.values()
            ),
            "lamps_reached": sorted(lamps),
            "all_bulbs_reached": len(lamps) == len(self.arena.lamps),
            "robots_reached_bulb": sum(t is not None for t in firsts),
            "every_robot_reached_bulb_s": every,
            "robot_contacts": self.world.robot_contacts,
            "bucket_contacts": sum(
                int(r.metrics.get("bucket_contacts", 0) or 0) for r in robots.values()
            ),
            "failures": {n: dict(r.failures) for n, r in robots.items() if r.failures},
            "stopped": stopped,
            "crashed": crashed,
        }


def _nothing() -> None:
    pass


def _not_armed(loop: Any) -> bool:
    return False
