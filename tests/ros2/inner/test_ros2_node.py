"""NodeThread's direct subscriptions (the sensors' way in), real rclpy in the namespace."""

from __future__ import annotations

import threading
from typing import Any

from subsume.backends.ros2.node import NodeThread, qos

WAIT_S = 20.0
MESSAGES = 200


def test_a_direct_subscription_hears_every_message_in_order_on_its_reader_alone() -> None:
    from std_msgs.msg import Int32

    heard: list[tuple[int, str]] = []
    all_heard = threading.Event()

    def on_message(msg: Any) -> None:
        heard.append((msg.data, threading.current_thread().name))
        if len(heard) == MESSAGES:
            all_heard.set()

    robot = NodeThread("robot", "/direct")
    # Reliable with room for every message: none is dropped, so any loss or reordering is
    # the reader's (the executor taking some would show as another thread's name).
    robot.subscribe_direct(Int32, "count", on_message, qos("command", depth=MESSAGES))
    peer = NodeThread("peer", "/direct")
    pub = peer.node.create_publisher(Int32, "count", qos("command", depth=MESSAGES))
    robot.start()
    peer.start()
    try:
        assert _wait(lambda: pub.get_subscription_count() == 1), "the nodes never matched"
        for i in range(MESSAGES):
            pub.publish(Int32(data=i))
        assert all_heard.wait(WAIT_S), f"heard {len(heard)} of {MESSAGES} messages"
    finally:
        peer.close()
        robot.close()
    assert [value for value, _ in heard] == list(range(MESSAGES))
    assert {thread for _, thread in heard} == {"ros2 /direct reader"}


def test_a_direct_subscription_still_hears_of_a_publisher_with_an_incompatible_qos() -> None:
    # rclpy's own handler of the event logs a warning; the test's handler records it.
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import Int32

    events: list[tuple[str, str]] = []
    heard = threading.Event()

    def on_event(event: Any) -> None:
        events.append((type(event).__name__, threading.current_thread().name))
        heard.set()

    robot = NodeThread("robot", "/events")
    sub = robot.subscribe_direct(Int32, "count", lambda msg: None, qos("command"))
    for handler in sub.event_handlers:
        handler.callback = on_event
    peer = NodeThread("peer", "/events")
    # Best effort offered, reliable asked for: DDS refuses to match them and says so.
    peer.node.create_publisher(Int32, "count", qos_profile_sensor_data)
    robot.start()
    peer.start()
    try:
        assert heard.wait(WAIT_S), "no QoS event reached the subscription"
    finally:
        peer.close()
        robot.close()
    assert ("rmw_requested_qos_incompatible_event_status_t", "ros2 /events reader") in events


def test_closing_the_node_ends_its_reader_and_its_callbacks() -> None:
    from std_msgs.msg import Int32

    robot = NodeThread("robot", "/closing")
    robot.subscribe_direct(Int32, "count", lambda msg: None, qos("sensor"))
    robot.start()
    readers = [t for t in threading.enumerate() if t.name == "ros2 /closing reader"]
    assert len(readers) == 1
    robot.close()
    assert not readers[0].is_alive()
    robot.close()  # twice is harmless


def _wait(cond: Any) -> bool:
    done = threading.Event()
    for _ in range(int(WAIT_S / 0.01)):
        if cond():
            return True
        done.wait(0.01)
    return False


def test_a_sensor_subscription_keeps_ten_readings_while_its_reader_is_held_up() -> None:
    # A 4-element light sensor: 4 messages a reading. The reader is held up in its first
    # callback while ten readings come; the sensor-data profile's 5 would lose most of them.
    from sensor_msgs.msg import Illuminance

    from subsume.backends.ros2.backend import READINGS_KEPT, sensor_qos

    sent = 4 * READINGS_KEPT
    heard: list[float] = []
    held, all_sent, all_heard = threading.Event(), threading.Event(), threading.Event()

    def on_message(msg: Any) -> None:
        if not held.is_set():
            held.set()
            all_sent.wait(WAIT_S)
            threading.Event().wait(0.5)  # the messages' way into the history
        heard.append(msg.illuminance)
        if msg.illuminance == sent - 1:
            all_heard.set()

    robot = NodeThread("robot", "/held")
    robot.subscribe_direct(Illuminance, "light", on_message, sensor_qos(4))
    peer = NodeThread("peer", "/held")
    pub = peer.node.create_publisher(Illuminance, "light", qos("sensor"))
    robot.start()
    peer.start()
    try:
        assert _wait(lambda: pub.get_subscription_count() == 1), "the nodes never matched"
        # Best effort: the first may be lost on the way, so it goes until one is heard.
        assert _wait(lambda: held.is_set() or pub.publish(Illuminance(illuminance=-1.0))), (
            "the reader never took a message"
        )
        for i in range(sent):
            pub.publish(Illuminance(illuminance=float(i)))
        all_sent.set()
        assert all_heard.wait(WAIT_S), f"heard {heard}"
    finally:
        peer.close()
        robot.close()
    assert heard[-sent:] == [float(i) for i in range(sent)]
