"""``subsume export TRACE -o run.mcap``: a trace as an MCAP file that Foxglove opens as is.

Written with the Foxglove SDK (the ``mcap`` extra), whose channels carry Foxglove's own
well-known schemas, so the 3D, Log, Plot and Raw Messages panels need no plug-in:

| topic | schema | what |
|---|---|---|
| ``/arena`` | ``foxglove.SceneUpdate`` | walls, lamps, buckets, rocks and tape, once |
| ``/robot`` | ``foxglove.SceneUpdate`` | the body, its heading and the sensor rays, per iteration |
| ``/robot/pose`` | ``foxglove.PoseInFrame`` | the true pose in frame ``arena``, per iteration |
| ``/tf`` | ``foxglove.FrameTransform`` | ``arena`` -> ``robot``, per iteration |
| ``/log`` | ``foxglove.Log`` | takeovers with their reason, and every event |
| ``/subsume/control`` | JSON | winner, its priority, move, powers, gating |
| ``/subsume/proposals`` | JSON | every layer's proposal |
| ``/subsume/sensors`` | JSON | every sensor's reading |
| ``/subsume/events`` | JSON | every event with its fields |

Message times are the trace's (simulated seconds, as nanoseconds).

``subsume export TRACE -o run.mcap --ros2`` writes the same run as a ROS 2 bag instead
(profile ``ros2``, CDR messages with ``ros2msg`` schemas, the ``ros2`` extra): the robot's
``cmd_vel``, its sensors as the ROS 2 backend maps them, ``winner``, ``pose`` and ``events``
in its namespace (docs/ros2.md).

>>> export_mcap(load_trace("/tmp/t.jsonl"), "/tmp/t.mcap").iterations  # doctest: +SKIP
2400
"""

from __future__ import annotations

import errno
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.observe.scene import (
    EVENT_ERRORS,
    EVENT_WARNINGS,
    TAPE_COLOUR,
    WALL_COLOUR,
    ExportCounts,
    arena_solids,
    arena_tape,
    ray_segment,
    sees,
    sensor_rays,
    takeover_reason,
)
from subsume.observe.trace_data import TraceData
from subsume.outputs import FileOutput

if TYPE_CHECKING:
    from foxglove.messages import Color, Pose, SceneEntity

__all__ = ["export_mcap"]

_FRAME = "arena"


def _ns(t: float) -> int:
    return max(round(t * 1e9), 0)


def _colour(hex_colour: str, alpha: float = 1.0) -> Color:
    from foxglove.messages import Color

    h = hex_colour.lstrip("#")
    r, g, b = (int(h[i : i + 2], 16) / 255 for i in (0, 2, 4))
    return Color(r=r, g=g, b=b, a=alpha)


def _pose(x: float, y: float, z: float, yaw: float) -> Pose:
    from foxglove.messages import Pose, Quaternion, Vector3

    return Pose(
        position=Vector3(x=x, y=y, z=z),
        orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )


def _json_schema(name: str, description: str) -> Any:
    import foxglove

    schema = {"title": name, "description": description, "type": "object"}
    return foxglove.Schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode())


