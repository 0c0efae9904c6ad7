"""The manifest: it round-trips for every sensor kind, every mismatch is named in one line,
and text from a device is shown escaped."""

from __future__ import annotations

import dataclasses
import zlib
from typing import Any

import pytest
from conftest import REPO
from hypothesis import given, settings
from hypothesis import strategies as st

from subsume.backends.serial.framing import LengthError, cobs_decode
from subsume.backends.serial.manifest import (
    Manifest,
    ManifestAssembler,
    ManifestError,
    ReadingsLayout,
    SensorChannel,
    compare,
    manifest_for,
    shown,
)
from subsume.backends.serial.protocol import (
    CAP_CONFIG,
    CAP_MOTOR_TIMEOUT,
    MAX_FRAME,
    MAX_PACKET,
    MAX_READINGS,
    FrameDecoder,
    Sensors,
    encode_frame,
)
from subsume.core.files import load_robot
from subsume.schema.plugins import SENSOR_KINDS
from subsume.schema.robot import RobotConfig

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")


def robot_with(sensors: dict[str, dict[str, Any]]) -> RobotConfig:
    """robot4's body and motor with only ``sensors`` and a behaviour that needs none."""
    data = ROBOT4.model_dump(mode="json")
    data["sensors"] = sensors
    data["behaviours"] = [{"name": "walk", "type": "random_walk", "priority": 1}]
    return RobotConfig.model_validate(data)


@pytest.mark.parametrize("kind", sorted(SENSOR_KINDS.available()))
def test_the_manifest_of_every_sensor_kind_round_trips_and_its_readings_too(kind: str) -> None:
    robot = robot_with({"probe": {"kind": kind, "rate_hz": 25}})
    cfg = robot.sensors["probe"]
    manifest = manifest_for(robot)
    [channel] = manifest.sensors
    wire = cfg.wire()
    assert (channel.name, channel.kind, channel.encoding, channel.count, channel.unit) == (
        "probe",
        kind,
        wire.encoding,
        wire.count,
        wire.unit,
    )
    assert channel.scale == pytest.approx(wire.scale, rel=1e-6) and channel.rate_hz == 25.0
    # Bytes, parts, frames and back: the same manifest, and it agrees with its robot file.
    frames = b"".join(encode_frame(p, seq) for seq, p in enumerate(manifest.parts()))
    assembler = ManifestAssembler()
    got = [assembler.add(f.message) for f in FrameDecoder().feed(frames)]  # type: ignore[arg-type]
    assert got[-1] == manifest and got[-1].hash == manifest.hash
    assert compare(manifest_for(robot), got[-1]) == []
    # A reading at the encoding's extremes survives the SENSORS frame and converts.
    layout = ReadingsLayout(got[-1].sensors)
    lo, hi = {"u8": (0, 255), "u16": (0, 65535), "i16": (-32768, 32767), "bits": (0, 1)}.get(
        wire.encoding, (-(2**31), 2**31 - 1) if wire.encoding == "i32" else (0, 2**32 - 1)
    )
    raw = tuple(lo if i % 2 else hi for i in range(wire.count))
    [frame] = FrameDecoder().feed(encode_frame(Sensors(7, 2, layout.pack([raw])), seq=1))
    assert isinstance(frame.message, Sensors)
    assert layout.unpack(frame.message.readings) == [raw]
    cfg.converter(robot.body)(raw)  # the kind takes what the wire carries


def test_robot4_s_manifest_spans_two_frames_within_the_frame_limits() -> None:
    manifest = manifest_for(ROBOT4)
    parts = manifest.parts()
    assert len(parts) == 2
    for seq, part in enumerate(parts):
        wire = encode_frame(part, seq)
        assert len(wire) - 1 <= MAX_FRAME and len(cobs_decode(wire[:-1])) <= MAX_PACKET
    assert manifest.readings_size == 4 * 2 + 2 * 2 + 4


