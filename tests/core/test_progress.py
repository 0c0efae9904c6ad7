"""One progress bar, the same on every command, on a terminal only."""

from __future__ import annotations

import io
import re
import sys

import pytest
from conftest import REPO

from subsume.cli import main
from subsume.progress import ProgressBar

ROBOT4 = str(REPO / "robots" / "robot4.yaml")
BAR = r"\[#* *\] [\d.]+/[\d.]+ "


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_bar_shows_rate_and_estimate_and_erases_itself() -> None:
    tty = Tty()
    bar = ProgressBar(120, "episodes", stream=tty, min_interval_s=0.0)
    bar._t0 -= 10.0  # as if 10 s had passed
    bar.update(30, "1 failed")
    shown = tty.getvalue()
    assert re.search(r"\[#{7} {23}\] 30/120 episodes  3\.0/s  ETA 30 s  1 failed", shown), shown
    bar.close()
    assert tty.getvalue().endswith("\r")


def test_nothing_is_drawn_off_a_terminal() -> None:
    pipe = io.StringIO()
    bar = ProgressBar(3, "frames", stream=pipe)
    for j in range(4):
        bar.update(j)
    bar.close()
    assert pipe.getvalue() == ""


@pytest.mark.parametrize(
    ("args", "unit"),
    [
        (["run", ROBOT4, "--duration", "2"], "s"),
        (["batch", ROBOT4, "--episodes", "2", "--duration", "2", "--workers", "1"], "episodes"),
    ],
)
def test_run_and_batch_draw_the_same_bar_on_a_terminal(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], args: list[str], unit: str
) -> None:
    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    assert main(args) == 0
    assert re.search(BAR + unit, tty.getvalue()), tty.getvalue()


def test_a_batch_on_a_terminal_shows_an_estimate_of_the_time_left(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import subsume.progress

    class EveryUpdate(ProgressBar):  # a fast machine finishes episodes within 0.1 s
        def __init__(self, *args: object, **kwargs: object) -> None:
            super().__init__(*args, **kwargs, min_interval_s=0.0)  # type: ignore[arg-type]

    monkeypatch.setattr(subsume.progress, "ProgressBar", EveryUpdate)
    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    args = ["batch", ROBOT4, "--episodes", "3", "--duration", "5", "--workers", "1"]
    assert main(args) == 0
    assert re.search(BAR + r"episodes  [\d.]+/s  ETA \d+ s", tty.getvalue()), tty.getvalue()
