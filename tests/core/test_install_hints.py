"""A missing extra's hint gives a command that works where subsume was installed from."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from conftest import REPO

from subsume import cli
from subsume.cli import install_command, main


def test_from_a_checkout_the_hint_installs_the_checkout(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if it were not installed
    monkeypatch.chdir(tmp_path)
    robot = REPO / "robots" / "robot4.yaml"
    assert main(["batch", str(robot), "--episodes", "1", "--cluster", "local:1"]) == 2
    err = capsys.readouterr().err.strip()
    pip = Path(sys.executable).with_name("pip")
    assert err.endswith(
        f"install it with: {pip} install -e '{REPO}[cluster]'"
        " (this checkout; from PyPI: pip install 'subsume-robotics[cluster]')"
    )


def test_installed_from_pypi_the_hint_names_the_distribution(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(cli, "_checkout", lambda: None)
    assert install_command("plot") == "pip install 'subsume-robotics[plot]'"
