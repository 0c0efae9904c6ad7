"""Every example runs: its script as a user would run it, and its YAML through the checker.

``examples/03_thirdparty_package`` must be installed for its robot to load by entry point.
``make test`` installs it; when it is missing, the ``wiggle_package`` fixture installs it
(editable, without dependencies) into the environment running the tests.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import site
import subprocess
import sys
import sysconfig
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import REPO

import subsume
from subsume.backends.conformance import check_backend
from subsume.backends.sim.backend import SimBackend
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.core.registry import ENTRY_POINT_GROUP, available, resolve
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.schema.plugins import BACKENDS, SENSOR_KINDS

EXAMPLES = REPO / "examples"
SPIRAL = EXAMPLES / "02_custom_behaviour"
WIGGLE = EXAMPLES / "03_thirdparty_package"
BEACON = EXAMPLES / "04_sensor_plugin"
BROOKS = EXAMPLES / "05_brooks_network"


def run_script(script: Path, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, str(script), *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def _entry_point(group: str, name: str) -> importlib.metadata.EntryPoint | None:
    found = importlib.metadata.entry_points(group=group)
    return next((ep for ep in found if ep.name == name), None)


def _install(folder: Path, group: str, name: str, module: str) -> None:
    """The example package in ``folder``, installed: its entry point and module visible."""
    if _entry_point(group, name) is None or importlib.util.find_spec(module) is None:
        command = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps"]
        # Without build isolation pip needs no network, but the build backend must be here.
        if importlib.util.find_spec("hatchling") is not None:
            command.append("--no-build-isolation")
        done = subprocess.run(
            [*command, "-e", str(folder)], capture_output=True, text=True, timeout=600
        )
        if done.returncode != 0:
            pytest.fail(
                f"could not install {folder} (make test installs it):\n{done.stderr}",
                pytrace=False,
            )
        # This interpreter read its .pth files at start-up: read the new one too.
        site.addsitedir(sysconfig.get_paths()["purelib"])
        importlib.invalidate_caches()
    assert _entry_point(group, name) is not None


@pytest.fixture(scope="session")
def wiggle_package() -> Iterator[None]:
    """subsume-wiggle, installed: its entry point visible and its module importable."""
    _install(WIGGLE, ENTRY_POINT_GROUP, "wiggle", "subsume_wiggle")
    yield


@pytest.fixture(scope="session")
def beacon_package() -> Iterator[None]:
    """subsume-beacon, installed: a sensor kind, a backend and a behaviour by entry point."""
    _install(BEACON, "subsume.sensors", "beacon", "subsume_beacon")
    yield


# 01 ---------------------------------------------------------------------------------------------


def test_01_runs_robot4_with_the_runtime_api_and_prints_the_summary() -> None:
    out = run_script(
        EXAMPLES / "01_run_robot4" / "run_robot4.py", "--seed", "1", "--duration", "30"
    )
    assert out.startswith("robot4, seed 1: 30 s simulated\n")
    assert "bulbs reached: " in out
    for layer in ("bucket_avoidance", "slip_recovery", "goal_seeking", "random_walk"):
        assert layer in out


# 02 ---------------------------------------------------------------------------------------------


def test_02_runs_a_behaviour_defined_in_the_script_by_its_import_path() -> None:
    out = run_script(SPIRAL / "spiral.py", "--duration", "60")
    assert "spiral (spiral:Spiral)" in out
    assert "spirals restarted: " in out


def test_02_robot_file_checks_clean_with_the_folder_on_the_import_path(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.syspath_prepend(str(SPIRAL))
    assert main(["check", "--strict", str(SPIRAL / "spiral_robot.yaml")]) == 0
    assert "2 behaviours: avoid(20) > spiral(10)" in capsys.readouterr().out
    monkeypatch.delitem(sys.modules, "spiral", raising=False)


# 03 ---------------------------------------------------------------------------------------------


@pytest.mark.usefixtures("wiggle_package")
def test_03_the_package_registers_wiggle_through_its_entry_point() -> None:
    assert available()["wiggle"] == "subsume_wiggle:Wiggle"
    by_name, by_path = resolve("wiggle"), resolve("subsume_wiggle:Wiggle")
    assert by_name is by_path
    assert by_name.__module__ == "subsume_wiggle"


@pytest.mark.usefixtures("wiggle_package")
@pytest.mark.parametrize("type_name", ["wiggle", "subsume_wiggle:Wiggle"])
def test_03_robot_runs_with_the_third_party_type_by_short_name_and_by_path(
    type_name: str,
) -> None:
    robot = load_robot(WIGGLE / "robot.yaml")
    layers = [
        b.model_copy(update={"type": type_name}) if b.name == "weave" else b
        for b in robot.behaviours
    ]
    robot = robot.model_copy(update={"behaviours": layers})
    arena = load_arena(REPO / "sims" / "arena.yaml")
    session = Session(robot, backend=SimBackend(robot, arena, seed=2), seed=2, duration_s=60.0)
    result = run_virtual(session.run())
    assert type(session.runtime.behaviours[-1]).__qualname__ == "Wiggle"
    assert result.wins["weave"] > 0.5 * result.iterations
    assert result.failures == {}


@pytest.mark.usefixtures("wiggle_package")
def test_03_script_and_checker_load_the_robot_by_entry_point(
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = run_script(WIGGLE / "run_wiggler.py", "--duration", "30")
    assert out.startswith("behaviour type 'wiggle' comes from subsume_wiggle:Wiggle\n")
    assert main(["check", "--strict", str(WIGGLE / "robot.yaml")]) == 0
    assert "weave(10)" in capsys.readouterr().out


# 04 ---------------------------------------------------------------------------------------------


@pytest.mark.usefixtures("beacon_package")
def test_04_the_package_adds_a_sensor_kind_and_a_backend_by_entry_point() -> None:
    assert SENSOR_KINDS.available()["beacon"] == "subsume_beacon.beacon:BeaconConfig"
    assert BACKENDS.available()["replay"] == "subsume_beacon.replay:ReplayBackendConfig"
    kind = SENSOR_KINDS.resolve("beacon")
    assert kind.__module__ == "subsume_beacon.beacon"
    robot = load_robot(BEACON / "robot.yaml")
    assert type(robot.sensors["beacon"]) is kind
    assert robot.sensors["beacon"].wire().encoding == "i16"


@pytest.mark.usefixtures("beacon_package")
def test_04_the_beacon_robot_homes_on_the_lit_lamp_in_the_simulator() -> None:
    results = [subsume.run(BEACON / "robot.yaml", seed=s, duration_s=120.0) for s in range(4)]
    assert all(r.failures == {} for r in results)
    # The beacon layer steers a good part of the time, and it finds bulbs.
    assert sum(r.wins["home"] for r in results) > 0.15 * sum(r.iterations for r in results)
    assert sum(r.metrics["bulbs_reached"] for r in results) >= 2


@pytest.mark.usefixtures("beacon_package")
def test_04_the_beacon_reading_passes_the_backend_conformance_suite() -> None:
    robot = load_robot(BEACON / "robot.yaml")
    arena = load_arena(REPO / "sims" / "arena.yaml")
    check_backend(lambda: SimBackend(robot, arena, seed=3), robot, seconds=2.0)


@pytest.mark.usefixtures("beacon_package")
def test_04_the_beacon_robot_runs_over_the_emulated_serial_link() -> None:
    """Issue 11's promise for a third-party kind: the same robot file on the serial link."""
    pytest.importorskip("serial_asyncio_fast")
    from subsume.backends.serial.emulator import Emulator, emulator_arena

    path = BEACON / "robot.yaml"
    robot = load_robot(path)
    bearings: list[float | None] = []
    with Emulator(robot, load_arena(emulator_arena(robot, path, None)), seed=1) as emu:
        # The beacon's i16 centidegrees are in the manifest the device sends.
        assert [ch.kind for ch in emu.manifest.sensors] == [
            "beacon",
            "rangefinder",
            "wheel_encoder",
        ]
        result = subsume.run(
            path,
            backend="serial",
            port=emu.port,
            duration_s=2.0,
            on_iteration=lambda rt, _: bearings.append(rt.bus["beacon"].value),
        )
        assert emu.error is None
        motor_frames = emu.counters["motor_frames"]
    assert result.stopped_by == "duration" and result.backend["link"]["state"] == "up"
    assert result.backend["link"]["layout_errors"] == 0 and motor_frames > 10
    # Bearings (or None: out of view) converted by the kind from the wire's raw values.
    assert bearings and all(b is None or isinstance(b, float) for b in bearings)
    assert emu.motor == (0, 0)  # the run ended with the motors stopped on the device


