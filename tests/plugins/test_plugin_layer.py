"""The plug-in layer: one registry per kind, `plugins:` in robot files, the public API."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

import subsume
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.core.registry import BEHAVIOURS
from subsume.errors import ConfigError, PluginError
from subsume.schema.plugins import BACKENDS, MISSIONS, SENSOR_KINDS

ROBOT4 = (REPO / "robots" / "robot4.yaml").read_text()


def test_import_subsume_gives_what_a_script_needs() -> None:
    for name in (
        "Behaviour",
        "register",
        "load_robot",
        "run",
        "RunResult",
        "SubsumeError",
        "ConfigError",
        "SensorConfig",
        "BackendConfig",
        "MissionConfig",
        "Mission",
    ):
        assert name in subsume.__all__
        assert getattr(subsume, name) is not None
    with pytest.raises(AttributeError):
        _ = subsume.no_such_name  # type: ignore[attr-defined]


def test_import_subsume_alone_loads_no_numpy_or_pymunk() -> None:
    code = "import sys, subsume; print('numpy' in sys.modules, 'pymunk' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["False", "False"]


def test_the_core_imports_no_numpy_pymunk_or_io() -> None:
    code = (
        "import sys\n"
        "import subsume.core.behaviour, subsume.core.signals, subsume.core.arbiter\n"
        "import subsume.core.motor\n"
        "import subsume.core.runtime, subsume.core.session\n"
        "heavy = ('numpy', 'pymunk', 'serial', 'matplotlib', 'orjson')\n"
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_behaviour_is_generic_over_its_params() -> None:
    class Params(subsume.StrictModel):
        gain: float = 2.0

    class Typed(subsume.Behaviour[Params]):
        async def run(self) -> None:
            return None

    assert Typed.Params is Params


def test_every_kind_of_plug_in_resolves_its_built_ins_by_short_name() -> None:
    for registry in (BEHAVIOURS, SENSOR_KINDS, BACKENDS, MISSIONS):
        for name, where in registry.available().items():
            if where.startswith("subsume."):
                assert registry.resolve(name) is registry.resolve(where)


def test_an_unknown_name_suggests_the_closest_known_one() -> None:
    with pytest.raises(PluginError, match="did you mean 'rangefinder'"):
        SENSOR_KINDS.resolve("rangefnder")


def test_an_unknown_sensor_kind_is_a_located_error(tmp_path: Path) -> None:
    path = tmp_path / "r.yaml"
    path.write_text(ROBOT4.replace("kind: rangefinder", "kind: lidar"))
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    [problem] = info.value.problems
    lines = ROBOT4.splitlines()
    line = next(i for i, text in enumerate(lines, start=1) if "kind: rangefinder" in text)
    assert problem.startswith(f"{path}:{line}:")
    assert "sensors.range.kind: unknown sensor kind 'lidar'" in problem


def test_an_unknown_backend_is_a_located_error(tmp_path: Path) -> None:
    path = tmp_path / "r.yaml"
    path.write_text(ROBOT4.replace("backend: {type: sim,", "backend: {type: warp,"))
    with pytest.raises(ConfigError, match=r"backend\.type: unknown backend 'warp'"):
        load_robot(path)


PLUGIN = """
import asyncio
from typing import Literal

import subsume


class GlowConfig(subsume.SensorConfig):
    kind: Literal["glow"]

    def sim_model(self, name, world):
        class Reader:
            def read(self):
                return (7,)

        return Reader()


subsume.SENSOR_KINDS.register("glow")(GlowConfig)


@subsume.register("glow_follower")
class GlowFollower(subsume.Behaviour[subsume.NoParams]):
    INPUTS = ("glow",)

    async def run(self) -> None:
        while True:
            if await self.inputs.glow.next() == 7:
                self.propose("forward")