def _arena_entities(data: TraceData, t_ns: int) -> list[SceneEntity]:
    from foxglove.messages import (
        CubePrimitive,
        CylinderPrimitive,
        LinePrimitive,
        LinePrimitiveLineType,
        Point3,
        SceneEntity,
        Timestamp,
        Vector3,
    )

    if data.arena is None:
        return []
    walls, cylinders, boxes = arena_solids(data.arena)
    stamp = Timestamp(t_ns // 10**9, t_ns % 10**9)

    def entity(name: str, **primitives: Any) -> SceneEntity:
        return SceneEntity(timestamp=stamp, frame_id=_FRAME, id=name, **primitives)

    wall_points = [Point3(x=p[0], y=p[1], z=w.height_m) for w in walls for p in (w.start, w.end)]
    entities = [
        entity(
            "walls",
            lines=[
                LinePrimitive(
                    type=LinePrimitiveLineType.LineList,
                    thickness=0.02,
                    points=wall_points,
                    color=_colour(WALL_COLOUR),
                )
            ],
        )
    ]
    for tape in arena_tape(data.arena):
        line = LinePrimitive(
            type=LinePrimitiveLineType.LineStrip,
            thickness=tape.width_m,
            points=[Point3(x=x, y=y, z=0.001) for x, y in tape.points_m],
            color=_colour(TAPE_COLOUR),
        )
        entities.append(entity(tape.name, lines=[line]))
    for c in cylinders:
        cylinder = CylinderPrimitive(
            pose=_pose(c.centre[0], c.centre[1], c.height_m / 2, 0.0),
            size=Vector3(x=2 * c.radius_m, y=2 * c.radius_m, z=c.height_m),
            bottom_scale=1.0,
            top_scale=1.0,
            color=_colour(c.colour),
        )
        entities.append(entity(c.name, cylinders=[cylinder]))
    for b in boxes:
        cube = CubePrimitive(
            pose=_pose(b.centre[0], b.centre[1], b.height_m / 2, b.angle_rad),
            size=Vector3(x=b.size_m[0], y=b.size_m[1], z=b.height_m),
            color=_colour(b.colour),
        )
        entities.append(entity(b.name, cubes=[cube]))
    return entities


def export_mcap(
    data: TraceData, out_path: str | Path | FileOutput, *, ros2: bool = False
) -> ExportCounts:
    """Write ``data`` to ``out_path`` as MCAP (whole, or not at all); return what was written.

    ``ros2=True``: as a ROS 2 bag instead (CDR messages with ``ros2msg`` schemas, needs the
    ``ros2`` extra; see :func:`_write_ros2`).
    """
    target = FileOutput.of(out_path, what="the MCAP file", inputs=[data.path])
    with target.writing() as tmp:
        try:
            return _write_ros2(data, tmp) if ros2 else _write_mcap(data, tmp)
        except RuntimeError as exc:  # the SDK's writer reports a failed write (a full disk)
            if "I/O error" not in str(exc):
                raise
            raise target.failure(OSError(errno.EIO, str(exc))) from None


def _write_mcap(data: TraceData, out_path: Path) -> ExportCounts:
    import foxglove
    from foxglove.channels import (
        FrameTransformChannel,
        LogChannel,
        PoseInFrameChannel,
        SceneUpdateChannel,
    )
    from foxglove.messages import (
        ArrowPrimitive,
        Color,
        CylinderPrimitive,
        FrameTransform,
        LinePrimitive,
        LinePrimitiveLineType,
        Log,
        LogLevel,
        Point3,
        PoseInFrame,
        Quaternion,
        SceneEntity,
        SceneUpdate,
        Timestamp,
        Vector3,
    )

    def stamp(t: float) -> Timestamp:
        ns = _ns(t)
        return Timestamp(ns // 10**9, ns % 10**9)

    ctx = foxglove.Context()  # its own context: nothing else logging reaches this file
    # The temporary file beside the output exists (empty): the writer may replace it.
    writer = foxglove.open_mcap(out_path, allow_overwrite=True, context=ctx)
    try:
        arena_ch = SceneUpdateChannel("/arena", context=ctx)
        robot_ch = SceneUpdateChannel("/robot", context=ctx)
        pose_ch = PoseInFrameChannel("/robot/pose", context=ctx)
        tf_ch = FrameTransformChannel("/tf", context=ctx)
        log_ch = LogChannel("/log", context=ctx)
        json_ch = {
            topic: foxglove.Channel(
                f"/subsume/{topic}",
                schema=_json_schema(f"subsume.{topic}", what),
                message_encoding="json",
                context=ctx,
            )
            for topic, what in (
                ("control", "the winner, its priority and move, the motor powers, gating"),
                ("proposals", "every behaviour's standing proposal: a move, [l, r] or null"),
                ("sensors", "every sensor signal's latest value"),
                ("events", "an event of the run: its kind and fields"),
            )
        }
        t0 = _ns(data.t_start)
        arena = _arena_entities(data, t0)
        if arena:
            arena_ch.log(SceneUpdate(entities=arena), log_time=t0)

        priorities = {b.name: b.priority for b in data.behaviours}
        rays = sensor_rays(data.header)
        radius = data.body_radius_m or 0.1
        body_colour = data.colours
        events = list(data.events)
        next_event = 0
        takeovers = 0
        grey = Color(r=0.6, g=0.6, b=0.6, a=1.0)
        red = Color(r=0.9, g=0.1, b=0.1, a=1.0)
        gold = Color(r=1.0, g=0.84, b=0.0, a=1.0)

        def log_event(i_event: int) -> None:
            e = events[i_event]
            ns = _ns(e.t)
            level = (
                LogLevel.Error
                if e.kind in EVENT_ERRORS
                else LogLevel.Warning
                if e.kind in EVENT_WARNINGS
                else LogLevel.Info
            )
            text = f"{e.kind}: {e.describe()}" if e.data else e.kind
            log_ch.log(
                Log(timestamp=stamp(e.t), level=level, message=text, name="events"), log_time=ns
            )
            json_ch["events"].log({"t": e.t, "kind": e.kind, **e.data}, log_time=ns)

        for i in range(data.n):
            t = float(data.t[i])
            ns = _ns(t)
            while next_event < len(events) and events[next_event].index <= i:
                log_event(next_event)
                next_event += 1
            winner = data.winners[i]
            previous = data.winners[i - 1] if i else None
            if i == 0 or winner != previous:
                takeovers += i > 0
                proposal = data.proposals[winner][i] if winner is not None else None
                reason = takeover_reason(
                    previous if i else None,
                    winner,
                    proposal
                    if isinstance(proposal, str) or proposal is None
                    else str(list(proposal)),
                    priorities,
                )
                log_ch.log(
                    Log(timestamp=stamp(t), level=LogLevel.Info, message=reason, name="control"),
                    log_time=ns,
                )
            left, right = float(data.motor[i, 0]), float(data.motor[i, 1])
            json_ch["control"].log(
                {
                    "k": int(data.k[i]),
                    "winner": winner,
                    "priority": priorities.get(winner, 0) if winner is not None else 0,
                    "move": data.moves[i],
                    "motor": {"left": left, "right": right},
                    "gated": bool(data.gated[i]),
                },
                log_time=ns,
            )
            json_ch["proposals"].log(
                {name: _plain(data.proposals[name][i]) for name in data.names}, log_time=ns
            )
            json_ch["sensors"].log(data.records[i].get("sensors") or {}, log_time=ns)
            if data.pose is None or not math.isfinite(float(data.pose[i, 0])):
                continue
            x, y, heading = (float(v) for v in data.pose[i])
            pose_ch.log(
                PoseInFrame(timestamp=stamp(t), frame_id=_FRAME, pose=_pose(x, y, 0.0, heading)),
                log_time=ns,
            )
            tf_ch.log(
                FrameTransform(
                    timestamp=stamp(t),
                    parent_frame_id=_FRAME,
                    child_frame_id="robot",
                    translation=Vector3(x=x, y=y, z=0.0),
                    rotation=Quaternion(
                        x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2)
                    ),
                ),
                log_time=ns,
            )
            lines = []
            for ray in rays:
                values = data.sensors.get(ray.signal)
                if values is None:
                    continue
                if values.ndim == 2:
                    if ray.index >= values.shape[1]:
                        continue  # fewer readings than the view has elements
                    reading = float(values[i, ray.index])
                else:
                    reading = float(values[i])
                seg = ray_segment(ray, reading)
                if seg is None:
                    continue
                near = sees(ray, reading)
                lines.append(
                    LinePrimitive(
                        type=LinePrimitiveLineType.LineStrip,
                        pose=_pose(x, y, 0.0, heading),
                        thickness=0.01,
                        points=[Point3(x=p[0], y=p[1], z=p[2]) for p in seg],
                        color=red if near else gold if ray.kind == "level" else grey,
                    )
                )
            robot = SceneEntity(
                timestamp=stamp(t),
                frame_id=_FRAME,
                id="robot",
                cylinders=[
                    CylinderPrimitive(
                        pose=_pose(x, y, 0.05, heading),
                        size=Vector3(x=2 * radius, y=2 * radius, z=0.1),
                        bottom_scale=1.0,
                        top_scale=1.0,
                        color=_colour(body_colour[winner or "none"], 0.8),
                    )
                ],
                arrows=[
                    ArrowPrimitive(
                        pose=_pose(x, y, 0.11, heading),
                        shaft_length=radius,
                        shaft_diameter=0.02,
                        head_length=0.05,
                        head_diameter=0.05,
                        color=_colour("#000000"),
                    )
                ],
                lines=lines,
            )
            robot_ch.log(SceneUpdate(entities=[robot]), log_time=ns)
        while next_event < len(events):
            log_event(next_event)
            next_event += 1
    finally:
        writer.close()
    return ExportCounts(iterations=data.n, events=len(events), takeovers=takeovers)


def _write_ros2(data: TraceData, out_path: Path) -> ExportCounts:
    """The trace as a ROS 2 bag, in the robot's namespace (docs/ros2.md): ``cmd_vel``
    (``geometry_msgs/Twist``, every iteration), each sensor as its mapping says (every
    iteration), ``winner`` (``std_msgs/String``, JSON, when control changes hands), ``pose``
    (``geometry_msgs/PoseStamped`` in frame ``arena``, the true pose) and ``events``
    (``std_msgs/String``, JSON). Message times are the trace's."""
    import foxglove
    from geometry_msgs.msg import PoseStamped, Twist
    from std_msgs.msg import String

    from subsume.backends.ros2.bag import message_definition, serialize
    from subsume.backends.ros2.mapping import (
        quaternion_from_yaw,
        sensor_mappings,
        twist_from_powers,
    )
    from subsume.backends.ros2.sim import sensor_messages
    from subsume.backends.ros2.topics import SensorTopic
    from subsume.schema.robot import RobotConfig

    robot = RobotConfig.model_validate(data.header["config"])
    ns = "/" + robot.robot
    from foxglove.mcap import MCAPWriteOptions

    ctx = foxglove.Context()
    # The "ros2" profile: what ROS 2 bag readers (rosbag2, rosbags) look for.
    options = MCAPWriteOptions(profile="ros2")
    writer = foxglove.open_mcap(out_path, allow_overwrite=True, context=ctx, writer_options=options)
    channels: dict[str, Any] = {}

    def log(topic: str, type_name: str, msg: Any, ns_time: int) -> None:
        ch = channels.get(topic)
        if ch is None:
            schema = foxglove.Schema(
                name=type_name, encoding="ros2msg", data=message_definition(type_name).encode()
            )
            ch = channels[topic] = foxglove.Channel(
                topic, schema=schema, message_encoding="cdr", context=ctx
            )
        ch.log(serialize(msg), log_time=ns_time)

    sensors = []
    for name, cfg in robot.sensors.items():
        offered = sensor_mappings(cfg)
        if offered:
            sensors.append(SensorTopic(name, name, offered[0], cfg, cfg.elements()))
    base, top = robot.body.wheel_base_m, robot.body.max_speed_m_s
    priorities = {b.name: b.priority for b in data.behaviours}
    events = list(data.events)
    takeovers = 0
    try:
        for i in range(data.n):
            t = float(data.t[i])
            t_ns = _ns(t)
            left, right = float(data.motor[i, 0]), float(data.motor[i, 1])
            twist = Twist()
            twist.linear.x, twist.angular.z = twist_from_powers(
                left, right, wheel_base_m=base, max_speed_m_s=top
            )
            log(f"{ns}/cmd_vel", "geometry_msgs/msg/Twist", twist, t_ns)
            winner = data.winners[i]
            if i == 0 or winner != data.winners[i - 1]:
                takeovers += i > 0
                previous = data.winners[i - 1] if i else None
                text = {
                    "time_s": t,
                    "winner": winner,
                    "move": data.moves[i],
                    "reason": takeover_reason(previous, winner, data.moves[i], priorities),
                }
                log(f"{ns}/winner", "std_msgs/msg/String", String(data=json.dumps(text)), t_ns)
            readings = data.records[i].get("sensors") or {}
            for sensor in sensors:
                value = readings.get(sensor.name)
                if value is None:
                    continue
                value = tuple(value) if isinstance(value, list) else value
                for msg in sensor_messages(sensor, value, t):
                    log(f"{ns}/{sensor.name}", sensor.mapping.message, msg, t_ns)
            if data.pose is not None and math.isfinite(float(data.pose[i, 0])):
                x, y, heading = (float(v) for v in data.pose[i])
                pose = PoseStamped()
                pose.header.frame_id = _FRAME
                pose.header.stamp.sec, pose.header.stamp.nanosec = divmod(t_ns, 10**9)
                pose.pose.position.x, pose.pose.position.y = x, y
                quaternion_from_yaw(pose.pose.orientation, heading)
                log(f"{ns}/pose", "geometry_msgs/msg/PoseStamped", pose, t_ns)
        for e in events:
            line = json.dumps({"t": e.t, "kind": e.kind, **e.data}, default=str)
            log(f"{ns}/events", "std_msgs/msg/String", String(data=line), _ns(e.t))
    finally:
        writer.close()
    return ExportCounts(iterations=data.n, events=len(events), takeovers=takeovers)


def _plain(command: Any) -> Any:
    return list(command) if isinstance(command, tuple) else command
