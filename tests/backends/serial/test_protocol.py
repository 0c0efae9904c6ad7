"""Wire protocol v2 and its framing: COBS, CRC, messages and the streaming decoder."""

from __future__ import annotations

import binascii
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from subsume.backends.serial.framing import (
    CobsError,
    CrcError,
    LengthError,
    UnknownTypeError,
    cobs_decode,
    cobs_encode,
    crc16,
    split_packet,
)
from subsume.backends.serial.protocol import (
    FLAG_CONFIGURED,
    FLAG_MOTOR_ACTIVE,
    FLAG_MOTOR_TIMEOUT,
    MANIFEST_CHUNK,
    MAX_FRAME,
    MAX_PACKET,
    MAX_READINGS,
    TYPE_CONFIG,
    TYPE_MOTOR,
    Ack,
    Config,
    Frame,
    FrameDecoder,
    HelloRequest,
    ManifestPart,
    Message,
    Motor,
    Sensors,
    decode_frame,
    encode_frame,
)

DETERMINISTIC = settings(derandomize=True, database=None, deadline=None, max_examples=300)

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
i16 = st.integers(-0x8000, 0x7FFF)
manifest_parts = st.integers(0, 0xFE).flatmap(
    lambda index: st.builds(
        ManifestPart,
        st.just(index),
        st.integers(index + 1, 0xFF),
        st.binary(min_size=1, max_size=MANIFEST_CHUNK),
    )
)
messages: st.SearchStrategy[Message] = st.one_of(
    st.just(HelloRequest()),
    manifest_parts,
    st.builds(Config, u16, u16),
    st.builds(Motor, i16, i16),
    st.builds(Sensors, st.integers(0, 0xFFFFFFFF), u8, st.binary(max_size=MAX_READINGS)),
    st.builds(Ack, u8),
)
seqs = st.integers(0, 0xFF)

EXAMPLES: list[Message] = [
    HelloRequest(),
    ManifestPart(index=1, total=2, chunk=b"\x02\x00wall"),
    Config(report_period_ms=20, motor_timeout_ms=250),
    Motor(left=1000, right=-1000),
    Sensors(0xFFFFFFFF, 0xFF, bytes((0, 1, 2, 3, 0xFF, 0xFE, 0xFD))),
    Ack(TYPE_CONFIG),
]

# The worked examples printed in docs/serial-protocol.md.
DOC_MOTOR_FRAME = bytes.fromhex("09 03 07 f4 01 06 ff fe 71 00")
DOC_SENSORS_FRAME = bytes.fromhex("05 07 2a d2 04 01 04 06 2c 01 07 02 ff 03 01 0b fc 00")
DOC_HELLO_REQUEST_FRAME = bytes.fromhex("02 01 03 3e 2e 00")


def sensor_frame(seq: int) -> bytes:
    return encode_frame(Sensors(seq, FLAG_CONFIGURED, bytes((1, 2, 3, 4, 5, 6))), seq)


def packet_of(message: Message, seq: int) -> bytes:
    """The packet ``type | seq | body | crc`` of a message, before COBS."""
    return cobs_decode(encode_frame(message, seq)[:-1])


def cobs_runs(stream: bytes) -> int:
    """How many non-empty runs of bytes lie between delimiters in a delimiter-ended stream."""
    return sum(1 for run in stream.split(b"\x00")[:-1] if run)


# ---- CRC -------------------------------------------------------------------------------------


def test_crc_matches_the_ccitt_false_check_value() -> None:
    assert crc16(b"123456789") == 0x29B1
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1


def test_crc_is_appended_little_endian_over_type_seq_and_body() -> None:
    packet = packet_of(Ack(TYPE_CONFIG), seq=9)
    assert packet[:3] == bytes((0x05, 9, TYPE_CONFIG))
    assert int.from_bytes(packet[3:], "little") == crc16(packet[:3])


# ---- COBS ------------------------------------------------------------------------------------


def test_cobs_encodes_empty_data_as_one_code_byte() -> None:
    assert cobs_encode(b"") == b"\x01"
    assert cobs_decode(b"\x01") == b""


