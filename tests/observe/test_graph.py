"""``subsume graph`` draws a robot file's network, PNG or SVG; a bad file is exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import REPO

from subsume.cli import main

BROOKS = REPO / "examples" / "05_brooks_network" / "brooks.yaml"


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_graph_draws_the_layers_and_wires_of_a_robot_file(
    tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / f"net{suffix}"
    assert main(["graph", str(BROOKS), "-o", str(out)]) == 0
    assert capsys.readouterr().out == f"{out}: 4 layers, 3 wires drawn\n"
    head = out.read_bytes()[:400]
    assert head.startswith(b"\x89PNG") if suffix == ".png" else b"<svg" in head


def test_graph_of_a_strict_priority_robot_has_no_wires(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "robot4.svg"
    assert main(["graph", str(REPO / "robots" / "robot4.yaml"), "-o", str(out)]) == 0
    assert capsys.readouterr().out == f"{out}: 4 layers, 0 wires drawn\n"


def test_graph_of_an_invalid_file_is_a_located_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(BROOKS.read_text().replace("by: avoid,", "by: avod,"))
    assert main(["graph", str(bad), "-o", str(tmp_path / "net.svg")]) == 2
    assert f"{bad}:" in capsys.readouterr().err
    assert not (tmp_path / "net.svg").exists()