def test_a_manifest_that_does_not_fit_a_sensors_frame_is_refused() -> None:
    lights = {f"l{i}": {"kind": "light", "count": 8, "angles_deg": [0] * 8} for i in range(8)}
    with pytest.raises(ValueError, match=f"protocol v2 carries {MAX_READINGS}"):
        manifest_for(robot_with(lights))


def test_a_damaged_manifest_is_refused_by_its_hash_and_a_short_one_by_its_length() -> None:
    data = bytearray(manifest_for(ROBOT4).encode())
    data[10] ^= 0x40
    with pytest.raises(ManifestError, match="hash"):
        Manifest.decode(bytes(data))
    with pytest.raises(ManifestError):
        Manifest.decode(b"\x02")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_any_bytes_with_a_good_hash_decode_to_a_manifest_or_a_manifest_error(body: bytes) -> None:
    data = body + zlib.crc32(body).to_bytes(4, "little")
    try:
        manifest = Manifest.decode(data)
    except ManifestError:
        return
    assert Manifest.decode(manifest.encode()) == manifest


def test_a_manifest_with_a_name_too_long_for_the_host_is_a_manifest_error() -> None:
    good = manifest_for(ROBOT4).encode()[:-4]
    # Lengthen the firmware id (offset 3) past 32 characters.
    body = good[:3] + bytes((40,)) + b"x" * 40 + good[4 + good[3] :]
    with pytest.raises(ManifestError, match="longer than 32"):
        Manifest.decode(body + zlib.crc32(body).to_bytes(4, "little"))


def test_parts_out_of_order_are_dropped_and_part_zero_starts_afresh() -> None:
    first, second = manifest_for(ROBOT4).parts()
    assembler = ManifestAssembler()
    assert assembler.add(second) is None  # no part 0 yet
    assert assembler.add(first) is None
    assert assembler.add(first) is None  # a repeated HELLO restarts the manifest
    assert assembler.add(second) == manifest_for(ROBOT4)


def test_readings_pack_bits_lsb_first_saturate_adc_counts_and_wrap_counters() -> None:
    layout = ReadingsLayout(
        [
            SensorChannel("bump", "bump", "bits", 10, "switch", 1.0, 50.0),
            SensorChannel("adc", "light", "u16", 2, "adc", 1.0, 20.0),
            SensorChannel("ticks", "wheel_encoder", "i32", 1, "ticks", 1.0, 10.0),
        ]
    )
    data = layout.pack([(1, 0, 0, 0, 0, 0, 0, 0, 0, 1), (-5, 70000), (2**31,)])
    assert data[:2] == bytes((0b0000_0001, 0b0000_0010))
    assert layout.unpack(data) == [(1, 0, 0, 0, 0, 0, 0, 0, 0, 1), (0, 65535), (-(2**31),)]
    assert layout.size == 2 + 4 + 4
    with pytest.raises(LengthError, match="manifest says 10"):
        layout.unpack(data[:-1])


# Every mismatch class, and its one line. ----------------------------------------------------


def _with(manifest: Manifest, **changes: Any) -> Manifest:
    fields = {f.name: getattr(manifest, f.name) for f in dataclasses.fields(manifest) if f.init}
    return Manifest(**{**fields, **changes})


def _sensor(manifest: Manifest, name: str, **changes: Any) -> Manifest:
    sensors = tuple(
        dataclasses.replace(ch, **changes) if ch.name == name else ch for ch in manifest.sensors
    )
    return _with(manifest, sensors=sensors)