def test_cobs_encodes_all_zeros_as_a_run_of_ones() -> None:
    assert cobs_encode(b"\x00") == b"\x01\x01"
    assert cobs_encode(bytes(5)) == b"\x01" * 6
    assert cobs_decode(b"\x01" * 6) == bytes(5)


def test_cobs_fits_254_non_zero_bytes_in_one_block() -> None:
    data = bytes(range(1, 255))
    assert cobs_encode(data) == b"\xff" + data
    assert cobs_decode(b"\xff" + data) == data


def test_cobs_starts_a_second_block_after_254_non_zero_bytes() -> None:
    data = bytes(range(1, 256))
    assert cobs_encode(data) == b"\xff" + data[:254] + b"\x02\xff"
    assert cobs_decode(cobs_encode(data)) == data


def test_cobs_marks_a_zero_after_a_full_block_with_an_empty_block() -> None:
    data = bytes(range(1, 255)) + b"\x00"
    assert cobs_encode(data) == b"\xff" + data[:254] + b"\x01\x01"
    assert cobs_decode(cobs_encode(data)) == data


def test_cobs_decoder_accepts_a_trailing_empty_block_after_a_full_one() -> None:
    data = bytes(range(1, 255))
    assert cobs_decode(b"\xff" + data + b"\x01") == data


def test_cobs_decoder_rejects_a_block_that_runs_past_the_end() -> None:
    with pytest.raises(CobsError):
        cobs_decode(b"\x05\x11\x22")


def test_cobs_decoder_rejects_empty_input_and_embedded_zeros() -> None:
    with pytest.raises(CobsError):
        cobs_decode(b"")
    with pytest.raises(CobsError):
        cobs_decode(b"\x03\x11\x00")


@DETERMINISTIC
@given(st.binary(max_size=1200))
def test_cobs_round_trips_any_bytes_without_emitting_a_zero(data: bytes) -> None:
    encoded = cobs_encode(data)
    assert 0 not in encoded
    assert len(encoded) <= len(data) + len(data) // 254 + 1
    assert cobs_decode(encoded) == data


# ---- messages --------------------------------------------------------------------------------


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: type(m).__name__)
def test_every_message_type_round_trips_through_a_frame(message: Message) -> None:
    assert decode_frame(encode_frame(message, seq=200)) == Frame(200, message)


@DETERMINISTIC
@given(messages, seqs)
def test_any_message_round_trips_through_a_frame(message: Message, seq: int) -> None:
    frame = encode_frame(message, seq)
    assert frame.endswith(b"\x00")
    assert 0 not in frame[:-1]
    assert decode_frame(frame) == Frame(seq, message)


@DETERMINISTIC
@given(messages)
def test_every_message_fits_the_packet_and_frame_bounds(message: Message) -> None:
    assert len(packet_of(message, 0)) <= MAX_PACKET
    assert len(encode_frame(message, 0)) - 1 <= MAX_FRAME


def test_sequence_number_is_taken_mod_256() -> None:
    assert decode_frame(encode_frame(Ack(1), seq=256 + 7)).seq == 7
    assert decode_frame(encode_frame(Ack(1), seq=-1)).seq == 255


def test_packets_split_into_type_seq_and_body_after_their_crc_is_checked() -> None:
    assert split_packet(packet_of(Motor(500, -250), seq=7)) == (TYPE_MOTOR, 7, b"\xf4\x01\x06\xff")
    with pytest.raises(CrcError):
        split_packet(packet_of(Ack(2), 0)[:-1] + b"\x00")


def test_a_hello_with_a_body_is_not_a_message_of_the_protocol() -> None:
    # An old board's identity frame (type 0x01, six bytes) and its fixed SENSORS (0x04) are
    # counted and dropped: the host then times out waiting for a manifest.
    decoder = FrameDecoder()
    assert decoder.feed(raw_frame(bytes((0x01, 0, 1, 0, 3, 0, 4, 2)))) == []
    assert decoder.feed(raw_frame(bytes((0x04, 1)) + bytes(21))) == []
    assert (decoder.length_errors, decoder.unknown_types) == (1, 1)


