"""``subsume animate``: frames = duration / speed x fps, GIFs by Pillow, MP4 only with ffmpeg."""

from __future__ import annotations

import io
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest_data import SIM_ARGS, bad_traces, make_trace
from PIL import Image

from subsume.cli import main
from subsume.errors import UsageError
from subsume.observe.animate import animate_trace, frame_times
from subsume.observe.trace_data import load_trace


@pytest.fixture(scope="module")
def trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_trace(tmp_path_factory.mktemp("animate"), "sim", *SIM_ARGS)


def test_frame_times() -> None:
    assert frame_times(5.0, 15.0, 2.0, 4.0) == [5.0 + j * 0.5 for j in range(20)]
    assert len(frame_times(0.0, 30.0, 10.0, 10.0)) == 30
    assert len(frame_times(0.0, 0.01, 10.0, 10.0)) == 1  # never no frame at all
    with pytest.raises(UsageError):
        frame_times(3.0, 3.0, 1.0, 1.0)
    with pytest.raises(UsageError):
        frame_times(0.0, 3.0, 0.0, 1.0)


def test_gif_has_the_expected_frames(
    trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.gif"
    args = ["animate", str(trace), "-o", str(out), "--start", "5", "--end", "15"]
    assert main([*args, "--speed", "2", "--fps", "4"]) == 0
    captured = capsys.readouterr()
    assert "20 frames at 4 fps" in captured.out
    assert captured.err == ""  # no progress bar when stderr is not a terminal
    with Image.open(out) as gif:
        assert gif.n_frames == 20  # (15 - 5) / 2 * 4
        assert gif.info["duration"] == 250
        assert gif.size == (576, 336)


def test_frames_show_the_iteration_at_their_time(trace: Path, tmp_path: Path) -> None:
    info = animate_trace(trace, tmp_path / "a.gif", start=10.0, end=13.0, speed=1.0, fps=5.0)
    data = load_trace(trace)
    assert info.frames == 15
    assert info.times[1] == pytest.approx(10.2)
    assert info.indices == [data.index_at(t) for t in info.times]
    assert [data.t[i] for i in info.indices][:2] == pytest.approx([10.0, 10.2])


def test_decoded_frames_look_like_fresh_renders(trace: Path, tmp_path: Path) -> None:
    """Frames after the first store only changed pixels: decoded, they are whole again."""
    from subsume.observe.animate import _Frame

    out = tmp_path / "fidelity.gif"
    info = animate_trace(trace, out, start=14.0, end=22.0, speed=2.0, fps=2.0)
    frame = _Frame(load_trace(trace), 80.0)
    with Image.open(out) as gif:
        for j in (0, 3, info.frames - 1):
            gif.seek(j)
            decoded = np.asarray(gif.convert("RGB"), dtype=np.int16)
            fresh = frame.render(info.indices[j], info.times[j], j, info.frames)
            diff = np.abs(decoded - fresh[:, :, :3].astype(np.int16)).max(axis=2)
            assert diff.mean() < 8  # palette rounding only
            assert (diff > 80).mean() < 0.001


def test_a_fake_backend_trace_animates_the_panel_alone(tmp_path: Path) -> None:
    fake = make_trace(tmp_path, "fake", "--backend", "fake", "--duration", "2")
    info = animate_trace(fake, tmp_path / "fake.gif", speed=1.0, fps=3.0)
    assert info.frames == 6
    with Image.open(tmp_path / "fake.gif") as gif:
        assert gif.n_frames == 6


def test_whole_run_by_default(trace: Path, tmp_path: Path) -> None:
    info = animate_trace(trace, tmp_path / "all.gif", speed=30.0, fps=2.0)
    assert (info.start_s, info.end_s, info.frames) == (0.0, 30.0, 2)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_only_on_a_terminal(
    trace: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["animate", str(trace), "--start", "5", "--end", "15", "--speed", "2", "--fps", "1"]
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main([*args, "-o", str(tmp_path / "x.gif")]) == 0
    shown = terminal.getvalue()
    assert "x.gif: [" in shown and "5/5 frames" in shown
    assert shown.endswith("\r")  # the bar is erased before the summary line
    assert "5 frames at 1 fps" in capsys.readouterr().out
    monkeypatch.undo()  # stderr is a pipe again (pytest's capture): no bar at all
    assert main([*args, "-o", str(tmp_path / "y.gif")]) == 0
    assert capsys.readouterr().err == ""


def test_mp4_without_ffmpeg_is_a_one_line_error(
    trace: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg there
    assert main(["animate", str(trace), "-o", str(tmp_path / "run.mp4")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "ffmpeg" in err[0]
    assert not (tmp_path / "run.mp4").exists()


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not on PATH")
def test_mp4_with_ffmpeg(trace: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.mp4"
    info = animate_trace(trace, out, start=0.0, end=4.0, speed=2.0, fps=5.0)
    assert info.frames == 10
    assert out.stat().st_size > 1000


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["-o", "x.avi"], "unknown animation format"),
        (["--start", "40"], "outside the run"),
        (["--start", "10", "--end", "5"], "must come after"),
    ],
)
def test_usage_errors(
    options: list[str],
    message: str,
    trace: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["animate", str(trace), "-o", "x.gif", *options]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert message in err[0]


@pytest.mark.parametrize("kind", ["missing", "truncated", "not-a-trace"])
def test_bad_input_is_one_line_and_exit_2(
    kind: str, trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = bad_traces(tmp_path, trace)[kind]
    assert main(["animate", str(bad), "-o", str(tmp_path / "out.gif")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("subsume: ")
    assert str(bad) in lines[0]
    assert not (tmp_path / "out.gif").exists()
