"""The course mission: laps from progress along the tape, time on the line, collisions."""

from __future__ import annotations

import math

import pytest
from conftest import REPO

from subsume.backends.base import BackendEvent
from subsume.core.files import load_arena, load_robot
from subsume.errors import ConfigError
from subsume.missions.course import CourseMission, CourseMissionConfig, Polyline
from subsume.schema.arena import ArenaConfig, Lamp, Tape

ROBOT = load_robot(REPO / "robots" / "linefollower.yaml")
#: A 2 m x 1 m closed rectangle of tape, 6 m round.
SQUARE = Tape(points_m=[(0.5, 0.5), (2.5, 0.5), (2.5, 1.5), (0.5, 1.5)], closed=True)
ARENA = ArenaConfig(
    name="square", size_m=(3.0, 2.0), lamps=[Lamp(position_m=(0.2, 0.2))], tape=[SQUARE]
)


def mission(**fields: object) -> CourseMission:
    m = CourseMissionConfig.model_validate(fields).create(ARENA, ROBOT)
    assert isinstance(m, CourseMission)
    return m


def round_the_square(offset_m: float = 0.0, step_m: float = 0.01) -> list[tuple[float, float]]:
    """Points along the square, ``offset_m`` inside it, one every ``step_m``."""
    path = Polyline(SQUARE.points_m)
    out = []
    for k in range(round(path.length_m / step_m)):
        s = k * step_m
        if s < 2.0:
            out.append((0.5 + s, 0.5 + offset_m))
        elif s < 3.0:
            out.append((2.5 - offset_m, 0.5 + s - 2.0))
        elif s < 5.0:
            out.append((2.5 - (s - 3.0), 1.5 - offset_m))
        else:
            out.append((0.5 + offset_m, 1.5 - (s - 5.0)))
    return out


def drive(m: CourseMission, points: list[tuple[float, float]], t0: float = 0.0) -> float:
    t = t0
    for x, y in points:
        t += 0.05
        m.on_iteration(t, (x, y, 0.0))
    return t


def test_projection_gives_the_arc_length_and_the_distance() -> None:
    path = Polyline(SQUARE.points_m)
    assert path.closed and path.length_m == pytest.approx(6.0)
    assert path.project(1.0, 0.6) == pytest.approx((0.5, 0.1))
    assert path.project(2.4, 1.0) == pytest.approx((2.5, 0.1))


def test_two_laps_round_the_course_count_two_across_the_seam() -> None:
    m = mission()
    t = drive(m, round_the_square() * 2 + round_the_square()[:100])
    metrics = m.metrics()
    assert metrics["laps"] == 2
    assert metrics["progress_m"] == pytest.approx(13.0, abs=0.02)
    assert metrics["first_lap_s"] == pytest.approx(600 * 0.05, abs=0.06)
    assert metrics["on_line"] == 1.0
    assert t > 0


def test_the_other_way_round_counts_too() -> None:
    m = mission()
    drive(m, [(0.5, 0.5), *reversed(round_the_square())])
    assert m.metrics()["laps"] == 1
    assert m.metrics()["progress_m"] == pytest.approx(-6.0, abs=0.02)


def test_going_back_and_forth_makes_no_laps() -> None:
    m = mission()
    stretch = round_the_square()[:150]
    drive(m, (stretch + list(reversed(stretch))) * 5)
    assert m.metrics()["laps"] == 0
    assert abs(m.metrics()["progress_m"]) < 0.02  # type: ignore[arg-type]


def test_on_line_is_the_share_of_iterations_near_the_tape() -> None:
    m = mission(on_line_m=0.05)
    points = round_the_square()
    # 0.2 m inside the tape along the middle of the first straight: off the line, on the track.
    points[20:180] = [(x, y + 0.2) for x, y in points[20:180]]
    drive(m, [*points, points[0]])
    assert m.metrics()["on_line"] == pytest.approx(441 / 601)
    assert m.metrics()["laps"] == 1


def test_progress_far_from_the_tape_is_not_counted() -> None:
    # A shortcut across the middle of the square, more than track_m from the tape, gains
    # nothing; rejoining picks progress up from where the robot comes back.
    m = mission(track_m=0.3)
    shortcut = [(1.5, 0.5 + 0.01 * k) for k in range(101)]
    drive(m, round_the_square()[:100] + shortcut)
    assert m.metrics()["progress_m"] == pytest.approx(1.0, abs=0.02)


def test_contacts_are_collisions() -> None:
    m = mission()
    m.on_event(BackendEvent(1.0, "rock_contact", {"rock": 0}))
    m.on_event(BackendEvent(2.0, "lap", {"laps": 1}))
    m.on_event(BackendEvent(3.0, "bucket_contact", {"bucket": 0}))
    assert (m.metrics()["collisions"], m.metrics()["collided"]) == (2, True)
    assert set(m.metrics()) == set(m.METRICS)


def test_end_after_laps_finishes_the_episode() -> None:
    m = mission(end_after_laps=1)
    drive(m, round_the_square()[:500])
    assert not m.finished()
    drive(m, [*round_the_square()[500:], (0.5, 0.5)], 25.0)
    assert m.finished()


def test_a_course_without_that_tape_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="the course is tape 1 but the arena has 1 tape lines"):
        CourseMissionConfig(tape=1).create(ARENA, ROBOT)


def test_the_course_arena_declares_the_course_mission() -> None:
    arena = load_arena(REPO / "sims" / "course.yaml")
    assert isinstance(arena.mission, CourseMissionConfig)
    assert Polyline(arena.tape[0].points_m).length_m == pytest.approx(3.2 + 1.8 * math.pi, abs=0.05)