def test_config_defaults_to_50_hz_reports_and_a_250_ms_motor_timeout() -> None:
    assert Config() == Config(report_period_ms=20, motor_timeout_ms=250)


def test_motor_scales_powers_so_1000_is_full_power() -> None:
    assert Motor.from_powers(0.5, -0.25) == Motor(500, -250)
    assert Motor(500, -250).powers() == (0.5, -0.25)


def test_motor_clamps_powers_outside_plus_minus_one() -> None:
    assert Motor.from_powers(1.5, -7.0) == Motor(1000, -1000)
    assert Motor(5000, -32768).powers() == (1.0, -1.0)


def test_motor_reads_a_nan_power_as_stop() -> None:
    assert Motor.from_powers(float("nan"), 1.0) == Motor(0, 1000)
    assert Motor.stop() == Motor(0, 0)


def test_sensors_flags_read_as_named_properties() -> None:
    reading = Sensors(0, FLAG_MOTOR_TIMEOUT | FLAG_CONFIGURED, b"")
    assert reading.motors_stopped_by_timeout
    assert reading.configured
    assert not reading.motor_active
    assert Sensors(0, FLAG_MOTOR_ACTIVE, b"").motor_active


def test_messages_reject_values_that_do_not_fit_their_fields() -> None:
    with pytest.raises(ValueError):
        Motor(40000, 0)
    with pytest.raises(ValueError):
        Config(report_period_ms=-1)
    with pytest.raises(ValueError):
        Sensors(0, 0, bytes(MAX_READINGS + 1))
    with pytest.raises(ValueError):
        ManifestPart(index=2, total=2, chunk=b"x")


def test_worked_examples_in_the_protocol_doc_are_true() -> None:
    assert encode_frame(Motor.from_powers(0.5, -0.25), seq=7) == DOC_MOTOR_FRAME
    # The wall follower: ranges 300, 512, 1023 (u16 each), left bump switch pressed (bits).
    sensors = Sensors(1234, 0b110, bytes.fromhex("2c 01 00 02 ff 03 01"))
    assert encode_frame(sensors, seq=42) == DOC_SENSORS_FRAME
    assert encode_frame(HelloRequest(), seq=0) == DOC_HELLO_REQUEST_FRAME


# ---- packet errors ---------------------------------------------------------------------------


def raw_frame(packet_without_crc: bytes, crc_xor: int = 0) -> bytes:
    crc = crc16(packet_without_crc) ^ crc_xor
    return cobs_encode(packet_without_crc + crc.to_bytes(2, "little")) + b"\x00"


def test_decode_frame_names_each_kind_of_problem() -> None:
    with pytest.raises(CrcError):
        decode_frame(raw_frame(packet_of(Motor(1, 2), 0)[:-2], crc_xor=0x0100))
    with pytest.raises(LengthError):
        decode_frame(raw_frame(bytes((TYPE_MOTOR, 0, 1, 2, 3))))
    with pytest.raises(UnknownTypeError):
        decode_frame(raw_frame(bytes((0x7E, 0))))
    with pytest.raises(CobsError):
        decode_frame(b"\x09\x03\x00")


# ---- the streaming decoder -------------------------------------------------------------------


def test_decoder_delivers_frames_with_their_sequence_numbers() -> None:
    decoder = FrameDecoder()
    frames = decoder.feed(sensor_frame(1) + sensor_frame(2))
    assert [f.seq for f in frames] == [1, 2]
    assert decoder.frames_ok == 2
    assert decoder.errors == 0


def test_decoder_counts_a_crc_error_and_drops_the_frame() -> None:
    decoder = FrameDecoder()
    assert decoder.feed(raw_frame(packet_of(Ack(2), 1)[:-2], crc_xor=1)) == []
    assert decoder.crc_errors == 1


def test_decoder_counts_malformed_cobs() -> None:
    decoder = FrameDecoder()
    assert decoder.feed(b"\x09\x03\x07\x00") == []
    assert decoder.cobs_errors == 1


