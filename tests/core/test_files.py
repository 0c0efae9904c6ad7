"""Robot and arena files: telling one from the other, and the files a robot file names."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import pytest
import yaml
from conftest import REPO, make_config
from pydantic import BaseModel

from subsume.core.behaviour import Behaviour
from subsume.core.files import (
    check_named_files,
    file_kind,
    import_file_plugins,
    load_robot,
    named_file_problems,
    resolve_relative,
)
from subsume.core.registry import register
from subsume.errors import ConfigError
from subsume.schema.loader import Document, read_document

ROBOT4 = REPO / "robots" / "robot4.yaml"


def doc_of(tmp_path: Path, text: str, name: str = "f.yaml") -> Document:
    path = tmp_path / name
    path.write_text(text)
    return read_document(path)


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("robot: r\n", "robot"),
        ("behaviours: []\n", "robot"),
        ("robot: r\nlamps: []\n", "robot"),
        ("lamps: []\n", "arena"),
        ("size_m: [3, 3]\n", "arena"),
    ],
)
def test_a_file_is_a_robot_file_or_an_arena_file_by_its_top_level_keys(
    tmp_path: Path, text: str, kind: str
) -> None:
    assert file_kind(doc_of(tmp_path, text)) == kind


@pytest.mark.parametrize("text", ["name: x\n", "- robot\n"])
def test_a_file_with_neither_s_keys_is_one_located_problem(tmp_path: Path, text: str) -> None:
    with pytest.raises(ConfigError) as err:
        file_kind(doc_of(tmp_path, text))
    [problem] = err.value.problems
    assert problem.endswith(
        "<root>: neither a robot file (no 'robot' key) nor an arena file (no 'lamps')"
    )


def test_a_path_in_a_file_is_relative_to_that_file_s_folder(tmp_path: Path) -> None:
    assert resolve_relative(tmp_path / "robots" / "r.yaml", "../sims/a.yaml") == (
        tmp_path / "robots" / ".." / "sims" / "a.yaml"
    )
    assert resolve_relative(tmp_path / "r.yaml", "/abs/a.yaml") == Path("/abs/a.yaml")


def robot_naming(tmp_path: Path, arena: str) -> Path:
    path = tmp_path / "robot.yaml"
    path.write_text(ROBOT4.read_text().replace("arena: ../sims/arena.yaml", f"arena: {arena}"))
    return path


def test_a_named_arena_that_is_missing_is_a_problem_on_its_line(tmp_path: Path) -> None:
    path = robot_naming(tmp_path, "nowhere.yaml")
    config = load_robot(path)
    [problem] = named_file_problems(config, read_document(path))
    assert problem.startswith(f"{path}:")
    assert "backend.arena: no such file 'nowhere.yaml'" in problem
    with pytest.raises(ConfigError):
        check_named_files(config, path)
    # Named on the command line instead (--arena): not looked for.
    assert named_file_problems(config, read_document(path), given=("arena",)) == []
    check_named_files(config, path, given=("arena",))


def test_a_named_arena_that_is_there_is_checked_in_its_own_file(tmp_path: Path) -> None:
    arena = tmp_path / "arena.yaml"
    arena.write_text((REPO / "sims" / "arena.yaml").read_text())
    path = robot_naming(tmp_path, "arena.yaml")
    config = load_robot(path)
    assert named_file_problems(config, read_document(path)) == []
    check_named_files(config, path)
    arena.write_text(arena.read_text().replace("ambient: 0.15", "ambient: lots"))
    [problem] = named_file_problems(config, read_document(path))
    assert problem.startswith(f"{arena}:") and "ambient" in problem
    with pytest.raises(ConfigError) as err:
        check_named_files(config, path)
    assert err.value.problems == [problem]


def test_each_plugin_that_cannot_be_imported_is_a_problem_at_its_entry(tmp_path: Path) -> None:
    import_file_plugins(doc_of(tmp_path, "plugins: not-a-list\n"))
    import_file_plugins(doc_of(tmp_path, "plugins: [3]\n"))
    text = "plugins:\n  - no_such_module_here\n  - 3\n  - nor_this_one\n"
    with pytest.raises(ConfigError) as err:
        import_file_plugins(doc_of(tmp_path, text))
    assert [p.split(": ")[1] for p in err.value.problems] == ["plugins.0", "plugins.2"]


class FileParams(BaseModel):
    file: str = ""
    other: str = ""


@register("t_core_reads_a_file")
class ReadsAFile(Behaviour[FileParams]):
    FILE_PARAMS: ClassVar[tuple[str, ...]] = ("file",)

    async def run(self) -> None:
        pass


def test_a_param_that_names_a_file_is_taken_relative_to_the_robot_file(tmp_path: Path) -> None:
    def robot_with(params: dict[str, str]) -> Path:
        data = make_config([{"name": "a", "type": "t_core_reads_a_file", "priority": 1}])
        dumped = data.model_dump(mode="json")
        dumped["behaviours"][0]["params"] = params
        path = tmp_path / "robots" / "r.yaml"
        path.parent.mkdir(exist_ok=True)
        path.write_text(yaml.safe_dump(dumped))
        return path

    config = load_robot(robot_with({"file": "policy.onnx", "other": "x.onnx"}))
    params = config.behaviours[0].params
    assert params == {"file": str(tmp_path / "robots" / "policy.onnx"), "other": "x.onnx"}
    config = load_robot(robot_with({"file": "", "other": "x.onnx"}))
    assert config.behaviours[0].params["file"] == ""  # none named: nothing to resolve


def test_an_arena_file_given_as_a_robot_file_is_one_sentence_that_says_so(tmp_path: Path) -> None:
    arena = tmp_path / "arena.yaml"
    arena.write_text((REPO / "sims" / "arena.yaml").read_text())
    with pytest.raises(ConfigError) as err:
        load_robot(arena)
    [problem] = err.value.problems
    assert "this is an arena file, not a robot file; run a robot in it with --arena" in problem
    # One with a robot key is a robot file, whatever else it has.
    mixed = tmp_path / "mixed.yaml"
    mixed.write_text("robot: r\nlamps: []\n")
    with pytest.raises(ConfigError) as err:
        load_robot(mixed)
    assert not any("this is an arena file" in p for p in err.value.problems)
