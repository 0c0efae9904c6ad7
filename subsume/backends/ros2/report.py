"""What subsume tells ROS as a run goes: the winner on ``/<namespace>/winner`` and the run's
health on ``/diagnostics``.

The winner is a ``std_msgs/String`` holding one JSON object, published when control changes
hands (and kept for late subscribers: transient-local QoS)::

    {"time_s": 12.35, "winner": "goal_seeking", "move": "arc_left",
     "reason": "goal_seeking (20) proposes arc_left and suppresses random_walk (10)"}

``/diagnostics`` gets a ``diagnostic_msgs/DiagnosticArray`` once a second of the run's clock:
one status per behaviour (OK running, WARN done, ERROR failed; its proposal), one for the
sensors (WARN while one is stale, naming it) and one for control (the iteration rate held
over the last second against the configured rate; WARN below 90% of it).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from subsume.backends.ros2.node import qos
from subsume.core.observer import Observer

if TYPE_CHECKING:
    from subsume.backends.ros2.backend import Ros2Backend
    from subsume.core.motor import MotorState
    from subsume.core.observer import RunView
    from subsume.core.result import RunResult

__all__ = ["Ros2Report", "takeover_reason"]

#: Seconds of the run's clock between two /diagnostics messages.
DIAGNOSTICS_EVERY_S = 1.0
#: Below this share of the configured rate the control status is a warning.
RATE_WARN_SHARE = 0.9


def takeover_reason(
    previous: str | None, winner: str | None, command: str, priorities: dict[str, int]
) -> str:
    """One line on why control changed hands (as ``subsume explain`` says it).

    >>> takeover_reason("random_walk", "goal_seeking", "arc_left",
    ...                 {"random_walk": 10, "goal_seeking": 20})
    'goal_seeking (20) proposes arc_left and suppresses random_walk (10)'
    """
    if winner is None:
        return f"{previous} released: nobody proposes, the motors stop"
    wants = f"{winner} ({priorities.get(winner, '?')}) proposes {command}"
    if previous is None:
        return f"{wants}: nobody was in control"
    if priorities.get(winner, 0) > priorities.get(previous, 0):
        return f"{wants} and suppresses {previous} ({priorities.get(previous, '?')})"
    return f"{previous} released; {wants}, the highest layer proposing"


class Ros2Report(Observer):
    """Publishes the winner and ``/diagnostics`` through the backend's node."""

    def __init__(self, backend: Ros2Backend) -> None:
        self.backend = backend
        self._run: RunView | None = None
        self._winner_pub: Any = None
        self._diag_pub: Any = None
        self._last_winner: str | None = None
        self._started = False
        self._next_diag = 0.0
        self._window_start = 0.0
        self._window_count = 0
        #: The iteration rate held over the latest whole window (None before the first).
        self.rate_hz: float | None = None

    def start(self, run: RunView) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String

        node = self.backend.node
        if node is None:
            return
        self._run = run
        self._winner_pub = node.node.create_publisher(String, "winner", qos("latched"))
        self._diag_pub = node.node.create_publisher(DiagnosticArray, "/diagnostics", qos("command"))
        now = run.time()
        self._window_start = now
        self._next_diag = now + DIAGNOSTICS_EVERY_S

    def iteration(self, now: float, state: MotorState) -> None:
        if self._run is None:
            return
        winner = state.winner
        if winner != self._last_winner or not self._started:
            self._publish_winner(now, state)
        self._window_count += 1
        if now >= self._next_diag - 1e-9:
            span = now - self._window_start
            if span > 0:
                self.rate_hz = self._window_count / span
            self._window_start, self._window_count = now, 0
            self._next_diag = now + DIAGNOSTICS_EVERY_S
            self._publish_diagnostics()

    def _publish_winner(self, now: float, state: MotorState) -> None:
        from std_msgs.msg import String

        assert self._run is not None
        priorities = {b.name: b.priority for b in self._run.behaviours}
        previous, self._last_winner, self._started = self._last_winner, state.winner, True
        text = {
            "time_s": round(now, 4),
            "winner": state.winner,
            "move": state.move,
            "reason": takeover_reason(previous, state.winner, state.move, priorities),
        }
        self._winner_pub.publish(String(data=json.dumps(text)))

    def _publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        run = self._run
        assert run is not None
        ns = self.backend.namespace
        statuses = []
        ok, warn, error = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
        levels = {"running": ok, "idle": ok, "done": warn, "failed": error}
        for b in run.behaviours:
            state = b.state.value
            level = levels.get(state, warn)
            proposal = "none" if b.proposal is None else str(b.proposal)
            in_control = b.name == self._last_winner
            message = state + (", in control" if in_control else "")
            if b.failure:
                message += f": {b.failure}"
            statuses.append(
                DiagnosticStatus(
                    level=level,
                    name=f"subsume{ns}/behaviour/{b.name}",
                    message=message,
                    hardware_id=ns,
                    values=[
                        KeyValue(key="priority", value=str(b.priority)),
                        KeyValue(key="proposal", value=proposal),
                    ],
                )
            )
        stale = sorted(self.backend.stale)
        statuses.append(
            DiagnosticStatus(
                level=warn if stale else ok,
                name=f"subsume{ns}/sensors",
                message=("stale: " + ", ".join(stale) + "; the robot is stopped")
                if stale
                else "all fresh",
                hardware_id=ns,
                values=[KeyValue(key="stale", value=",".join(stale))],
            )
        )
        wanted = run.config.motor.rate_hz
        rate = self.rate_hz or 0.0
        statuses.append(
            DiagnosticStatus(
                level=ok if rate >= RATE_WARN_SHARE * wanted else warn,
                name=f"subsume{ns}/control",
                message=f"{rate:.1f} Hz of {wanted:g} Hz",
                hardware_id=ns,
                values=[
                    KeyValue(key="iteration_rate_hz", value=f"{rate:.3f}"),
                    KeyValue(key="configured_rate_hz", value=f"{wanted:g}"),
                ],
            )
        )
        array = DiagnosticArray(status=statuses)
        array.header.stamp = self.backend.node.node.get_clock().now().to_msg()  # type: ignore[union-attr]
        self._diag_pub.publish(array)

    def end(self, result: RunResult) -> None:
        self._run = None