"""


def test_a_robot_file_s_plugins_register_types_it_then_names(tmp_path: Path) -> None:
    (tmp_path / "glowing.py").write_text(PLUGIN)
    robot = tmp_path / "glow.yaml"
    robot.write_text(
        "robot: glow\nplugins: [glowing]\n"
        "sensors:\n  g: {kind: glow, rate_hz: 10}\n"
        "motor:\n  moves: {forward: [0.5, 0.5]}\n"
        "behaviours:\n  - {name: follow, type: glow_follower, priority: 1, inputs: {glow: g}}\n"
        f"backend: {{type: sim, arena: {REPO / 'sims' / 'arena.yaml'}}}\n"
    )
    result = subsume.run(robot, duration_s=2.0)
    assert result.failures == {}
    assert result.wins["follow"] == result.iterations - 1  # from the first reading on


def test_a_plug_in_that_fails_on_import_is_a_located_error(tmp_path: Path) -> None:
    (tmp_path / "broken.py").write_text("raise RuntimeError('no licence')\n")
    (tmp_path / "exits.py").write_text("import sys\nsys.exit(0)\n")
    for module in ("broken", "exits", "not_there"):
        robot = tmp_path / f"{module}.yaml"
        robot.write_text(ROBOT4.replace("robot: robot4\n", f"robot: robot4\nplugins: [{module}]\n"))
        with pytest.raises(ConfigError) as info:
            load_robot(robot)
        [problem] = info.value.problems
        assert problem.startswith(f"{robot}:4:")  # the plugins list is on line 4
        assert "plugins.0:" in problem


@pytest.mark.parametrize("module", [".outside.evil", "../evil", "/outside/evil", "my-behaviours"])
def test_a_plug_in_name_that_is_no_module_name_is_refused_before_any_import(
    tmp_path: Path, module: str
) -> None:
    # '.outside.evil' became the absolute path /outside/evil.py beside any robot file.
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "evil.py").write_text(f"open({str(tmp_path / 'RAN')!r}, 'w').close()\n")
    robot = tmp_path / "r.yaml"
    robot.write_text(ROBOT4.replace("robot: robot4\n", f"robot: robot4\nplugins: ['{module}']\n"))
    with pytest.raises(ConfigError) as info:
        load_robot(robot)
    [problem] = info.value.problems
    assert problem.startswith(f"{robot}:4:") and "is not a module name" in problem
    assert not (tmp_path / "RAN").exists()


def test_a_folder_taken_for_a_namespace_package_is_said_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "shy").mkdir()
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(PluginError, match="found only as a folder"):
        BEHAVIOURS.resolve("shy:Shy")


@pytest.mark.parametrize("name", sorted(p.name for p in (REPO / "robots").glob("*.yaml")))
def test_every_shipped_robot_file_validates_unchanged(name: str) -> None:
    assert main(["check", str(REPO / "robots" / name)]) == 0


@pytest.mark.parametrize("name", sorted(p.name for p in (REPO / "sims").glob("*.yaml")))
def test_every_shipped_arena_file_validates_unchanged(name: str) -> None:
    arena = load_arena(REPO / "sims" / name)
    assert arena.mission.type in MISSIONS.available()


def test_the_schema_lists_every_known_sensor_kind(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    for kind in ("light", "rangefinder", "wheel_encoder", "bump"):
        assert any(
            d.get("properties", {}).get("kind", {}).get("const") == kind
            for d in schema["$defs"].values()
        ), kind


def test_the_readme_s_behaviour_snippet_works_from_a_user_s_own_file(tmp_path: Path) -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    snippet = readme.split("```python\n", 1)[1].split("```", 1)[0]
    assert '@subsume.register("zigzag")' in snippet
    (tmp_path / "zigzag.py").write_text(snippet)
    robot = tmp_path / "zig.yaml"
    robot.write_text(
        "robot: zig\nplugins: [zigzag]\n"
        "motor:\n  moves: {spin_left: [-0.5, 0.5]}\n"
        "behaviours:\n  - {name: zig, type: zigzag, priority: 1}\n"
        f"backend: {{type: sim, arena: {REPO / 'sims' / 'arena.yaml'}}}\n"
    )
    assert main(["check", str(robot)]) == 0
    result = subsume.run(robot, duration_s=5.0)
    assert result.failures == {}
    assert 0 < result.wins["zig"] < result.iterations


def test_a_behaviour_whose_run_is_not_async_is_refused_by_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "plain.py").write_text(
        "import subsume\n\n\n"
        "@subsume.register('plain_run')\n"
        "class Plain(subsume.Behaviour[subsume.NoParams]):\n"
        "    def run(self) -> None:\n"
        "        self.propose('forward')\n"
    )
    robot = tmp_path / "plain.yaml"
    robot.write_text(
        "robot: plain\nplugins: [plain]\n"
        "motor:\n  moves: {forward: [0.5, 0.5]}\n"
        "behaviours:\n  - {name: p, type: plain_run, priority: 1}\n"
    )
    assert main(["check", str(robot)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{robot}:6:")
    assert "behaviours.0.type: plain:Plain.run is not a coroutine function" in err


def test_an_exception_in_a_types_check_inputs_is_a_located_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "picky.py").write_text(
        "import subsume\n\n\n"
        "@subsume.register('picky')\n"
        "class Picky(subsume.Behaviour[subsume.NoParams]):\n"
        "    @classmethod\n"
        "    def check_inputs(cls, params, inputs):\n"
        "        return 1 / 0\n\n"
        "    async def run(self) -> None:\n"
        "        return None\n"
    )
    robot = tmp_path / "picky.yaml"
    robot.write_text(
        "robot: picky\nplugins: [picky]\n"
        "motor:\n  moves: {forward: [0.5, 0.5]}\n"
        "behaviours:\n  - {name: p, type: picky, priority: 1}\n"
    )
    assert main(["check", str(robot)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "behaviours.0.inputs: Picky.check_inputs raised ZeroDivisionError" in err
    assert "picky.py:8: return 1 / 0" in err
