"""ROS 2 latency: a sensor message to the command message it causes, subsume against a bare
rclpy echo node, and the iteration rate robot4 holds over ROS 2.

Two processes on loopback, inside a network namespace of their own with only ``lo`` (the
script makes one with ``unshare --net`` and runs itself in it: DDS discovery multicasts).
The measuring process publishes one ``sensor_msgs/Range`` and waits for the
``geometry_msgs/Twist`` that answers it before the next (ping-pong, so every latency is one
message's), over ``--messages`` messages after a warm-up:

* **echo**: a bare rclpy node that answers every Range with a Twist from its callback, with
  the same QoS as subsume (sensor data in, reliable out): the floor rclpy and DDS set;
* **subsume**: a ``Session`` with the ros2 backend: the Range becomes the sensor's signal on
  the run's loop, a behaviour that awaits every reading proposes a move that depends on it,
  ``motor.trigger: on_change`` applies it at once, and the backend publishes the Twist.

Both nodes run at once, each in its own namespace with a pinger of its own, and are
measured in turns of ``--turn`` messages (50), the order swapped every round. Each latency
is still one message's through one node, and within a turn the messages follow each other
as before; the turns only make both see the same load (measured one after the other, as
this bench first did, the load of a shared machine moved between the two and the ratio
with it: 0.23 and 1.78 in the same hour).

The range alternates between two values and the answer depends on it, so an answer is never
mistaken for a repeat. The sensor's declared rate is low (its staleness limit then never
trips while the bench pauses between phases); the control loop's own iterations run at 1 Hz.

Then robot4 (``robots/robot4.yaml``, 20 Hz control) runs ``--robot4-s`` seconds in real time
against ``subsume ros2-sim``: the iterations it held per second of its clock.

    .venv/bin/python bench/bench_ros2_latency.py [--messages 5000] [--turn 50] [--robot4-s 20]

It prints a report and ends with a one-line JSON summary. Goal: subsume's p95 at most 2 ms
and at most twice the echo node's.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
HERE = Path(__file__).resolve()
WARMUP = 200
GOAL_P95_MS = 2.0
GOAL_RATIO = 2.0
NEAR, FAR = 0.15, 0.65  # the two ranges sent in turn
ANSWER_TIMEOUT_S = 1.0


def isolated() -> bool:
    return sorted(name for _, name in socket.if_nameindex()) == ["lo"]


def reexec_isolated(argv: list[str]) -> int:
    """Run this script again inside a loopback-only network namespace."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        print("bench_ros2_latency: needs unshare and ip (util-linux, iproute2)", file=sys.stderr)
        return 2
    inner = " ".join(f"'{a}'" for a in [sys.executable, str(HERE), *argv])
    script = f"ip link set lo up && export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST && exec {inner}"
    done = subprocess.run(["unshare", "--net", "sh", "-c", script], check=False)
    if done.returncode != 0 and done.returncode != 1:
        print(
            "bench_ros2_latency: could not run in a network namespace of its own (unshare"
            " --net needs root or user namespaces); it never runs ROS 2 outside one",
            file=sys.stderr,
        )
    return done.returncode


# The robot node's side ---------------------------------------------------------------------

BENCH_ROBOT = {
    "robot": "latbot",
    "sensors": {
        "range": {
            "kind": "rangefinder",
            "count": 1,
            "angles_deg": [0],
            "rate_hz": 0.01,
        }
    },
    "motor": {
        "rate_hz": 1,
        "trigger": "on_change",
        "moves": {"near": [0.2, 0.2], "far": [0.6, 0.6]},
    },
    "behaviours": [
        {"name": "react", "type": "bench_ros2_react", "priority": 1, "inputs": {"range": "range"}}
    ],
    "backend": {"type": "ros2"},
}


def robot_node(namespace: str) -> int:
    """A Session on the ros2 backend whose one behaviour answers every reading."""
    from subsume.core.behaviour import Behaviour
    from subsume.core.registry import register
    from subsume.core.session import Session
    from subsume.schema.robot import RobotConfig

    @register("bench_ros2_react")
    class React(Behaviour):
        INPUTS = ("range",)

        async def run(self) -> None:
            sensor = self.inputs.range
            while True:
                value = await sensor.next()
                self.propose("near" if value[0] < 0.4 else "far")

    config = RobotConfig.model_validate(BENCH_ROBOT)
    session = Session(config, backend="ros2", duration_s=None, options={"namespace": namespace})
    session.run_sync(handle_signals=True)
    return 0


