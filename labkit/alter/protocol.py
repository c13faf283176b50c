"""The ALTER link's wire protocol: framed messages with sequence numbers and CRC-16 (§3.1, §5).

No public specification of VAL-II's ALTER messages exists; VAL-II's supervisor link is
known to frame its messages in the style of DEC's DDCMP (a header with its own CRC, a
sequence number, a data block with a second CRC, acknowledgements that echo the
sequence number). This module defines labkit's link in that style, and it is the only
module that knows the bytes: a lab with the real controller replaces it alone.

Frame layout (all integers little-endian)::

    offset  size  field
    0       1     SOH = 0x81, the start of a frame
    1       1     message type (:class:`MessageType`)
    2       1     sequence number, 0…255, wrapping
    3       2     payload length L, 0…MAX_PAYLOAD bytes
    5       2     CRC-16 of bytes 1…4 (the header)
    7       L     payload
    7+L     2     CRC-16 of the payload

The CRC is DDCMP's CRC-16 (polynomial x^16 + x^15 + x^2 + 1, reflected, initial value
0; "CRC-16/ARC", check value 0xBB3D for ``b"123456789"``). The header has a CRC of its
own so that a corrupt length is caught before the parser waits for a payload that
never comes: the :class:`Parser` then drops one byte and looks for the next SOH, so it
resynchronises after any garbage and never returns a frame whose CRCs do not match.

Payloads (floats are IEEE float64, positions in m and rad, corrections in m and rad
per T1 tick; the six cartesian axes are x, y, z, rx, ry, rz):

=============  =====================================  ==================================
message        payload                                 meaning
=============  =====================================  ==================================
START          period (float64, s)                     PC → robot: enter ALTER at T1
STOP           —                                       PC → robot: leave ALTER
CORRECTION     six float64                             PC → robot: this tick's increment
ACK            acknowledged seq (uint8), six float64  robot → PC: applied; position now,
               position, six float64 applied sum       and the corrections applied since
                                                       START, summed
NAK            refused seq (uint8), reason (uint8)     robot → PC: not applied, and why
STATUS         state (uint8), flags (uint16), six      robot → PC: the controller's state
               float64                                 and the arm's position
FAULT          code (uint8), text (UTF-8)              robot → PC: ALTER left on a fault
=============  =====================================  ==================================
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum

from labkit import _checks

__all__ = [
    "SOH",
    "MAX_PAYLOAD",
    "AXES",
    "ProtocolError",
    "MessageType",
    "Frame",
    "crc16",
    "encode",
    "Parser",
    "Start",
    "Stop",
    "Correction",
    "Ack",
    "Nak",
    "Status",
    "Fault",
    "pack",
    "unpack",
]

#: The byte that starts every frame (DDCMP's SOH for data messages).
SOH = 0x81
#: Largest payload, bytes: the longest message here (a FAULT's text) fits with room.
MAX_PAYLOAD = 256
#: The six cartesian axes of a correction or a position, in this order.
AXES = ("x", "y", "z", "rx", "ry", "rz")

_HEADER = struct.Struct("<BBBH")  # SOH, type, seq, length
_CRC = struct.Struct("<H")
_HEADER_SIZE = _HEADER.size + _CRC.size
_SIX = struct.Struct("<6d")


class ProtocolError(ValueError):
    """A frame whose CRCs match but whose payload does not fit its message type."""


class MessageType(IntEnum):
    """The message types of the link (see the module docstring)."""

    START = 1
    STOP = 2
    CORRECTION = 3
    ACK = 4
    NAK = 5
    STATUS = 6
    FAULT = 7


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_TABLE = _crc_table()


def crc16(data: bytes) -> int:
    """DDCMP's CRC-16 (CRC-16/ARC) of ``data``.

    Parameters
    ----------
    data : bytes or bytearray
        The bytes to check.

    Returns
    -------
    int
        0…65535; ``crc16(b"123456789") == 0xBB3D``.

    Raises
    ------
    TypeError
        If ``data`` is not bytes-like.
    """
    _checks.byte_data("data", data)
    crc = 0
    for byte in bytes(data):
        crc = (crc >> 8) ^ _TABLE[(crc ^ byte) & 0xFF]
    return crc


@dataclass(frozen=True)
class Frame:
    """One frame as it travels: its type, sequence number and payload.

    Parameters
    ----------
    type : MessageType or int
        One of :class:`MessageType`.
    seq : int
        0…255.
    payload : bytes
        At most :data:`MAX_PAYLOAD` bytes.

    Raises
    ------
    TypeError
        If ``type`` or ``seq`` is not an integer, or ``payload`` not bytes.
    ValueError
        If ``type`` is unknown, ``seq`` outside 0…255 or ``payload`` too long.
    """

    type: MessageType
    seq: int
    payload: bytes = b""

    def __post_init__(self):
        kind = _checks.integer("type", self.type)
        if kind not in MessageType._value2member_map_:
            raise ValueError(f"type must be one of {[int(t) for t in MessageType]}, got {kind}")
        object.__setattr__(self, "type", MessageType(kind))
        object.__setattr__(self, "seq", _checks.integer("seq", self.seq, minimum=0, maximum=255))
        if not isinstance(self.payload, (bytes, bytearray)):
            raise TypeError(f"payload must be bytes, got {type(self.payload).__name__}")
        if len(self.payload) > MAX_PAYLOAD:
            raise ValueError(f"payload may hold at most {MAX_PAYLOAD} bytes, got {len(self.payload)}")
        object.__setattr__(self, "payload", bytes(self.payload))


def encode(frame: Frame) -> bytes:
    """The bytes of ``frame`` on the wire.

    Parameters
    ----------
    frame : Frame
        The frame to send.

    Returns
    -------
    bytes

    Raises
    ------
    TypeError
        If ``frame`` is not a :class:`Frame`.
    """
    if not isinstance(frame, Frame):
        raise TypeError(f"frame must be a labkit.alter.protocol.Frame, got {type(frame).__name__}")
    kind, seq = int(frame.type), frame.seq
    header = _HEADER.pack(SOH, kind, seq, len(frame.payload))
    payload = frame.payload
    return header + _CRC.pack(crc16(header[1:])) + payload + _CRC.pack(crc16(payload))


class Parser:
    """Frames out of a byte stream, however it is cut, with garbage and corruption skipped.

    Feed it whatever arrives; it returns the whole frames found so far and keeps the
    rest. A frame is returned only when both its CRCs match; on a mismatch the parser
    drops the one byte that looked like a start and searches again, so a corrupt or
    truncated frame costs only itself. Nothing fed to it makes it raise.

    Attributes
    ----------
    frames : int
        Whole frames returned so far.
    discarded : int
        Bytes dropped while searching for a frame (garbage, corrupt frames).
    bad_frames : int
        Candidate frames refused for a CRC mismatch or an impossible length.
    """

    def __init__(self):
        self._buffer = bytearray()
        self.frames = 0
        self.discarded = 0
        self.bad_frames = 0

    def feed(self, data) -> list[Frame]:
        """Add bytes from the link; return the frames now complete, in order.

        Parameters
        ----------
        data : bytes or bytearray
            Whatever the link delivered (any length, any cut).

        Returns
        -------
        list of Frame

        Raises
        ------
        TypeError
            If ``data`` is not bytes-like.
        """
        _checks.byte_data("data", data)
        buf = self._buffer
        buf += data
        out = []
        while True:
            start = buf.find(SOH)
            if start < 0:
                self.discarded += len(buf)
                buf.clear()
                break
            if start:
                self.discarded += start
                del buf[:start]
            if len(buf) < _HEADER_SIZE:
                break
            _, kind, seq, length = _HEADER.unpack_from(buf)
            (head_crc,) = _CRC.unpack_from(buf, _HEADER.size)
            if head_crc != crc16(bytes(buf[1:_HEADER.size])) or length > MAX_PAYLOAD \
                    or kind not in MessageType._value2member_map_:
                self._refuse(buf)
                continue
            end = _HEADER_SIZE + length
            if len(buf) < end + _CRC.size:
                break
            payload = bytes(buf[_HEADER_SIZE:end])
            (data_crc,) = _CRC.unpack_from(buf, end)
            if data_crc != crc16(payload):
                self._refuse(buf)
                continue
            del buf[:end + _CRC.size]
            out.append(Frame(MessageType(kind), seq, payload))
        self.frames += len(out)
        return out

    def reset(self) -> None:
        """Drop the bytes held back, for a link that timed out or a peer that restarted.

        A frame cut short holds up the frames after it until as many bytes as its
        header promised have arrived (then its CRC fails and the search resumes); after
        a timeout there is nothing worth waiting for.
        """
        self.discarded += len(self._buffer)
        self._buffer.clear()

    @property
    def pending(self) -> int:
        """Bytes held back: the start of a frame not yet complete, or nothing."""
        return len(self._buffer)

    def _refuse(self, buf: bytearray) -> None:
        self.bad_frames += 1
        self.discarded += 1
        del buf[:1]


# --- messages ------------------------------------------------------------------------


def _six(name: str, values) -> tuple[float, ...]:
    arr = _checks.real_array(name, values, unit="m and rad")
    if arr.shape != (6,):
        raise ValueError(f"{name} must hold six values ({', '.join(AXES)}), got {arr.size}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Start:
    """PC → robot: enter ALTER, with corrections every ``period`` s (T1).

    Parameters
    ----------
    period : float
        T1, s, > 0.

    Raises
    ------
    TypeError, ValueError
        If ``period`` is not a positive number of seconds.
    """

    period: float

    def __post_init__(self):
        object.__setattr__(self, "period", _checks.number("period", self.period, minimum=0.0, strict=True,
                                                          unit="s"))


@dataclass(frozen=True)
class Stop:
    """PC → robot: leave ALTER."""


@dataclass(frozen=True)
class Correction:
    """PC → robot: the increment of this T1 tick on the six axes (m and rad per tick).

    Parameters
    ----------
    delta : sequence of six float
        x, y, z in m; rx, ry, rz in rad; finite.

    Raises
    ------
    TypeError, ValueError
        If ``delta`` is not six finite real numbers.
    """

    delta: tuple

    def __post_init__(self):
        object.__setattr__(self, "delta", _six("delta", self.delta))


@dataclass(frozen=True)
class Ack:
    """Robot → PC: correction ``acked`` applied; the arm's position now, and the sum of
    the corrections the controller has applied since START (m and rad).

    The sum is what the PC's workspace box is checked against: the controller's own
    account of what it applied, not the PC's of what it sent (a refused or superseded
    correction is sent but never applied).

    Parameters
    ----------
    acked : int
        The sequence number of the correction acknowledged, 0…255.
    position : sequence of six float
        x, y, z in m; rx, ry, rz in rad.
    applied : sequence of six float
        The corrections applied since START, summed, per axis (default zeros).

    Raises
    ------
    TypeError, ValueError
        If ``acked`` is not an integer in 0…255, or ``position`` or ``applied`` not six
        finite numbers.
    """

    acked: int
    position: tuple
    applied: tuple = (0.0,) * 6

    def __post_init__(self):
        object.__setattr__(self, "acked", _checks.integer("acked", self.acked, minimum=0, maximum=255))
        object.__setattr__(self, "position", _six("position", self.position))
        object.__setattr__(self, "applied", _six("applied", self.applied))


@dataclass(frozen=True)
class Nak:
    """Robot → PC: frame ``refused`` not applied, for ``reason`` (a controller code).

    Parameters
    ----------
    refused : int
        Its sequence number, 0…255.
    reason : int
        0…255.

    Raises
    ------
    TypeError, ValueError
        If either is not an integer in 0…255.
    """

    refused: int
    reason: int = 0

    def __post_init__(self):
        object.__setattr__(self, "refused", _checks.integer("refused", self.refused, minimum=0, maximum=255))
        object.__setattr__(self, "reason", _checks.integer("reason", self.reason, minimum=0, maximum=255))


@dataclass(frozen=True)
class Status:
    """Robot → PC: the controller's state and flags (codes of the controller), and where the arm is.

    Parameters
    ----------
    state : int
        0…255.
    flags : int
        0…65535.
    position : sequence of six float
        The arm's position, m and rad (x, y, z, rx, ry, rz).

    Raises
    ------
    TypeError, ValueError
        If ``state`` or ``flags`` is not an integer in its range, or ``position`` not
        six finite numbers.
    """

    state: int
    flags: int = 0
    position: tuple = (0.0,) * 6

    def __post_init__(self):
        object.__setattr__(self, "state", _checks.integer("state", self.state, minimum=0, maximum=255))
        object.__setattr__(self, "flags", _checks.integer("flags", self.flags, minimum=0, maximum=0xFFFF))
        object.__setattr__(self, "position", _six("position", self.position))


@dataclass(frozen=True)
class Fault:
    """Robot → PC: ALTER was left on a fault, with a code and a line of text.

    Parameters
    ----------
    code : int
        0…255.
    text : str
        At most ``MAX_PAYLOAD - 1`` bytes in UTF-8.

    Raises
    ------
    TypeError, ValueError
        If ``code`` is not an integer in 0…255, or ``text`` not a string short enough.
    """

    code: int
    text: str = ""

    def __post_init__(self):
        object.__setattr__(self, "code", _checks.integer("code", self.code, minimum=0, maximum=255))
        if not isinstance(self.text, str):
            raise TypeError(f"text must be a string, got {type(self.text).__name__}")
        if len(self.text.encode("utf-8")) > MAX_PAYLOAD - 1:
            raise ValueError(f"text may hold at most {MAX_PAYLOAD - 1} bytes in UTF-8, got "
                             f"{len(self.text.encode('utf-8'))}")


_MESSAGES = (Start, Stop, Correction, Ack, Nak, Status, Fault)


def _payload(message) -> tuple[MessageType, bytes]:
    if isinstance(message, Start):
        return MessageType.START, struct.pack("<d", message.period)
    if isinstance(message, Stop):
        return MessageType.STOP, b""
    if isinstance(message, Correction):
        return MessageType.CORRECTION, _SIX.pack(*message.delta)
    if isinstance(message, Ack):
        return MessageType.ACK, struct.pack("<B", message.acked) + _SIX.pack(*message.position) + \
            _SIX.pack(*message.applied)
    if isinstance(message, Nak):
        return MessageType.NAK, struct.pack("<BB", message.refused, message.reason)
    if isinstance(message, Status):
        return MessageType.STATUS, struct.pack("<BH", message.state, message.flags) + _SIX.pack(*message.position)
    return MessageType.FAULT, struct.pack("<B", message.code) + message.text.encode("utf-8")


def pack(message, seq: int) -> bytes:
    """The bytes of ``message`` as frame number ``seq``.

    Parameters
    ----------
    message : Start, Stop, Correction, Ack, Nak, Status or Fault
        What to send.
    seq : int
        Its sequence number, 0…255.

    Returns
    -------
    bytes

    Raises
    ------
    TypeError
        If ``message`` is not one of the messages, or ``seq`` not an integer.
    ValueError
        If ``seq`` is outside 0…255.
    """
    if not isinstance(message, _MESSAGES):
        raise TypeError(f"message must be one of {[m.__name__ for m in _MESSAGES]}, got {type(message).__name__}")
    kind, payload = _payload(message)
    return encode(Frame(kind, seq, payload))


def _exact(frame: Frame, size: int) -> bytes:
    if len(frame.payload) != size:
        raise ProtocolError(f"a {frame.type.name} frame carries {size} bytes, this one {len(frame.payload)} "
                            f"(seq {frame.seq})")
    return frame.payload


def _finite(frame: Frame, values) -> tuple[float, ...]:
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError(f"a {frame.type.name} frame carries a non-finite number (seq {frame.seq})")
    return tuple(values)


def unpack(frame: Frame):
    """The message a (CRC-checked) frame carries.

    Parameters
    ----------
    frame : Frame
        As returned by :meth:`Parser.feed`.

    Returns
    -------
    Start, Stop, Correction, Ack, Nak, Status or Fault

    Raises
    ------
    TypeError
        If ``frame`` is not a :class:`Frame`.
    ProtocolError
        If its payload does not fit its type (length, a non-finite number, text that is
        not UTF-8): a peer speaking another version of the protocol.
    """
    if not isinstance(frame, Frame):
        raise TypeError(f"frame must be a labkit.alter.protocol.Frame, got {type(frame).__name__}")
    kind = frame.type
    if kind == MessageType.START:
        (period,) = _finite(frame, struct.unpack("<d", _exact(frame, 8)))
        if not period > 0:
            raise ProtocolError(f"a START frame asks for a period of {period} s (seq {frame.seq})")
        return Start(period)
    if kind == MessageType.STOP:
        _exact(frame, 0)
        return Stop()
    if kind == MessageType.CORRECTION:
        return Correction(_finite(frame, _SIX.unpack(_exact(frame, 48))))
    if kind == MessageType.ACK:
        data = _exact(frame, 97)
        return Ack(data[0], _finite(frame, _SIX.unpack(data[1:49])), _finite(frame, _SIX.unpack(data[49:])))
    if kind == MessageType.NAK:
        return Nak(*struct.unpack("<BB", _exact(frame, 2)))
    if kind == MessageType.STATUS:
        data = _exact(frame, 51)
        state, flags = struct.unpack("<BH", data[:3])
        return Status(state, flags, _finite(frame, _SIX.unpack(data[3:])))
    if len(frame.payload) < 1:
        raise ProtocolError(f"a FAULT frame carries at least its code (seq {frame.seq})")
    try:
        text = frame.payload[1:].decode("utf-8")
    except UnicodeDecodeError:
        raise ProtocolError(f"a FAULT frame's text is not UTF-8 (seq {frame.seq})") from None
    return Fault(frame.payload[0], text)
