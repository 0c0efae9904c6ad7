"""The page's what-if, in this process: the last N seconds of a run again with the edited
file, taken over at T - N by the hot reload's hand-over (virtual time, no server)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from subsume.core.files import load_robot
from subsume.core.session import Session
from subsume.schema.robot import RobotConfig
from subsume.serve.board import Board
from subsume.serve.whatif import what_if

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"
WIRED = REPO / "docs" / "arbitration" / "robot4-wired.yaml"


def edited(robot: Path, old: str, new: str) -> RobotConfig:
    from subsume.core.files import validate_robot
    from subsume.schema.loader import parse_document

    text = robot.read_text(encoding="utf-8")
    assert old in text
    return validate_robot(parse_document(text.replace(old, new, 1), robot))


def records(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


def lines_before(path: Path, t: float) -> list[str]:
    """The trace's lines (the header too) up to the first record at or after ``t``."""
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        r = json.loads(line)
        if r.get("type") in ("it", "event") and r["t"] >= t - 1e-9:
            break
        out.append(line)
    return out


def winners(path: Path) -> list[tuple[float, str | None]]:
    return [(r["t"], r["winner"]) for r in records(path) if r.get("type") == "it"]


def iteration_lines(path: Path) -> list[str]:
    return [line for line in path.read_text(encoding="utf-8").splitlines() if '"type":"it"' in line]


def test_the_edit_acts_only_from_t_minus_n_and_before_it_the_runs_are_one(tmp_path: Path) -> None:
    start = load_robot(ROBOT4)
    # random walk on top: it always proposes, so from the hand-over on it wins every iteration.
    on_top = edited(ROBOT4, "    priority: 10\n", "    priority: 50\n")
    r = what_if(start, on_top, seed=3, now_s=30.0, seconds=10.0, robot_file=ROBOT4, keep=tmp_path)
    assert r is not None
    assert (r.from_s, r.to_s) == (20.0, 30.0)
    assert r.window_text == "the last 10.0 s: 20.0\u201330.0 s"
    now, edit = tmp_path / "now.jsonl", tmp_path / "edited.jsonl"
    before = lines_before(now, 20.0)
    assert len(before) > 400 and before == lines_before(edit, 20.0), "one run up to 20 s"
    was, then = winners(now), winners(edit)
    assert {w for t, w in then if t < 20.0 - 1e-9} != {"random_walk"}  # not on top before
    assert {w for t, w in then if t >= 20.0 - 1e-9} == {"random_walk"}  # on top from 20 s
    assert {w for t, w in was if t >= 20.0 - 1e-9} != {"random_walk"}
    # Both hand over at 20 s: the now run to the file it ran, the edited run to the edit.
    reloads = [[r["t"] for r in records(p) if r.get("kind") == "reload"] for p in (now, edit)]
    assert reloads == [[20.0], [20.0]]
    assert not r.identical and r.diff["window"] == [20.0, 30.0]
    assert "compared: 20.00-30.00 s only" in r.text
    assert r.diff["divergence"]["t_s"] >= 20.0
    share = r.diff["control_share"]["random_walk"]
    assert share["b"] == 1.0 and share["a"] < 1.0  # over the window, not the whole run
    assert r.diff["iterations"] == [201, 201]


@pytest.mark.parametrize(("robot", "seed"), [(ROBOT4, 3), (WIRED, 2)])
def test_an_edit_that_changes_nothing_compares_identical(robot: Path, seed: int) -> None:
    start = load_robot(robot)
    same = edited(robot, "\nrobot:", "\n# only a comment\nrobot:")
    # Wired, at 40 s: both wires may be holding at the hand-over; both runs hand over.
    r = what_if(start, same, seed=seed, now_s=60.0, seconds=20.0, robot_file=robot)
    assert r is not None and r.identical, r.text
    assert r.text.endswith("identical: the same iterations, events and results")