def echo_node(namespace: str) -> int:
    """A bare rclpy node: a Twist for every Range, from the callback."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import Range

    from subsume.backends.ros2.node import qos

    rclpy.init()
    node = Node("echo", namespace=namespace)
    pub = node.create_publisher(Twist, "cmd_vel", qos("command"))
    answer = Twist()

    def on_range(msg: Any) -> None:
        answer.linear.x = 0.05 if msg.range < 0.4 else 0.15
        pub.publish(answer)

    node.create_subscription(Range, "range", on_range, qos("sensor"))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    with contextlib.suppress(KeyboardInterrupt, Exception):
        executor.spin()
    return 0


# The measuring side ------------------------------------------------------------------------


class Pinger:
    """Publishes a Range, waits for the Twist that answers it; one at a time."""

    def __init__(self, namespace: str) -> None:
        from geometry_msgs.msg import Twist
        from sensor_msgs.msg import Range

        from subsume.backends.ros2.node import NodeThread, qos

        self.nt = NodeThread("pinger", namespace)
        node = self.nt.node
        self.pub = node.create_publisher(Range, "range", qos("sensor"))
        self.msg = Range()
        self.msg.header.frame_id = "range_0"
        self.msg.min_range, self.msg.max_range = 0.1, 0.8
        self._want: float | None = None
        self._got = threading.Event()
        self._at = 0
        node.create_subscription(Twist, "cmd_vel", self._on_twist, qos("command"))
        self.nt.start()

    def _on_twist(self, msg: Any) -> None:
        want = self._want
        if want is not None and abs(msg.linear.x - want) < 1e-9:
            self._at = time.perf_counter_ns()
            self._want = None
            self._got.set()

    def ping(self, i: int, answers: tuple[float, float]) -> int | None:
        """Nanoseconds from publish to answer, or None when none came."""
        near = i % 2 == 0
        self.msg.range = NEAR if near else FAR
        self._got.clear()
        self._want = answers[0] if near else answers[1]
        t0 = time.perf_counter_ns()
        self.pub.publish(self.msg)
        if not self._got.wait(ANSWER_TIMEOUT_S):
            self._want = None
            return None
        return self._at - t0

    def ready(self, answers: tuple[float, float], timeout_s: float = 30.0) -> bool:
        """Ping until answered: both nodes have found each other."""
        deadline = time.monotonic() + timeout_s
        i = 0
        while time.monotonic() < deadline:
            if self.ping(i, answers) is not None:
                return True
            i += 1
        return False

    def close(self) -> None:
        self.nt.close()


def percentile(sorted_ns: list[int], q: float) -> float:
    k = min(len(sorted_ns) - 1, max(0, round(q / 100 * (len(sorted_ns) - 1))))
    return sorted_ns[k] / 1e6


class Target:
    """One node under test: its process and the pinger that talks to it."""

    def __init__(
        self, name: str, child: list[str], namespace: str, answers: tuple[float, float]
    ) -> None:
        self.name, self.answers = name, answers
        # Its stdout is not ours (the report and its JSON line last are all there is on it);
        # its stderr is, unread by a pipe that a chatty node could fill and block on.
        self.proc = subprocess.Popen(child, cwd=REPO, stdout=subprocess.DEVNULL)
        self.pinger = Pinger(namespace)
        self.got: list[int] = []
        self.lost = 0

    def ping(self, i: int) -> None:
        dt = self.pinger.ping(i, self.answers)
        if dt is None:
            self.lost += 1
        else:
            self.got.append(dt)

    def close(self) -> None:
        self.pinger.close()
        self.proc.terminate()
        try:
            self.proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()

    def figures(self) -> dict[str, Any]:
        got = sorted(self.got)
        return {
            "messages": len(got),
            "lost": self.lost,
            "p50_ms": round(percentile(got, 50), 4),
            "p95_ms": round(percentile(got, 95), 4),
            "p99_ms": round(percentile(got, 99), 4),
            "max_ms": round(got[-1] / 1e6, 4),
            "mean_ms": round(statistics.fmean(got) / 1e6, 4),
        }


def measure(
    specs: list[tuple[str, list[str], str, tuple[float, float]]], messages: int, turn: int
) -> Any:
    """Every node's latencies, measured in turns of ``turn`` messages (the order swapped
    every round), so that all of them see the same load of the machine; within a turn the
    messages follow each other as they did when each node was measured in one piece."""
    targets: list[Target] = []
    try:
        for spec in specs:
            targets.append(Target(*spec))
        for t in targets:
            if not t.pinger.ready(t.answers):
                raise SystemExit(f"bench_ros2_latency: the {t.name} node never answered")
        for i in range(WARMUP):
            for t in targets:
                t.pinger.ping(i, t.answers)
        load_before = os.getloadavg()[0]
        for k, start in enumerate(range(0, messages, turn)):
            for t in targets if k % 2 == 0 else reversed(targets):
                for i in range(start, min(start + turn, messages)):
                    t.ping(i)
        load_after = os.getloadavg()[0]
    finally:
        for t in targets:
            t.close()
    return [t.figures() for t in targets], (load_before, load_after)


def robot4_rate(seconds: float) -> dict[str, Any]:
    """robot4 in real time against ros2-sim: control iterations per second, from the times
    its trace records them (the wait for the first readings left out)."""
    import tempfile

    cli = [sys.executable, "-m", "subsume.cli"]
    robot4 = str(REPO / "robots" / "robot4.yaml")
    sim = subprocess.Popen(
        [*cli, "ros2-sim", robot4, "--namespace", "rate4"],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    with tempfile.TemporaryDirectory() as tmp:
        trace = Path(tmp) / "robot4.jsonl"
        try:
            run = subprocess.run(
                [
                    *cli,
                    *("run", robot4, "--backend", "ros2", "--namespace", "rate4"),
                    *("--duration", str(seconds), "--json", "--trace", str(trace)),
                ],
                cwd=REPO,
                capture_output=True,
                text=True,
                timeout=seconds + 120,
                check=False,
            )
        finally:
            sim.terminate()
            sim.communicate(timeout=20)
        if run.returncode != 0:
            raise SystemExit(f"bench_ros2_latency: robot4 over ROS 2 failed: {run.stderr.strip()}")
        records = [json.loads(line) for line in trace.read_text(encoding="utf-8").splitlines()]
    times = [r["t"] for r in records if r["type"] == "it"]
    late = sum(1 for r in records if r["type"] == "event" and r["kind"] == "late_iteration")
    out = json.loads(run.stdout)
    span = times[-1] - times[0]
    held = (len(times) - 1) / span
    gaps = sorted(b - a for a, b in itertools.pairwise(times))
    return {
        "iterations": len(times),
        "span_s": round(span, 3),
        "held_hz": round(held, 3),
        "configured_hz": 20.0,
        "held_over_configured": round(held / 20.0, 4),
        "longest_gap_ms": round(gaps[-1] * 1000, 2),
        "late_iterations": late,
        "stale_stops": out.get("stale", 0),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=5000)
    parser.add_argument("--robot4-s", type=float, default=20.0)
    parser.add_argument(
        "--turn", type=int, default=50, help="messages to one node before the other's turn"
    )
    parser.add_argument("--robot-node", metavar="NS", help=argparse.SUPPRESS)
    parser.add_argument("--echo-node", metavar="NS", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.robot_node:
        return robot_node(args.robot_node)
    if args.echo_node:
        return echo_node(args.echo_node)
    if not isolated():
        return reexec_isolated(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from subsume.backends.ros2.mapping import twist_from_powers

    me = [sys.executable, str(HERE)]
    sub_answers = tuple(
        twist_from_powers(p, p, wheel_base_m=0.2, max_speed_m_s=0.25)[0] for p in (0.2, 0.6)
    )
    (echo, subsume), load = measure(
        [
            ("echo", [*me, "--echo-node", "/echo"], "/echo", (0.05, 0.15)),
            ("subsume", [*me, "--robot-node", "/latbot"], "/latbot", sub_answers),  # type: ignore[list-item]
        ],
        args.messages,
        max(1, args.turn),
    )
    ratio = subsume["p95_ms"] / echo["p95_ms"]
    rate = robot4_rate(args.robot4_s)
    met = subsume["p95_ms"] <= GOAL_P95_MS and ratio <= GOAL_RATIO
    # Whether the floor itself is within the 2 ms: on a machine whose cores are busy with
    # other work, the bare node's p95 was 8 to 24 ms, each wake-up of either node and of the
    # pinger waiting for a core, and no node of its priority can meet the goal there.
    floor_met = echo["p95_ms"] <= GOAL_P95_MS
    for name, r in (("echo (bare rclpy)", echo), ("subsume", subsume)):
        print(
            f"{name}: Range -> Twist over {r['messages']} messages ({r['lost']} lost):"
            f" p50 {r['p50_ms']} ms, p95 {r['p95_ms']} ms, p99 {r['p99_ms']} ms,"
            f" max {r['max_ms']} ms"
        )
    print(
        f"measured in turns of {max(1, args.turn)} messages; load average"
        f" {load[0]:.2f} before, {load[1]:.2f} after"
    )
    print(
        f"subsume p95 / echo p95: {ratio:.2f} (goal <= {GOAL_RATIO:g});"
        f" subsume p95 {subsume['p95_ms']} ms (goal <= {GOAL_P95_MS:g} ms):"
        f" {'met' if met else 'not met'}"
    )
    if not floor_met:
        print(
            f"the bare rclpy node's own p95 is {echo['p95_ms']} ms, above the {GOAL_P95_MS:g} ms"
            " goal too: the wake-ups wait for a core (see the load average)"
        )
    print(
        f"robot4 over ROS 2 (real time, against ros2-sim): {rate['iterations']} iterations"
        f" in {rate['span_s']} s = {rate['held_hz']} Hz of its configured 20 Hz"
        f" ({rate['held_over_configured']:.1%}); longest gap {rate['longest_gap_ms']} ms,"
        f" {rate['late_iterations']} late iterations, {rate['stale_stops']} stale stops"
    )
    print(
        json.dumps(
            {
                "echo": echo,
                "subsume": subsume,
                "p95_ratio": round(ratio, 3),
                "goal_met": met,
                "echo_p95_within_goal": floor_met,
                "load_average": [round(load[0], 2), round(load[1], 2)],
                "robot4": rate,
            },
            sort_keys=True,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
