"""The team's stepper: which robots publish at a jump, and in which order."""

from __future__ import annotations

from typing import Any

from subsume.backends.sim.team import TeamStepper


class _World:
    def __init__(self) -> None:
        self.robots: list[Any] = []

    def step_until(self, t_s: float) -> None:
        pass


class _Member:
    """A robot's backend as the stepper sees it: due at ``dues[0]``, then each next one."""

    def __init__(self, index: int, dues: list[float], log: list[tuple[float, int]]) -> None:
        self.robot = type("Robot", (), {"index": index})()
        self.dues = dues
        self.log = log
        self.is_open = True

    def next_event_time(self) -> float:
        return self.dues[0]

    def publish_due(self, t: float) -> float:
        self.log.append((t, self.robot.index))
        self.dues.pop(0)
        return self.dues[0]


def _stepper(schedules: list[list[float]]) -> tuple[TeamStepper, list[tuple[float, int]]]:
    stepper = TeamStepper(_World())  # type: ignore[arg-type]
    log: list[tuple[float, int]] = []
    stepper.members = [_Member(i, dues, log) for i, dues in enumerate(schedules)]  # type: ignore[misc]
    for member in reversed(stepper.members):  # scheduled out of placement order
        stepper.schedule(member)  # type: ignore[arg-type]
    return stepper, log


def test_the_robots_due_at_a_jump_publish_in_placement_order_soonest_first() -> None:
    inf = float("inf")
    # Robot 1 is due every 0.1 s, robots 0 and 2 every 0.05 s: at 0.1 all three are due,
    # robot 1 arriving there from its own time (0.0) and the others from 0.05.
    stepper, log = _stepper([[0.0, 0.05, 0.1, inf], [0.0, 0.1, inf], [0.0, 0.05, 0.1, inf]])
    while (t := stepper.next_event_time()) < inf:
        stepper.advance_to(t)
    assert log == [(0.0, 0), (0.0, 1), (0.0, 2), (0.05, 0), (0.05, 2), (0.1, 0), (0.1, 1), (0.1, 2)]


def test_a_robot_whose_run_ended_publishes_no_more() -> None:
    inf = float("inf")
    stepper, log = _stepper([[0.0, 0.05, inf], [0.0, 0.05, inf]])
    stepper.advance_to(0.0)
    stepper.members[0].is_open = False
    stepper.advance_to(stepper.next_event_time())
    assert log == [(0.0, 0), (0.0, 1), (0.05, 1)]
    assert stepper.next_event_time() == inf
