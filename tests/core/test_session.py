"""A session is the one way to run a robot; observers watch it without the loop knowing them."""

from __future__ import annotations

import asyncio
import json
import signal
from pathlib import Path

import pytest
from conftest import REPO, make_config

from subsume import Observer, Session
from subsume.backends.base import BackendEvent
from subsume.backends.fake import FakeBackend
from subsume.core.files import load_robot
from subsume.core.motor import MotorState
from subsume.core.observer import RunView, hooks
from subsume.core.result import RunResult
from subsume.core.session import backend_config, build_backend
from subsume.core.vtime import run_virtual


def scripted(name: str, priority: int, script: list[tuple[float, str | None]]) -> dict[str, object]:
    return {"name": name, "type": "t_scripted", "priority": priority, "params": {"script": script}}


class Journal(Observer):
    """Notes every call, in order."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.winners: list[str | None] = []
        self.events: list[str] = []
        self.result: RunResult | None = None
        self.header: dict[str, object] = {}

    def start(self, run: RunView) -> None:
        self.calls.append("start")
        self.header = dict(run.header)

    def iteration(self, now: float, state: MotorState) -> None:
        if self.calls[-1] != "iteration":
            self.calls.append("iteration")
        self.winners.append(state.winner)

    def event(self, event: BackendEvent) -> None:
        self.events.append(event.kind)

    def end(self, result: RunResult) -> None:
        self.calls.append("end")
        self.result = result


def test_an_observer_hears_the_start_every_iteration_every_event_and_the_end() -> None:
    cfg = make_config([scripted("low", 10, [(0.0, "forward"), (0.5, None)])])
    journal = Journal()
    backend = FakeBackend(events=[BackendEvent(0.2, "bump")])
    result = Session(cfg, backend=backend, duration_s=1.0, observers=[journal]).run_sync()
    assert journal.calls == ["start", "iteration", "end"]
    assert len(journal.winners) == result.iterations == 20
    assert journal.winners.count("low") == result.wins["low"]
    assert "bump" in journal.events
    assert journal.result is result


def test_only_the_methods_an_observer_overrides_are_called() -> None:
    class Quiet(Observer):
        def end(self, result: RunResult) -> None:
            return None

    quiet = Quiet()
    assert hooks([quiet], "iteration") == ()
    assert hooks([quiet], "end") == (quiet.end,)


def test_a_session_runs_in_the_running_loop_as_an_async_context_manager() -> None:
    cfg = make_config([scripted("low", 10, [(0.0, "forward")])])

    async def main() -> RunResult:
        async with Session(cfg, backend=FakeBackend(), duration_s=2.0) as session:
            return await session.run()

    from subsume.core.vtime import run_virtual

    result = run_virtual(main())
    assert result.iterations == 40 and result.stopped_by == "duration"


def test_a_session_that_never_ran_leaves_the_traces_path_as_it_was(tmp_path: Path) -> None:
    cfg = make_config([scripted("low", 10, [(0.0, "forward")])])
    path = tmp_path / "run.jsonl"

    async def main() -> None:
        async with Session(cfg, backend=FakeBackend(), trace=path):
            pass  # never run

    asyncio.run(main())
    assert list(tmp_path.iterdir()) == []


def test_a_session_from_a_robot_file_names_it_in_the_trace_header(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    robot = REPO / "robots" / "robot4.yaml"
    result = Session(robot, seed=2, duration_s=1.0, trace=path).run_sync()
    header = json.loads(path.read_text().splitlines()[0])
    assert header["robot_file"] == str(robot) and header["seed"] == 2
    assert result.trace == str(path) and result.trace_sha256 is not None


def test_another_backend_by_type_takes_its_settings_from_the_file_or_its_defaults() -> None:
    robot = load_robot(REPO / "robots" / "robot4.yaml")
    assert backend_config(robot) is robot.backend
    assert backend_config(robot, "sim") is robot.backend
    firmata = backend_config(robot, "firmata")
    assert firmata is robot.backends[1]
    assert (firmata.type, firmata.port) == ("firmata", "/dev/ttyACM0")  # type: ignore[attr-defined]
    assert backend_config(robot, "gpio") is robot.backends[0]
    # A name read from the command line is another string object than the file's.
    assert backend_config(robot, "".join(["fir", "mata"])) is robot.backends[1]
    serial = backend_config(robot, "serial")  # not in the file: its defaults
    assert serial.type == "serial" and serial not in (robot.backend, *robot.backends)


def test_with_signals_handled_a_sigterm_stops_the_run_and_the_motors() -> None:
    class Terminate(Observer):
        def iteration(self, now: float, state: MotorState) -> None:
            if state.iteration == 5:
                signal.raise_signal(signal.SIGTERM)

    backend = FakeBackend()
    cfg = make_config([scripted("low", 10, [(0.0, "forward")])])
    session = Session(cfg, backend=backend, duration_s=1e6, observers=[Terminate()])
    result = session.run_sync(handle_signals=True)
    assert result.stopped_by == "sigterm"
    assert backend.last_motors == (0.0, 0.0) and backend.closed
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the loop's handler is gone


def test_an_interrupt_outside_every_behaviour_still_winds_the_run_up(tmp_path: Path) -> None:
    def interrupt() -> None:
        raise KeyboardInterrupt

    class Interrupt(Observer):
        def iteration(self, now: float, state: MotorState) -> None:
            if state.iteration == 5:
                asyncio.get_running_loop().call_soon(interrupt)

    backend = FakeBackend()
    path = tmp_path / "run.jsonl"
    cfg = make_config([scripted("low", 10, [(0.0, "forward")])])
    session = Session(cfg, backend=backend, duration_s=10.0, trace=path, observers=[Interrupt()])
    with pytest.raises(KeyboardInterrupt):
        session.run_sync()
    assert backend.last_motors == (0.0, 0.0) and backend.closed
    assert json.loads(path.read_text().splitlines()[-1])["type"] == "end"


def test_following_the_robot_file_needs_the_robot_file(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    cfg = make_config([scripted("low", 10, [(0.0, "forward")])])
    with pytest.raises(ValueError, match="watch=True needs the robot file"):
        Session(cfg, backend=FakeBackend(), trace=path, watch=True)
    assert list(tmp_path.iterdir()) == []  # the trace never started


def test_an_observer_reads_the_wins_and_the_events_so_far_from_the_run() -> None:
    seen: dict[str, object] = {}

    class Reader(Observer):
        def start(self, run: RunView) -> None:
            self.run = run

        def iteration(self, now: float, state: MotorState) -> None:
            if state.iteration == 10:
                self.run.record_event(BackendEvent(now, "mark", {"n": 1}))
            if state.iteration == 20:
                seen.update(
                    wins=dict(self.run.wins),
                    events=[e.kind for e in self.run.events],
                    counts=dict(self.run.event_counts),
                    recent=[e.kind for e in self.run.recent_events],
                    time=round(self.run.time(), 9),
                )

    cfg = make_config([scripted("low", 10, [(0.0, "forward")])])
    session = Session(cfg, backend=FakeBackend(), duration_s=2.0, observers=[Reader()])
    assert session.time() == 0.0  # before it started
    run_virtual(session.run())
    assert seen == {
        "wins": {"low": 20, "none": 0},
        "events": ["mark"],
        "counts": {"mark": 1},
        "recent": ["mark"],
        "time": 1.0,
    }
    assert session.time() == pytest.approx(2.0)
    assert 0.0 <= session.result.wall_time_s < 60.0  # type: ignore[union-attr]


def test_a_session_s_and_a_backend_s_options_are_named_never_positional() -> None:
    cfg = make_config([scripted("low", 10, [(0.0, "forward")])])
    with pytest.raises(TypeError):
        Session(cfg, None)  # type: ignore[misc]
    with pytest.raises(TypeError):
        build_backend(cfg, "fake")  # type: ignore[misc]
    assert build_backend(cfg, backend="fake").kind == "fake"


def test_a_run_of_its_own_leaves_the_caller_s_event_loop_as_it_was() -> None:
    mine = asyncio.new_event_loop()
    asyncio.set_event_loop(mine)
    try:
        cfg = make_config([scripted("low", 10, [(0.0, "forward")])])
        Session(cfg, backend=FakeBackend(), duration_s=0.5).run_sync()
        assert asyncio.get_event_loop_policy().get_event_loop() is mine
    finally:
        asyncio.set_event_loop(None)
        mine.close()
