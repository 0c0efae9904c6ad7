"""One episode of a batch: a pure function of (robot data, arena data, seed, duration).

:func:`run_episode` runs in worker processes (a local process pool or Dask workers), so it
and its argument and result are plain, picklable module-level objects. It never raises for
a failure of the episode itself: the error is returned in :attr:`EpisodeResult.error`.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from subsume.missions.base import MetricValue

__all__ = [
    "DEFAULT_EPISODE_TIMEOUT_S",
    "EpisodeResult",
    "EpisodeSpec",
    "describe",
    "failed_result",
    "run_episode",
    "run_episodes",
    "timed_out",
    "wall_limit",
    "worker_init",
]

#: A robot4 episode of 300 simulated seconds takes about a second of wall time; one still
#: running after five minutes is stuck (a behaviour that never lets go), not slow.
DEFAULT_EPISODE_TIMEOUT_S = 300.0


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything an episode depends on, and where it belongs in the batch."""

    #: Index of the combination (of sweep values and arena) this episode belongs to.
    combination: int
    seed: int
    #: The robot file's data with the combination's overrides applied (already validated).
    config: dict[str, Any]
    #: The arena file as given on the command line (for the results) and its data.
    arena: str
    arena_data: dict[str, Any]
    duration_s: float
    #: The overrides of the combination as ``{field.path: value}``, for the results.
    overrides: dict[str, Any] = field(default_factory=dict)
    #: Wall-clock seconds the episode may take before it is stopped and failed (None: no
    #: limit); ``subsume batch --episode-timeout``.
    timeout_s: float | None = DEFAULT_EPISODE_TIMEOUT_S
    #: A team episode's robots (``name``, ``file``, ``config`` data, ``pose``): the robots
    #: the arena places, run together (subsume.batch.team); None: one robot, ``config``.
    team: list[dict[str, Any]] | None = None

    def result(self, **fields: Any) -> EpisodeResult:
        """This episode's result: where it belongs in the batch, and ``fields``."""
        return EpisodeResult(
            combination=self.combination,
            seed=self.seed,
            arena=self.arena,
            overrides=dict(self.overrides),
            **fields,
        )


@dataclass
class EpisodeResult:
    """What one episode did; ``error`` is set (and ``metrics`` is empty) when it failed."""

    combination: int
    seed: int
    arena: str
    overrides: dict[str, Any]
    #: What the arena's mission scored, by metric name (``RunResult.metrics``).
    metrics: dict[str, MetricValue] = field(default_factory=dict)
    #: Each metric's kind (``bool``, ``count``, ``seconds``, ``fraction``, ``number``).
    metric_kinds: dict[str, str] = field(default_factory=dict)
    sim_time_s: float = 0.0
    #: Fraction of control iterations each behaviour won (``none``: nobody proposed).
    control_share: dict[str, float] = field(default_factory=dict)
    #: Behaviours that failed during the episode (the runtime isolates them), with why.
    behaviour_failures: dict[str, str] = field(default_factory=dict)
    wall_time_s: float = 0.0
    error: str | None = None

    @property
    def key(self) -> tuple[int, int]:
        return (self.combination, self.seed)


def failed_result(spec: EpisodeSpec, error: str, wall_time_s: float = 0.0) -> EpisodeResult:
    """The result of an episode that did not run to its end."""
    return spec.result(wall_time_s=wall_time_s, error=error)


def timed_out(spec: EpisodeSpec, wall0: float) -> EpisodeResult:
    """The result of an episode stopped by ``--episode-timeout``."""
    error = f"timed out: still running after {spec.timeout_s:g} s of wall time (--episode-timeout)"
    return failed_result(spec, error, time.perf_counter() - wall0)


@contextlib.contextmanager
def wall_limit(seconds: float | None, expire: Callable[[], None]) -> Iterator[None]:
    """Call ``expire`` from a thread once ``seconds`` of wall time have passed, unless the
    block has ended (None: no limit)."""
    if seconds is None:
        yield
        return
    timer = threading.Timer(seconds, expire)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()


def run_episode(spec: EpisodeSpec) -> EpisodeResult:
    """Run one simulated episode in virtual time; errors are returned, not raised."""
    wall0 = time.perf_counter()
    try:
        return _run(spec, wall0)
    except Exception as exc:
        return failed_result(spec, describe(exc), time.perf_counter() - wall0)


def describe(exc: BaseException) -> str:
    """An exception as one line: ``RuntimeError: what happened``."""
    text = " | ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_episodes(specs: list[EpisodeSpec]) -> list[EpisodeResult]:
    """:func:`run_episode` on each spec in turn (a Dask task carries a few short episodes)."""
    return [run_episode(spec) for spec in specs]


def _run(spec: EpisodeSpec, wall0: float) -> EpisodeResult:
    if spec.team is not None:
        from subsume.batch.team import run_team_episode

        return run_team_episode(spec, wall0)
    from subsume.backends.sim.backend import SimBackend
    from subsume.backends.sim.config import sim_settings
    from subsume.core.session import Session
    from subsume.core.vtime import run_virtual
    from subsume.schema.arena import ArenaConfig
    from subsume.schema.robot import RobotConfig

    config = RobotConfig.model_validate(spec.config)
    arena = ArenaConfig.model_validate(spec.arena_data)
    physics_dt = sim_settings(config).physics_dt_s
    backend = SimBackend(config, arena, seed=spec.seed, physics_dt_s=physics_dt)
    session = Session(config, backend=backend, seed=spec.seed, duration_s=spec.duration_s)
    result = run_virtual(_limited(session, spec))
    if result.stopped_by == TIMED_OUT:
        return timed_out(spec, wall0)
    out = result.to_json()
    return spec.result(
        metrics=dict(result.metrics),
        metric_kinds=dict(result.metric_kinds),
        sim_time_s=round(result.sim_time_s, 6),
        control_share=dict(out["control_share"]),
        behaviour_failures=dict(result.failures),
        wall_time_s=time.perf_counter() - wall0,
    )


#: ``stopped_by`` of a run that :func:`_limited` stopped.
TIMED_OUT = "episode_timeout"


async def _limited(session: Any, spec: EpisodeSpec) -> Any:
    """``session.run`` with a stop after ``spec.timeout_s`` of wall time.

    A thread asks the loop to stop, so the limit holds in virtual time too (where the
    loop's own timers are virtual). A loop held by a behaviour without awaiting is freed
    by the watchdog first.
    """
    import asyncio  # here: the command line imports this module for every command

    loop = asyncio.get_running_loop()

    def expire() -> None:
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(session.request_stop, TIMED_OUT)

    with wall_limit(spec.timeout_s, expire):
        return await session.run()


def worker_init() -> None:
    """Initializer of local pool workers: Ctrl-C is for the parent to handle.

    A Ctrl-C at a terminal reaches every process in the foreground group; the parent stops
    the batch and keeps what finished, so the workers must not die of it mid-episode.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Import the simulator once per worker, not inside the first episode's wall time.
    import subsume.backends.sim.backend
    import subsume.behaviours
    import subsume.core.session  # noqa: F401