WALL = manifest_for(load_robot(REPO / "robots" / "wallfollower.yaml"))
MISMATCHES = {
    "count": (
        _sensor(WALL, "range", count=2),
        "sensor 'range': file has 3 rangefinders, device reports 2",
    ),
    "kind": (
        _sensor(WALL, "bump", kind="line"),
        "sensor 'bump': file has kind bump, device reports line",
    ),
    "encoding": (
        _sensor(WALL, "range", encoding="u8"),
        "sensor 'range': file reads u16, device sends u8",
    ),
    "unit": (
        _sensor(WALL, "range", unit="mv"),
        "sensor 'range': file counts adc, device sends mv",
    ),
    "scale": (
        _sensor(WALL, "range", scale=0.01),
        "sensor 'range': file scales raw by 0.00488759, device by 0.01",
    ),
    "rate": (
        _sensor(WALL, "bump", rate_hz=10.0),
        "sensor 'bump': file reads it at 50 Hz, device samples it at 10 Hz",
    ),
    "missing": (
        _with(WALL, sensors=WALL.sensors[:1]),
        "sensor 'bump': file has 2 bumps, device reports none",
    ),
    "extra": (
        _with(WALL, sensors=(*WALL.sensors, SensorChannel("cliff", "line", "u16", 2, "adc", 1, 9))),
        "sensor 'cliff': device reports 2 lines, the file has none",
    ),
    "order": (
        _with(WALL, sensors=WALL.sensors[::-1]),
        "sensors: device sends them in the order bump, range; the file lists range, bump",
    ),
    "motor_channels": (
        _with(WALL, motor_channels=4),
        "motor: file drives 2 channels, device reports 4",
    ),
    "motor_range": (
        _with(WALL, motor_min=-255, motor_max=255),
        "motor: host sends -1000..1000, device takes -255..255",
    ),
    "no_motor_timeout": (
        _with(WALL, capabilities=CAP_CONFIG),
        "capabilities: device has no motor timeout; the host drives only with one",
    ),
    "no_config": (
        _with(WALL, capabilities=CAP_MOTOR_TIMEOUT),
        "capabilities: device does not take CONFIG; the host must set its period",
    ),
    "protocol": (_with(WALL, protocol_version=3), "protocol: host speaks v2, device reports v3"),
}


@pytest.mark.parametrize("mismatch", sorted(MISMATCHES))
def test_every_mismatch_is_one_line_naming_it(mismatch: str) -> None:
    device, line = MISMATCHES[mismatch]
    # Through the wire and back, as the host sees it.
    assert compare(WALL, Manifest.decode(device.encode())) == [line]


def test_several_differences_give_one_line_each_and_a_faster_device_is_fine() -> None:
    device = _sensor(_with(WALL, motor_channels=1), "range", count=4)
    assert len(compare(WALL, device)) == 2
    assert compare(WALL, _sensor(WALL, "bump", rate_hz=200.0)) == []
    assert compare(WALL, _with(WALL, firmware_id="other", fw_version=(9, 9))) == []


# Text from a device, in messages. ---------------------------------------------------------


def test_device_text_is_shown_on_one_line_with_its_controls_and_quotes_escaped() -> None:
    assert shown("range") == "range"
    assert shown("a\nb\rc\x1b[2J") == "a\\nb\\x0dc\\x1b[2J"
    assert shown("it's \\ \ufffd") == "it\\'s \\\\ \\ufffd"


def test_a_device_name_with_a_newline_cannot_forge_a_line_of_the_mismatch() -> None:
    forged = "bump\n  sensor 'range': agrees"
    device = _with(
        WALL, sensors=(WALL.sensors[0], dataclasses.replace(WALL.sensors[1], name=forged))
    )
    lines = compare(WALL, Manifest.decode(device.encode()))
    assert lines == [
        "sensor 'bump': file has 2 bumps, device reports none",
        "sensor 'bump\\n  sensor \\'range\\': agrees': device reports 2 bumps, the file has none",
    ]
    assert all("\n" not in line for line in lines)


def test_device_text_in_the_description_and_in_manifest_errors_is_escaped() -> None:
    device = _with(WALL, firmware_id="wall\x1b]2;owned\x07")
    assert device.describe()[0].startswith("protocol v2, firmware 'wall\\x1b]2;owned\\x07' 2.0")
    good = manifest_for(ROBOT4).encode()[:-4]
    name = b"evil\nline" * 4  # 40 bytes: longer than the host takes
    body = good[:3] + bytes((len(name),)) + name + good[4 + good[3] :]
    with pytest.raises(ManifestError) as caught:
        Manifest.decode(body + zlib.crc32(body).to_bytes(4, "little"))
    assert "\n" not in str(caught.value) and "evil\\nline" in str(caught.value)
