"""``subsume serve`` is safe by default: a token off this machine's own address, the editor
on the robot's file only, other sites refused, bad socket messages ignored and counted."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import aiohttp
import pytest
from served import WAIT_S, Served, robot_folder, serving, wait_for


def test_another_address_prints_a_token_and_refuses_requests_without_it(tmp_path: Path) -> None:
    robot = robot_folder(tmp_path)
    # 127.0.0.2 is still this machine (the tests talk to nothing else), but not 127.0.0.1.
    with serving(robot, "--host", "127.0.0.2", "--speed", "10x") as served:
        assert served.url.startswith("http://127.0.0.2:")
        assert len(served.token) >= 20
        for path in ("/", "/dashboard.js", "/api/setup", "/api/latest", "/api/file?path=x"):
            status, _ = served.request(path, token=False)
            assert status == 401, path
        status, _ = served.request("/api/control", {"op": "pause"}, token=False)
        assert status == 401
        status, _ = served.request("/api/setup?token=" + "x" * len(served.token), token=False)
        assert status == 401
        setup = wait_for(
            lambda: (a := served.request("/api/setup"))[0] == 200 and a[1].get("robot") and a[1],
            "the setup",
        )
        assert setup["robot"] == "robot4"
        assert _socket_status(served, token=False) == 401
        assert _socket_status(served, token=True) == 101


def _socket_status(served: Served, *, token: bool) -> int:
    async def go() -> int:
        url = (
            served.base.replace("http", "ws") + "/ws" + (f"?token={served.token}" if token else "")
        )
        async with aiohttp.ClientSession() as http:
            try:
                async with http.ws_connect(url) as ws:
                    await ws.close()
                    return 101
            except aiohttp.WSServerHandshakeError as exc:
                return exc.status

    return asyncio.run(go())


def test_the_editor_reads_and_writes_only_the_robot_file(tmp_path: Path) -> None:
    robot = robot_folder(tmp_path)
    arena = tmp_path / "sims" / "arena.yaml"
    before = arena.read_text(encoding="utf-8")
    outside = tmp_path / "elsewhere.yaml"
    with serving(robot, "--speed", "10x") as served:
        status, got = served.request(f"/api/file?path={robot}")
        assert status == 200 and got["text"] == robot.read_text(encoding="utf-8")
        for name in (
            "/etc/passwd",
            "../sims/arena.yaml",
            str(arena),
            f"{robot.parent}/./{robot.name}",
            str(outside),
        ):
            status, answer = served.request(f"/api/file?path={name}")
            assert status == 403, name
            status, answer = served.request("/api/apply", {"path": name, "text": "robot: x\n"})
            assert status == 403, name
            assert "only the robot file" in answer["error"]
        assert arena.read_text(encoding="utf-8") == before
        assert not outside.exists()


def test_requests_from_another_site_are_refused(tmp_path: Path) -> None:
    robot = robot_folder(tmp_path)
    original = robot.read_text(encoding="utf-8")
    with serving(robot, "--speed", "10x") as served:
        body = {"path": str(robot), "text": original.replace("priority: 20", "priority: 25")}
        status, _ = served.request("/api/apply", body, headers={"Origin": "http://evil.example"})
        assert status == 403
        status, _ = served.request("/api/setup", headers={"Host": "evil.example:80"})
        assert status == 403
        status, _ = served.request("/api/apply", None, headers={"Content-Type": "text/plain"})
        assert status in (405, 415)  # a GET of a POST-only route, or a form post
        assert robot.read_text(encoding="utf-8") == original


def test_bad_socket_messages_are_ignored_and_counted_and_the_run_goes_on(tmp_path: Path) -> None:
    robot = robot_folder(tmp_path)
    with serving(robot, "--speed", "10x") as served:

        async def go() -> tuple[dict[str, Any], float]:
            url = served.base.replace("http", "ws") + "/ws"
            async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
                first = json.loads((await ws.receive(timeout=WAIT_S)).data)
                await ws.send_str("not json")
                await ws.send_bytes(b"\x00\xff")
                await ws.send_str(json.dumps({"op": "explode"}))
                await ws.send_str(json.dumps([1, 2, 3]))
                await ws.send_str(json.dumps({"op": "restart", "value": "soon"}))
                async for msg in ws:
                    if msg.type != aiohttp.WSMsgType.TEXT:
                        continue
                    frame = json.loads(msg.data)
                    if frame.get("type") == "frame" and frame["viewers"]["bad_messages"] >= 5:
                        return frame, first["t"]
            raise AssertionError("the socket closed before the count came")

        async def too_big() -> aiohttp.WSMsgType:
            url = served.base.replace("http", "ws") + "/ws"
            async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
                await ws.send_str("x" * 100_000)  # over the size a control may have
                while (msg := await ws.receive(timeout=WAIT_S)).type == aiohttp.WSMsgType.TEXT:
                    pass
                return msg.type

        frame, _ = asyncio.run(asyncio.wait_for(go(), WAIT_S))
        assert frame["viewers"]["bad_messages"] == 5
        assert asyncio.run(asyncio.wait_for(too_big(), WAIT_S)) in (
            aiohttp.WSMsgType.CLOSE,
            aiohttp.WSMsgType.CLOSED,
            aiohttp.WSMsgType.CLOSING,
        )
        later = wait_for(
            lambda: (f := served.latest()) and f["t"] > frame["t"] and f, "the run went on"
        )
        assert later["status"]["run"] == 1 and not later["status"]["ended"]
        assert served.proc.poll() is None


@pytest.mark.parametrize("steps", [3])
def test_pause_and_step_hold_virtual_time_and_leave_the_trace_the_seed_gives(
    tmp_path: Path, steps: int
) -> None:
    from subsume.cli import main
    from subsume.core.trace import read_trace

    robot = robot_folder(tmp_path)
    served_trace, plain_trace = tmp_path / "served.jsonl", tmp_path / "plain.jsonl"
    args = ("--seed", "4", "--duration", "6", "--speed", "max")
    with serving(robot, *args, "--paused", "--trace", str(served_trace)) as served:
        first = wait_for(served.latest, "the first frame")
        assert first["status"]["paused"]
        t0 = first["t"]
        for i in range(1, steps + 1):
            served.control("step")
            frame = wait_for(
                lambda i=i: (f := served.latest()) and f["t"] > t0 + (i - 0.5) * 0.05 and f,
                f"step {i}",
            )
            assert frame["t"] == pytest.approx(t0 + i * 0.05)  # one control period a step
        assert served.latest()["t"] == pytest.approx(t0 + steps * 0.05)
        served.control("resume")
        wait_for(lambda: (f := served.latest()) and f["status"]["ended"] == "duration", "the end")
        served.control("restart", 7)
        again = wait_for(lambda: (f := served.latest()) and f["status"]["run"] == 2 and f, "run 2")
        assert again["status"]["seed"] == 7
    assert main(["run", str(robot), *args[:4], "--trace", str(plain_trace)]) == 0
    # The served trace is the latest run's (seed 7): compare run 1 from a fresh serve.
    with serving(robot, *args, "--paused", "--trace", str(served_trace)) as served:
        wait_for(served.latest, "the first frame")
        for _ in range(steps):
            served.control("step")
        served.control("pace", "10x")
        served.control("pause")
        served.control("resume")
        served.control("pace", "max")
        wait_for(lambda: (f := served.latest()) and f["status"]["ended"] == "duration", "the end")
    _, a = read_trace(served_trace)
    _, b = read_trace(plain_trace)
    assert [r for r in a if r.get("type") == "it"] == [r for r in b if r.get("type") == "it"]
    assert len(a) == len(b)


def test_an_edit_the_running_robot_cannot_take_is_refused_and_not_written(tmp_path: Path) -> None:
    robot = robot_folder(tmp_path)
    original = robot.read_text(encoding="utf-8")
    with serving(robot, "--speed", "10x") as served:
        wait_for(served.latest, "the first frame")
        bigger = original.replace("radius_m: 0.12", "radius_m: 0.15", 1)
        status, answer = served.request("/api/apply", {"path": str(robot), "text": bigger})
        assert status == 200 and not answer["written"]
        (problem,) = answer["problems"]
        assert problem["text"].startswith(f"{robot}:{problem['line']}:")
        assert "body: changing body needs a restart of the run" in problem["text"]
        assert robot.read_text(encoding="utf-8") == original
        # The file as it is compares identical over the last seconds of the run.
        status, same = served.request(
            "/api/whatif", {"path": str(robot), "text": original, "seconds": 5}
        )
        assert status == 200 and same["ok"] and same["identical"], same
        assert same["to_s"] - same["from_s"] == pytest.approx(min(5.0, same["to_s"]))
        assert same["window"].startswith("the last ")
        status, _ = served.request("/api/whatif", {"path": "/etc/passwd", "text": original})
        assert status == 403
        # What-if hands the edit over as Apply would: what Apply refuses, it refuses too.
        status, wider = served.request(
            "/api/whatif", {"path": str(robot), "text": bigger, "seconds": 5}
        )
        assert status == 200 and not wider["ok"]
        assert "body: changing body needs a restart of the run" in wider["problems"][0]["text"]
        assert robot.read_text(encoding="utf-8") == original


def test_a_broken_robot_file_is_one_located_line_before_any_server(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from subsume.cli import main

    robot = robot_folder(tmp_path)
    robot.write_text(
        robot.read_text(encoding="utf-8").replace("priority: 40", "priority: high"), "utf-8"
    )
    assert main(["serve", str(robot), "--port", "0"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert f"{robot}:" in err and "behaviours.0.priority" in err and "Traceback" not in err


def test_a_port_in_use_is_refused_with_a_remedy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import socket

    from subsume.cli import main

    robot = robot_folder(tmp_path)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["serve", str(robot), "--port", str(port)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert f"cannot listen on 127.0.0.1:{port}" in err and "--port" in err


def test_a_trace_path_holding_another_file_is_refused_and_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from subsume.cli import main

    robot = robot_folder(tmp_path)
    notes = tmp_path / "notes.jsonl"
    notes.write_text("my own notes\n", encoding="utf-8")
    assert main(["serve", str(robot), "--port", "0", "--trace", str(notes)]) == 2
    assert notes.read_text(encoding="utf-8") == "my own notes\n"
    _, err = capsys.readouterr()
    assert str(notes) in err


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_stops_a_paused_run_and_the_server(tmp_path: Path, sig: str) -> None:
    import signal

    from subsume.core.trace import read_trace

    robot = robot_folder(tmp_path)
    trace = tmp_path / "run.jsonl"
    with serving(robot, "--paused", "--trace", str(trace)) as served:
        first = wait_for(served.latest, "the first frame")
        assert first["status"]["paused"]
        served.proc.send_signal(getattr(signal, sig))
        assert served.proc.wait(timeout=WAIT_S) == 0
    _, records = read_trace(trace)
    assert records[-1]["type"] == "end" and records[-1]["stopped_by"] == sig.lower()
