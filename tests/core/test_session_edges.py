"""A session's smaller promises: what its trace's header names, reloads in time order, a
paced clock's lag, the bus's clock, the built-in stop move, a run of no iteration."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest
from conftest import make_config

import subsume.core.vtime as vtime
from subsume.backends.fake import FakeBackend
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.signals import Signal, SignalBus
from subsume.core.trace import TraceWriter, read_trace
from subsume.core.vtime import VirtualTimeLoop, run_virtual


def _config(move: str = "forward") -> Any:
    return make_config(
        [{"name": "low", "type": "t_scripted", "priority": 10, "params": {"script": [[0.0, move]]}}]
    )


class _NamedBackend(FakeBackend):
    """A fake backend that says which arena file and port it runs on."""

    def __init__(self, arena_file: str | None, port: Any) -> None:
        super().__init__()
        self.arena_file = arena_file
        self.port = port


def _header(tmp_path: Path, backend: FakeBackend) -> dict[str, Any]:
    tmp_path.mkdir()
    path = tmp_path / "run.jsonl"
    session = Session(_config(), backend=backend, duration_s=0.2, trace=TraceWriter(path))
    run_virtual(session.run())
    header, _ = read_trace(path)
    return header


def test_the_header_names_the_arena_file_and_a_port_only_when_the_backend_has_them(
    tmp_path: Path,
) -> None:
    plain = _header(tmp_path / "plain", FakeBackend())
    assert "arena_file" not in plain and "port" not in plain
    named = _header(tmp_path / "named", _NamedBackend("sims/arena.yaml", "/dev/ttyUSB0"))
    assert (named["arena_file"], named["port"]) == ("sims/arena.yaml", "/dev/ttyUSB0")
    # A port that is not a device path (a number, say) is not a port the header can name.
    numbered = _header(tmp_path / "numbered", _NamedBackend(None, 5))
    assert "port" not in numbered and "arena_file" not in numbered


def test_scheduled_reloads_must_come_in_time_order_equal_times_allowed() -> None:
    config = _config()
    Session(config, backend=FakeBackend(), reloads=[(1.0, config), (1.0, config), (2.0, config)])
    with pytest.raises(ValueError, match="in time order"):
        Session(config, backend=FakeBackend(), reloads=[(2.0, config), (1.0, config)])
    # Against the latest one, not the first: 1.5 is after 1.0 but before 3.0.
    with pytest.raises(ValueError, match="in time order"):
        Session(
            config, backend=FakeBackend(), reloads=[(1.0, config), (3.0, config), (1.5, config)]
        )


def test_keep_alive_is_one_heartbeat_for_the_watchdog() -> None:
    session = Session(_config(), backend=FakeBackend())
    before = session.runtime.watchdog.beats
    session.keep_alive()
    session.keep_alive()
    assert session.runtime.watchdog.beats == before + 2


def test_a_paced_loop_is_behind_by_the_wall_seconds_its_virtual_time_has_not_covered(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    loop = VirtualTimeLoop()
    try:
        loop.run_until_complete(asyncio.sleep(4.0))  # flat out: 4 virtual seconds at once
        assert loop.time() == pytest.approx(4.0) and loop.lag() == 0.0
        wall = [100.0]
        monkeypatch.setattr(vtime, "_monotonic", lambda: wall[0])
        loop.set_pace(2.0)  # from here on, 2 virtual seconds a wall second
        assert loop.lag() == 0.0
        wall[0] = 101.5  # 1.5 wall seconds on, the virtual clock not moved: 1.5 s behind
        assert loop.lag() == pytest.approx(1.5)
        wall[0] = 99.0  # ahead of the pace is never a negative lag
        assert loop.lag() == 0.0
    finally:
        loop.close()


def test_binding_the_bus_gives_every_signal_the_loops_clock() -> None:
    loop = VirtualTimeLoop()
    try:
        bus = SignalBus()
        a, b = bus.add(Signal("a", 0.0, period_s=0.1)), bus.add(Signal("b", 0.0, period_s=0.1))
        bus.bind(loop)
        # Outside any running loop, each signal's future and staleness use the bound clock.
        assert a.next().get_loop() is loop and b.next().get_loop() is loop
        assert a.is_stale() and b.is_stale()
    finally:
        loop.close()


def test_the_built_in_stop_move_stops_both_wheels() -> None:
    backend = FakeBackend()
    result = run_virtual(Session(_config("stop"), backend=backend, duration_s=0.5).run())
    assert result.wins["low"] == result.iterations > 0  # it won, with the move "stop"
    assert {(left, right) for _, left, right in backend.motor_log} == {(0.0, 0.0)}


def test_a_run_of_no_iteration_has_a_share_of_nothing() -> None:
    result = RunResult(
        seed=0,
        sim_time_s=0.0,
        wall_time_s=0.0,
        iterations=0,
        wins={"none": 0},
        events=[],
        failures={},
        stopped_by="duration",
    )
    assert result.control_share == {"none": 0.0}


def test_a_sensors_change_is_refused_as_one_change_of_sensors_not_field_by_field() -> None:
    from subsume.core.reload import reload_problems

    old = _config()
    data = old.model_dump(mode="json")
    data["sensors"]["light"]["rate_hz"] = 10.0
    new = type(old).model_validate(data)
    assert reload_problems(old, new) == [
        (("sensors",), "changing sensors needs a restart of the run")
    ]


def test_a_file_of_neither_kind_is_not_taken_for_an_arena_file(tmp_path: Path) -> None:
    from subsume.core.files import load_robot
    from subsume.errors import ConfigError

    path = tmp_path / "colours.yaml"
    path.write_text("colour: blue\n")
    with pytest.raises(ConfigError) as refused:
        load_robot(path)
    assert "arena file" not in str(refused.value) and "robot" in str(refused.value)
    path.write_text("size_m: [2.0, 2.0]\n")
    with pytest.raises(ConfigError, match="this is an arena file, not a robot file"):
        load_robot(path)


def test_a_failed_behaviours_event_says_where_in_its_code_it_failed() -> None:
    config = make_config(
        [{"name": "low", "type": "t_scripted", "priority": 10, "params": {"fail_at": 0.2}}]
    )
    result = run_virtual(Session(config, backend=FakeBackend(), duration_s=1.0).run())
    [failed] = [e for e in result.events if e.kind == "behaviour_failed"]
    assert failed.data["behaviour"] == "low" and "scripted failure" in failed.data["error"]
    assert "conftest.py" in failed.data["where"] and "RuntimeError" in failed.data["traceback"]
