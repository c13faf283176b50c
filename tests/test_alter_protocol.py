"""labkit.alter.protocol: frames survive any cut of the stream, garbage and corruption are skipped."""

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit.alter import protocol as p


def reference_crc16(data: bytes) -> int:
    """CRC-16/ARC bit by bit, straight from its definition (poly 0x8005 reflected, init 0)."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


MESSAGES = [
    p.Start(0.028), p.Stop(), p.Correction([0.001, -0.002, 0.0, 1e-4, 0.0, -1e-4]),
    p.Ack(255, [0.5, 0.1, -0.2, 0.0, 0.01, 3.1], [0.01, 0.0, -0.02, 0.0, 0.0, 0.1]), p.Nak(3, 2), p.Status(1, 0xBEEF, [0.1, 0.2, 0.3, -0.1, 0.0, 1.5]), p.Fault(9, "speed limit: 0.8 m/s"),
]

messages = st.one_of(
    st.builds(p.Start, st.floats(1e-6, 1.0)),
    st.just(p.Stop()),
    st.builds(p.Correction, st.lists(st.floats(-1, 1), min_size=6, max_size=6)),
    st.builds(p.Ack, st.integers(0, 255), st.lists(st.floats(-10, 10), min_size=6, max_size=6),
              st.lists(st.floats(-10, 10), min_size=6, max_size=6)),
    st.builds(p.Nak, st.integers(0, 255), st.integers(0, 255)),
    st.builds(p.Status, st.integers(0, 255), st.integers(0, 0xFFFF),
              st.lists(st.floats(-10, 10), min_size=6, max_size=6)),
    st.builds(p.Fault, st.integers(0, 255), st.text(max_size=40)),
)


def test_the_crc_is_ddcmp_s_crc16_with_its_check_value():
    assert p.crc16(b"123456789") == 0xBB3D  # the published check value of CRC-16/ARC
    rng = np.random.default_rng(0)
    for n in (0, 1, 7, 64, 300):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert p.crc16(data) == reference_crc16(data)


def test_the_frame_layout_is_the_documented_one():
    raw = p.pack(p.Nak(3, 2), 41)
    soh, kind, seq, length = struct.unpack_from("<BBBH", raw)
    assert (soh, kind, seq, length) == (0x81, p.MessageType.NAK, 41, 2)
    assert struct.unpack_from("<H", raw, 5)[0] == reference_crc16(raw[1:5])
    assert raw[7:9] == bytes([3, 2]) and struct.unpack_from("<H", raw, 9)[0] == reference_crc16(raw[7:9])
    assert len(raw) == 11


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: type(m).__name__)
def test_every_message_comes_back_as_it_was_sent(message):
    (frame,) = p.Parser().feed(p.pack(message, 200))
    assert frame.seq == 200 and p.unpack(frame) == message


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.lists(st.tuples(messages, st.integers(0, 255)), min_size=1, max_size=6), st.data())
def test_frames_cut_anywhere_and_wrapped_in_garbage_are_all_found_in_order(sent, data):
    stream = b""
    for message, seq in sent:
        # garbage between frames, a stray SOH included
        stream += data.draw(st.binary(max_size=12)) + p.pack(message, seq)
    stream += data.draw(st.binary(max_size=12))
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8)))
    parser, got = p.Parser(), []
    for a, b in zip([0] + cuts, cuts + [len(stream)]):
        got += parser.feed(stream[a:b])
    # garbage could in principle hold a frame of its own with both CRCs right (about one
    # chance in 2**32); the sent ones are all there, in order, whatever else is found
    found = iter((p.unpack(f), f.seq) for f in got)
    assert all(any(x == (m, s) for x in found) for m, s in sent)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(messages, st.integers(0, 255), st.data())
def test_a_corrupted_frame_is_never_returned_and_the_next_one_is(message, seq, data):
    sent = p.pack(message, seq)
    raw = bytearray(sent)
    i = data.draw(st.integers(0, len(raw) - 1))
    raw[i] ^= data.draw(st.integers(1, 255))  # any error within one byte: CRC-16 sees them all
    follower = p.Frame(p.MessageType.STOP, (seq + 1) % 256)
    parser = p.Parser()
    got = parser.feed(bytes(raw) + p.encode(follower))
    assert got[-1] == follower
    assert all(p.encode(f) != sent for f in got)
    assert parser.bad_frames >= 1 or i == 0  # a hit SOH is garbage, not a bad frame


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.binary(max_size=400))
def test_any_bytes_give_frames_or_nothing_never_an_error(data):
    parser = p.Parser()
    for frame in parser.feed(data):
        try:
            p.unpack(frame)
        except p.ProtocolError:
            pass
    assert parser.discarded <= len(data)


def test_a_frame_truncated_by_a_restart_costs_only_itself():
    first = p.pack(p.Correction([0.001] * 6), 1)
    status = [p.pack(p.Status(0), k) for k in range(6)]
    # without a reset the cut frame holds the next ones back until its promised length
    # has arrived; then its CRC fails and every frame after it is found
    parser = p.Parser()
    assert parser.feed(first[:20]) == [] and parser.pending == 20
    got = parser.feed(b"".join(status))
    assert [f.seq for f in got] == list(range(6)) and parser.bad_frames == 1
    # after a timeout the owner resets it, and the next frame is found at once
    parser = p.Parser()
    parser.feed(first[:20])
    parser.reset()
    assert parser.pending == 0 and [f.seq for f in parser.feed(status[0])] == [0]


@pytest.mark.parametrize("frame, match", [
    (p.Frame(p.MessageType.CORRECTION, 1, b"\x00" * 47), "carries 48 bytes, this one 47"),
    (p.Frame(p.MessageType.ACK, 1, b"\x00" + struct.pack("<12d", 0, 0, math.nan, *[0] * 9)), "non-finite"),
    (p.Frame(p.MessageType.ACK, 1, b"\x00" + struct.pack("<6d", 0, 0, 0, 0, 0, 0)), "carries 97 bytes"),
    (p.Frame(p.MessageType.START, 1, struct.pack("<d", -0.028)), "period of -0.028 s"),
    (p.Frame(p.MessageType.FAULT, 1, b"\x01\xff\xfe"), "not UTF-8"),
    (p.Frame(p.MessageType.FAULT, 1, b""), "at least its code"),
    (p.Frame(p.MessageType.STOP, 1, b"\x00"), "carries 0 bytes"),
])
def test_a_payload_that_does_not_fit_its_type_is_a_protocol_error(frame, match):
    with pytest.raises(p.ProtocolError, match=match):
        p.unpack(frame)


@pytest.mark.parametrize("make, exc, match", [
    (lambda: p.Correction([0.0] * 5), ValueError, "six values"),
    (lambda: p.Correction([math.inf] + [0.0] * 5), ValueError, "finite"),
    (lambda: p.Correction(["0"] * 6), TypeError, "delta must hold"),
    (lambda: p.Ack(256, [0.0] * 6), ValueError, "acked must be <= 255"),
    (lambda: p.Start("0.028"), TypeError, "period must be a number in s"),
    (lambda: p.Start(0.0), ValueError, "period must be > 0 s"),
    (lambda: p.Fault(1, "x" * 300), ValueError, "at most 255 bytes"),
    (lambda: p.Fault(1, 3), TypeError, "text must be a string"),
    (lambda: p.Frame(99, 0), ValueError, "type must be one of"),
    (lambda: p.Frame(p.MessageType.STOP, 256), ValueError, "seq must be <= 255"),
    (lambda: p.Frame(p.MessageType.STOP, 0, "abc"), TypeError, "payload must be bytes"),
    (lambda: p.Frame(p.MessageType.FAULT, 0, b"x" * 300), ValueError, "at most 256 bytes"),
    (lambda: p.pack("STOP", 0), TypeError, "message must be one of"),
    (lambda: p.pack(p.Stop(), -1), ValueError, "seq must be >= 0"),
    (lambda: p.encode(b"\x81"), TypeError, "frame must be"),
    (lambda: p.Parser().feed("text"), TypeError, "data must be bytes"),
    (lambda: p.crc16([1, 2]), TypeError, "data must be bytes"),
])
def test_what_is_sent_is_checked_before_it_is_encoded(make, exc, match):
    with pytest.raises(exc, match=match):
        make()