def test_decoder_counts_a_body_of_the_wrong_length_for_its_type() -> None:
    decoder = FrameDecoder()
    assert decoder.feed(raw_frame(bytes((TYPE_MOTOR, 0, 1, 2, 3)))) == []
    assert decoder.feed(raw_frame(b"\x01")) == []  # shorter than type, seq and CRC
    assert decoder.length_errors == 2


def test_decoder_counts_an_unknown_type() -> None:
    decoder = FrameDecoder()
    assert decoder.feed(raw_frame(bytes((0x42, 0, 9)))) == []
    assert decoder.unknown_types == 1


def test_decoder_skips_an_oversize_run_with_bounded_memory() -> None:
    decoder = FrameDecoder()
    for _ in range(100):
        assert decoder.feed(b"\x01" * 10_000) == []
        assert decoder.buffered <= MAX_FRAME
    assert decoder.feed(b"\x00" + sensor_frame(3)) == [decode_frame(sensor_frame(3))]
    assert decoder.oversize == 1
    assert decoder.errors == 1


def test_decoder_treats_repeated_delimiters_as_padding() -> None:
    decoder = FrameDecoder()
    assert len(decoder.feed(b"\x00\x00" + sensor_frame(1) + b"\x00\x00")) == 1
    assert decoder.errors == 0


def test_decoder_counts_missed_sequence_numbers_across_the_wrap() -> None:
    decoder = FrameDecoder()
    decoder.feed(sensor_frame(250))  # the first frame only sets the baseline
    decoder.feed(sensor_frame(251) + sensor_frame(254) + sensor_frame(1))
    assert decoder.seq_gaps == 2 + 2


def test_reset_forgets_the_partial_frame_and_the_sequence_baseline() -> None:
    decoder = FrameDecoder()
    decoder.feed(sensor_frame(10) + sensor_frame(11)[:5])
    decoder.reset()
    assert decoder.buffered == 0
    assert [f.seq for f in decoder.feed(sensor_frame(0))] == [0]
    assert decoder.seq_gaps == 0
    assert decoder.errors == 0


def test_resyncs_count_each_loss_of_sync_once() -> None:
    decoder = FrameDecoder()
    decoder.feed(b"junk\x00more junk\x00" + sensor_frame(1) + b"\x05\x00" + sensor_frame(2))
    assert decoder.resyncs == 2
    assert decoder.frames_ok == 2


def test_counters_are_reported_by_name() -> None:
    decoder = FrameDecoder()
    decoder.feed(b"\x01\x00")  # COBS for an empty packet
    assert set(decoder.counters()) == set(FrameDecoder.COUNTERS)
    assert decoder.counters()["length_errors"] == 1


def test_decoder_accounts_for_every_run_in_megabytes_of_noise() -> None:
    noise = random.Random(5).randbytes(2_000_000) + b"\x00"
    decoder = FrameDecoder()
    for start in range(0, len(noise), 4096):
        decoder.feed(noise[start : start + 4096])
    assert decoder.frames_ok + decoder.errors == cobs_runs(noise)
    assert decoder.buffered == 0


@DETERMINISTIC
@given(st.binary(max_size=600), st.integers(1, 64))
def test_decoder_never_raises_and_counts_every_bad_run(data: bytes, chunk: int) -> None:
    stream = data + b"\x00"
    decoder = FrameDecoder()
    for start in range(0, len(stream), chunk):
        decoder.feed(stream[start : start + chunk])
    assert decoder.frames_ok + decoder.errors == cobs_runs(stream)
    assert decoder.buffered == 0


@DETERMINISTIC
@given(st.binary(max_size=300), messages, seqs)
def test_garbage_then_a_delimiter_then_a_valid_frame_always_yields_that_frame(
    garbage: bytes, message: Message, seq: int
) -> None:
    decoder = FrameDecoder()
    frames = decoder.feed(garbage) + decoder.feed(b"\x00" + encode_frame(message, seq))
    assert frames[-1] == Frame(seq, message)


