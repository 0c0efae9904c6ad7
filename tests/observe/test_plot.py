"""``subsume plot``: the picture's timeline shows the trace's winners, pixel for pixel."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest_data import SIM_ARGS, bad_traces, iterations, make_trace
from PIL import Image

from subsume.cli import main
from subsume.core.trace import read_trace
from subsume.observe.plot import plot_trace
from subsume.observe.trace_data import NONE, PALETTE, load_trace


@pytest.fixture(scope="module")
def traces(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("plot")
    return {
        "sim": make_trace(tmp, "sim", *SIM_ARGS),
        "fake": make_trace(tmp, "fake", "--backend", "fake", "--duration", "2"),
    }


def _rgb(colour: str) -> tuple[int, int, int]:
    return (int(colour[1:3], 16), int(colour[3:5], 16), int(colour[5:7], 16))


def test_timeline_data_and_pixels_match_the_winners(
    traces: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "run.png"
    drawn = plot_trace(traces["sim"], out)
    its = iterations(traces["sim"])
    assert out.exists()
    # The plot data: one winner per iteration, as in the trace, one colour per behaviour.
    assert drawn.winners == [r["winner"] for r in its]
    names = [b["name"] for b in load_trace(traces["sim"]).header["behaviours"]]
    assert [drawn.colours[n] for n in names] == list(PALETTE[: len(names)])
    assert len(set(drawn.colours.values())) == len(drawn.colours)
    events = [r for r in read_trace(traces["sim"])[1] if r.get("type") == "event"]
    assert drawn.markers["bulb_reached"] == sum(r["kind"] == "bulb_reached" for r in events) == 1
    assert drawn.markers["stuck"] == sum(r["kind"] == "stuck" for r in events) > 0

    # The pixels: in the middle of every stretch of control at least 5 px wide, the strip
    # has that winner's colour.
    with Image.open(out) as image:
        rgb = image.convert("RGB")
        assert rgb.size == drawn.image_size
        x0, _, x1, _ = drawn.timeline_px
        px_per_it = (x1 - x0) / len(its)
        period = float(drawn.t[1] - drawn.t[0])
        checked: set[str] = set()
        start = 0
        for i in range(1, len(its) + 1):
            if i < len(its) and its[i]["winner"] == its[start]["winner"]:
                continue
            if (i - start) * px_per_it >= 5:
                middle = (start + i) // 2
                x, y = drawn.timeline_xy(its[middle]["t"] + period / 2)
                winner = its[middle]["winner"] or NONE
                assert rgb.getpixel((int(x), int(y))) == _rgb(drawn.colours[winner]), (
                    f"iteration {its[middle]['k']}: expected {winner}'s colour"
                )
                assert drawn.colour_at(middle) == drawn.colours[winner]
                checked.add(winner)
            start = i
    assert checked == set(names), "every behaviour's colour was sampled"


def test_plot_command(traces: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    out = traces["sim"].with_suffix(".png")
    assert main(["plot", str(traces["sim"])]) == 0
    assert out.exists()
    assert out.stat().st_size < 200_000
    assert f"{out}: 600 control iterations drawn" in capsys.readouterr().out


def test_a_fake_backend_trace_gets_the_timeline_alone(
    traces: dict[str, Path], tmp_path: Path
) -> None:
    drawn = plot_trace(traces["fake"], tmp_path / "fake.png")
    assert not drawn.has_arena
    assert not drawn.has_path
    assert drawn.winners == [r["winner"] for r in iterations(traces["fake"])]


def test_an_unknown_image_format_is_a_usage_error(
    traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plot", str(traces["sim"]), "-o", str(tmp_path / "x.bmpx")]) == 2
    err = capsys.readouterr().err
    assert "unknown image format" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", ["missing", "truncated", "not-a-trace"])
def test_bad_input_is_one_line_and_exit_2(
    kind: str, traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = bad_traces(tmp_path, traces["sim"])[kind]
    assert main(["plot", str(bad), "-o", str(tmp_path / "out.png")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("subsume: ")
    assert str(bad) in lines[0]
    assert "Traceback" not in captured.err
    assert not (tmp_path / "out.png").exists()