@pytest.mark.usefixtures("beacon_package")
def test_04_the_replay_backend_feeds_the_recorded_readings_back(tmp_path: Path) -> None:
    trace = tmp_path / "beacon.jsonl"
    first = subsume.run(BEACON / "robot.yaml", seed=2, duration_s=30.0, trace=trace)
    again = subsume.run(
        BEACON / "robot.yaml", seed=2, duration_s=60.0, backend="replay", recording=trace
    )
    # Open loop, the same readings give the same decisions until the recording ends.
    assert again.stopped_by == "finished"
    assert again.iterations == first.iterations
    assert again.wins == first.wins


@pytest.mark.usefixtures("beacon_package")
def test_04_script_and_checker_load_the_plug_ins_by_entry_point(
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = run_script(BEACON / "run_beacon.py", "--duration", "30")
    assert out.startswith("sensor kind 'beacon' comes from subsume_beacon.beacon:BeaconConfig\n")
    assert "replayed: 600 iterations, stopped by finished" in out
    assert main(["check", "--strict", str(BEACON / "robot.yaml")]) == 0
    assert "home(20)" in capsys.readouterr().out


# 05 ---------------------------------------------------------------------------------------------


def test_05_runs_brooks_network_in_the_simulator_and_draws_it(tmp_path: Path) -> None:
    net = tmp_path / "net.svg"
    out = run_script(BROOKS / "brooks.py", "--seed", "0", "--duration", "60", "--graph", str(net))
    assert out.startswith("brooks, seed 0: 60 s simulated\n")
    assert "wire: avoid suppresses runaway (hold 0.5 s)" in out
    assert "wire: collide inhibits wander (hold 0.3 s)" in out
    assert "contacts: bucket_contact 0," in out
    assert b"<svg" in net.read_bytes()[:400]


def test_05_robot_file_checks_clean_and_runs_wired(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", "--strict", str(BROOKS / "brooks.yaml")]) == 0
    assert "runaway(30) > avoid(20) > wander(10) > collide(5)" in capsys.readouterr().out
    robot = load_robot(BROOKS / "brooks.yaml")
    arena = load_arena(REPO / "sims" / "open.yaml")
    backend = SimBackend(robot, arena, seed=1)
    result = run_virtual(Session(robot, backend=backend, seed=1, duration_s=120.0).run())
    assert result.wins["avoid"] > 0 and result.wins["wander"] > result.wins["avoid"]
    assert result.count("bucket_contact") == 0


def test_every_example_folder_is_numbered_and_has_a_readme_a_script_and_its_yaml() -> None:
    folders = sorted(p for p in EXAMPLES.iterdir() if p.is_dir())
    assert [p.name[:3] for p in folders] == [f"{i:02d}_" for i in range(1, len(folders) + 1)]
    index = (EXAMPLES / "README.md").read_text(encoding="utf-8")
    for folder in folders:
        assert (folder / "README.md").is_file(), folder
        assert list(folder.glob("*.py")), folder
        assert folder.name in index, folder
    yamls = [p for p in folders if list(p.glob("*.yaml"))]
    assert yamls == folders[1:]  # 01 runs robots/robot4.yaml itself