@DETERMINISTIC
@given(st.lists(st.tuples(messages, seqs), max_size=12), st.data())
def test_frames_split_at_arbitrary_chunk_boundaries_decode_identically(
    items: list[tuple[Message, int]], data: st.DataObject
) -> None:
    stream = b"".join(encode_frame(m, s) for m, s in items)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=20)))
    decoder = FrameDecoder()
    frames: list[Frame] = []
    for start, end in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        frames += decoder.feed(stream[start:end])
    assert frames == [Frame(s & 0xFF, m) for m, s in items]
    assert decoder.errors == 0


@DETERMINISTIC
@given(messages, seqs, st.data())
def test_flipping_any_single_bit_in_a_frame_is_counted_not_delivered(
    message: Message, seq: int, data: st.DataObject
) -> None:
    frame = bytearray(encode_frame(message, seq))
    bit = data.draw(st.integers(0, (len(frame) - 1) * 8 - 1))  # any bit before the delimiter
    frame[bit // 8] ^= 1 << (bit % 8)
    decoder = FrameDecoder()
    assert decoder.feed(bytes(frame)) == []
    assert decoder.errors >= 1


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: type(m).__name__)
def test_every_single_bit_flip_of_an_example_frame_is_detected(message: Message) -> None:
    frame = encode_frame(message, seq=0x5A)
    for bit in range((len(frame) - 1) * 8):
        damaged = bytearray(frame)
        damaged[bit // 8] ^= 1 << (bit % 8)
        decoder = FrameDecoder()
        assert decoder.feed(bytes(damaged)) == [], f"bit {bit} slipped through"
        assert decoder.errors >= 1


# The decoder over long, noisy streams. -----------------------------------------------------


def test_the_largest_sensors_frame_fits_and_a_longer_packet_is_refused() -> None:
    with pytest.raises(ValueError, match="readings length"):
        Sensors(0, 0, bytes(MAX_READINGS + 1))
    wire = encode_frame(Sensors(0, 0, bytes(MAX_READINGS)), 0)
    assert len(cobs_decode(wire[:-1])) == MAX_PACKET and len(wire) - 1 <= MAX_FRAME
    with pytest.raises(LengthError, match=r"outside 4\.\.128"):
        split_packet(bytes(MAX_PACKET + 1))


def _good_frames(rng: random.Random, n: int) -> list[tuple[int, object]]:
    msgs: list[object] = []
    for _ in range(n):
        pick = rng.randrange(4)
        if pick == 0:
            msgs.append(Sensors(rng.randrange(2**32), rng.randrange(256), rng.randbytes(16)))
        elif pick == 1:
            msgs.append(Motor(rng.randrange(-1000, 1001), rng.randrange(-1000, 1001)))
        elif pick == 2:
            msgs.append(ManifestPart(0, 2, rng.randbytes(rng.randrange(1, 97))))
        else:
            msgs.append(Ack(2))
    return list(enumerate(msgs))


@settings(max_examples=300, deadline=None)
@given(
    noise=st.lists(st.binary(max_size=300), max_size=8),
    seed=st.integers(0, 2**32 - 1),
    cuts=st.lists(st.integers(1, 64), max_size=20),
)
def test_the_decoder_never_raises_and_finds_every_frame_after_the_noise(
    noise: list[bytes], seed: int, cuts: list[int]
) -> None:
    rng = random.Random(seed)
    good = _good_frames(rng, 6)
    # Noise, then a delimiter (the receiver resynchronises at the next 0x00), then good frames.
    stream = b"".join(noise) + b"\x00" + b"".join(encode_frame(m, s) for s, m in good)  # type: ignore[arg-type]
    decoder = FrameDecoder()
    frames: list[Frame] = []
    pos = 0
    for cut in cuts:
        frames += decoder.feed(stream[pos : pos + cut])
        pos += cut
    frames += decoder.feed(stream[pos:])
    # Noise may happen to hold valid frames; the good ones are the last six, whole and in order.
    assert [(f.seq, f.message) for f in frames[-len(good) :]] == good
    assert decoder.buffered == 0
    assert decoder.frames_ok == len(frames)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=2000))
def test_the_decoder_takes_any_bytes_with_bounded_memory(data: bytes) -> None:
    decoder = FrameDecoder()
    decoder.feed(data)
    assert decoder.buffered <= MAX_FRAME