def test_the_runs_own_reloads_are_replayed_at_their_times(tmp_path: Path) -> None:
    start = load_robot(ROBOT4)
    first_edit = edited(ROBOT4, "forward_s: [2.0, 6.0]", "forward_s: [0.5, 1.0]")
    board = Board(frame_hz=1e9)
    board.control("pace", "max")
    live = tmp_path / "live.jsonl"
    # The live run: hot-reloaded at 12 s (as the page's Apply does), watched by the board.
    Session(
        start,
        seed=3,
        duration_s=30.0,
        trace=live,
        observers=[board],
        realtime=True,
        robot_file=ROBOT4,
        reloads=[(12.0, first_edit)],
    ).run_sync()
    first, reloads = board.replay()
    assert first is start and [t for t, _ in reloads] == [pytest.approx(12.0)]
    keep = tmp_path / "rerun"
    keep.mkdir()
    current = board.reloads[-1][1]
    # The window 20-30 s: the reload at 12 s is before it, and replayed in both runs.
    r = what_if(
        first,
        current,
        seed=3,
        now_s=board.now,
        seconds=10.0,
        reloads=reloads,
        robot_file=ROBOT4,
        keep=keep,
        seen=board.winners(20.0, 30.0),
    )
    assert r is not None and r.identical and r.replayed == (pytest.approx(12.0),)
    assert r.departs_s is None, "the now run is the run as it ran"
    assert iteration_lines(keep / "now.jsonl") == iteration_lines(live)
    # The window 5-30 s holds the reload: the now run takes it at 12 s, the edited run runs
    # the edited file from 5 s on.
    r = what_if(
        first,
        current,
        seed=3,
        now_s=board.now,
        seconds=25.0,
        reloads=reloads,
        robot_file=ROBOT4,
        keep=keep,
        seen=board.winners(5.0, 30.0),
    )
    assert r is not None and not r.identical and r.departs_s is None
    assert iteration_lines(keep / "now.jsonl") == iteration_lines(live)
    handed = [
        [x["t"] for x in records(keep / name) if x.get("kind") == "reload"]
        for name in ("now.jsonl", "edited.jsonl")
    ]
    assert handed == [[5.0, 12.0], [5.0]]
    assert r.diff["divergence"]["t_s"] >= 5.0


def test_a_window_as_long_as_the_run_runs_the_edited_file_from_the_start(tmp_path: Path) -> None:
    start = load_robot(ROBOT4)
    on_top = edited(ROBOT4, "    priority: 10\n", "    priority: 50\n")
    r = what_if(start, on_top, seed=3, now_s=8.0, seconds=60.0, robot_file=ROBOT4, keep=tmp_path)
    assert r is not None and (r.from_s, r.to_s) == (0.0, 8.0)
    assert {w for _, w in winners(tmp_path / "edited.jsonl")} == {"random_walk"}
    assert not [x for x in records(tmp_path / "edited.jsonl") if x.get("kind") == "reload"]


def test_a_wired_run_whose_hand_over_ends_a_hold_says_so() -> None:
    start = load_robot(WIRED)
    board = Board(frame_hz=1e9)
    board.control("pace", "max")
    Session(
        start, seed=2, duration_s=60.0, observers=[board], realtime=True, robot_file=WIRED
    ).run_sync()
    # At 40 s both wires hold (see test_board): the hand-over starts them afresh.
    r = what_if(
        start,
        start,
        seed=2,
        now_s=60.0,
        seconds=20.0,
        robot_file=WIRED,
        seen=board.winners(40.0, 60.0),
    )
    assert r is not None and r.identical
    assert r.departs_s is not None and r.departs_s >= 40.0
    assert f"from {r.departs_s:.2f} s" in r.text and "started the wires' holds" in r.text


def test_an_edit_a_running_robot_cannot_take_is_refused() -> None:
    start = load_robot(ROBOT4)
    bigger = edited(ROBOT4, "radius_m: 0.12", "radius_m: 0.15")
    with pytest.raises(ValueError, match="changing body needs a restart"):
        what_if(start, bigger, seed=3, now_s=10.0, seconds=5.0, robot_file=ROBOT4)
