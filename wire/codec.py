"""MAVLink 2 framing: turn message objects into bytes and bytes into message objects.

A thin layer over pymavlink's generated ``common`` dialect. ``Codec.encode`` frames one message
with this endpoint's system/component id and a running sequence number; ``Codec.decode`` takes
any chunk of a byte stream and returns the complete messages in it; ``Codec.decode_datagram``
takes one UDP datagram, in which a frame is whole or not at all. Garbage, frames with a bad CRC
or length, and messages of unknown id are dropped and counted, never raised: a link must survive
noise. After a bad frame the parser rescans from the byte after the frame's start marker, so a
corrupted length byte cannot swallow the good messages that follow it.

The dialect module is exported as ``mavlink`` so that the other modules build messages with e.g.
``mavlink.MAVLink_heartbeat_message(...)`` and read enums such as ``mavlink.MAV_RESULT_ACCEPTED``.
Small helpers for the null-padded ``char[N]`` fields, float32 fields and target addressing live
here too, since every protocol module needs them.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from wire.errors import CodecError
from wire.framing import decode_frame, encode_frame, split_datagram
from wire.signing import NO_COUNTS, LinkSigner, Signing, SigningCounters

__all__ = [
    "FLOAT32_MAX",
    "Codec",
    "CodecError",
    "CodecStats",
    "MavlinkMessage",
    "addressed_to",
    "decode_char_field",
    "encode_char_field",
    "enum_name",
    "float32",
    "mavlink",
    "saturated_float32",
]

MavlinkMessage = mavlink.MAVLink_message
"""Base class of every pymavlink message object (the type used in all signatures here)."""

_DROPPED = (mavlink.MAVLink_bad_data, mavlink.MAVLink_unknown)
_BAD_PREFIX = "Bad prefix"  # pymavlink's reason for bytes skipped before a start marker
_F32 = struct.Struct("<f")
FLOAT32_MAX = 3.4028234663852886e38  # (2 - 2**-23) * 2**127, the largest finite float32


@dataclass(frozen=True)
class CodecStats:
    """Counters of one codec since construction."""

    messages_encoded: int
    messages_decoded: int
    bad_frames_dropped: int
    """Runs of garbage bytes and frames with a bad CRC, length or flags."""
    unknown_dropped: int
    """Well-formed frames whose message id is not in the dialect."""
    bad_datagrams: int
    """Datagrams that held anything but good frames (`decode_datagram` only)."""
    bytes_received: int
    signing: SigningCounters = NO_COUNTS
    """Frames refused by signing, and unsigned ones taken (all 0 with signing off)."""


class _Sink:
    """The 'file' pymavlink writes framed bytes to; ``encode`` takes them back out."""

    def __init__(self) -> None:
        self.buffer = bytearray()

    def write(self, data: bytes) -> None:
        self.buffer.extend(data)


def _check_id(value: int, name: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= 255:
        raise CodecError(f"{name} must be an int in 1..255 (0 is the broadcast id), got {value!r}")
    return value


class Codec:
    """MAVLink 2 encoder/decoder of one endpoint (one system id, one component id).

    With `signing` (`wire.signing`), every frame sent is signed with link id `link_id`, and a
    decoded message is handed on only if validly signed, or of an id taken unsigned.
    """

    def __init__(self, system_id: int, component_id: int, *, signing: Signing | None = None,
                 link_id: int = 0) -> None:
        self._signer = None if signing is None else signing.link(link_id)
        self._sink = _Sink()
        self._mav = mavlink.MAVLink(
            self._sink,
            srcSystem=_check_id(system_id, "system_id"),
            srcComponent=_check_id(component_id, "component_id"),
        )
        self._mav.robust_parsing = True  # bad data comes back as MAVLink_bad_data, not MAVError
        self._encoded = 0
        self._decoded = 0
        self._bad = 0
        self._unknown = 0
        self._bad_datagrams = 0
        self._bytes = 0
        self._requeued = 0  # leading buffer bytes that came back from a rejected frame

    @property
    def system_id(self) -> int:
        return int(self._mav.srcSystem)

    @property
    def component_id(self) -> int:
        return int(self._mav.srcComponent)

    @property
    def signer(self) -> LinkSigner | None:
        """This codec's signing (None: off)."""
        return self._signer

    @property
    def stats(self) -> CodecStats:
        return CodecStats(
            messages_encoded=self._encoded,
            messages_decoded=self._decoded,
            bad_frames_dropped=self._bad,
            unknown_dropped=self._unknown,
            bad_datagrams=self._bad_datagrams,
            bytes_received=self._bytes,
            signing=NO_COUNTS if self._signer is None else self._signer.counters,
        )

    def encode(self, msg: MavlinkMessage) -> bytes:
        """Frame ``msg`` as MAVLink 2 with this endpoint's ids and the next sequence number.

        The message object's header (source ids, seq) is updated in place, as pymavlink does.
        Raises ``CodecError`` naming the message type if a field does not fit its wire type.
        """
        if not isinstance(msg, MavlinkMessage) or isinstance(
            msg, mavlink.MAVLink_bad_data | mavlink.MAVLink_unknown
        ):
            raise CodecError(
                f"encode() needs a pymavlink dialect message, got {type(msg).__name__}"
            )
        if self._signer is None:  # unsigned: the lean framing, same bytes as pymavlink's
            mav = self._mav
            try:
                data = encode_frame(msg, mav.seq, mav.srcSystem, mav.srcComponent)
            except Exception as exc:  # struct.error, TypeError...: a value that cannot be packed
                raise CodecError(f"cannot encode {msg.get_type()}: {exc}") from exc
            mav.seq = (mav.seq + 1) % 256
            self._encoded += 1
            return data
        self._signer.arm(self._mav.signing)
        try:
            self._mav.send(msg)
        except Exception as exc:  # struct.error, TypeError...: a value that cannot be packed
            self._sink.buffer.clear()
            raise CodecError(f"cannot encode {msg.get_type()}: {exc}") from exc
        finally:
            self._signer.disarm(self._mav.signing)
        data = bytes(self._sink.buffer)
        self._sink.buffer.clear()
        self._encoded += 1
        return data

    def decode(self, data: bytes) -> list[MavlinkMessage]:
        """Feed a chunk of the incoming stream; return the complete messages it finished.

        Partial frames are kept for the next call. Never raises: bad bytes are counted in
        ``stats`` and dropped.
        """
        self._bytes += len(data)
        return self._parse(bytes(data))

    def decode_datagram(self, data: bytes) -> list[MavlinkMessage]:
        """The complete messages in one datagram. A frame never spans datagrams (MAVLink over
        UDP): the frames are found by `wire.framing` (bounded work, whatever the datagram holds)
        and each is parsed on its own, so nothing can swallow the next datagram."""
        self._bytes += len(data)
        split = split_datagram(bytes(data))
        self._bad += split.rejected or int(split.garbage_bytes > 0)  # a markerless run: one
        self._unknown += split.unknown
        self._bad_datagrams += not split.clean
        out: list[MavlinkMessage] = []
        refused = False
        for frame in split.frames:
            try:
                msg = decode_frame(frame)
            except Exception:  # a payload pymavlink cannot make a message of: drop it
                self._bad += 1
                refused = True
                continue
            if self._signer is not None and not self._signer.admit(msg):
                continue  # unsigned, badly signed or replayed: counted by the signer
            self._decoded += 1
            out.append(msg)
        if split.clean and refused:
            self._bad_datagrams += 1
        return out

    def _parse(self, chunk: bytes) -> list[MavlinkMessage]:
        out: list[MavlinkMessage] = []
        while True:
            try:
                msg = self._mav.parse_char(chunk)
            except Exception:  # pymavlink must not take the link down; drop what it choked on
                self._bad += 1
                self._reset_parser()
                return out
            chunk = b""
            if msg is None:
                return out
            raw = bytes(msg.data) if isinstance(msg, _DROPPED) else bytes(msg.get_msgbuf())
            # bytes re-queued from a frame already counted as bad are not counted again
            fresh = self._requeued <= 0
            self._requeued = max(self._requeued - len(raw), 0)
            if isinstance(msg, mavlink.MAVLink_bad_data):
                self._bad += int(fresh)
                if msg.reason != _BAD_PREFIX:
                    self._rescan_after_start_byte(raw)
            elif isinstance(msg, mavlink.MAVLink_unknown):
                self._unknown += int(fresh)
            elif self._signer is not None and not self._signer.admit(msg):
                pass  # unsigned, badly signed or replayed: counted by the signer, never handed on
            else:
                self._decoded += 1
                out.append(msg)

    def _rescan_after_start_byte(self, frame: bytes) -> None:
        """Parse again from the byte after a rejected frame's start marker."""
        mav = self._mav
        start = mav.buf_index - len(frame)
        if start >= 0 and mav.buf[start : mav.buf_index] == frame:
            mav.buf_index = start + 1  # still in the buffer: step back, copy nothing
        else:  # pymavlink emptied the buffer after the frame: put it back, minus its marker
            mav.buf = bytearray(frame[1:]) + mav.buf[mav.buf_index :]
            mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        self._requeued += len(frame) - 1

    def _reset_parser(self) -> None:
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        self._requeued = 0


def decode_char_field(value: str | bytes | bytearray) -> str:
    """Text of a MAVLink ``char[N]`` field, cut at the first NUL.

    pymavlink 2.4.50 hands these fields out as ``str``; older releases, or objects built by hand,
    may carry ``bytes``. Both are accepted; non-ASCII bytes are replaced, as pymavlink does.
    """
    if isinstance(value, bytes | bytearray):
        value = bytes(value).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return value.split("\x00", 1)[0]


def encode_char_field(text: str, size: int, *, field: str) -> bytes:
    """ASCII bytes for a ``char[size]`` field; ``field`` names the field in the error."""
    try:
        raw = text.encode("ascii")
    except UnicodeEncodeError as exc:
        raise CodecError(f"{field} must be ASCII, got {text!r}") from exc
    if len(raw) > size:
        raise CodecError(f"{field} holds at most {size} characters, got {len(raw)}: {text!r}")
    return raw


def addressed_to(msg: MavlinkMessage, system_id: int, component_id: int) -> bool:
    """True if ``msg`` targets this system/component, or broadcasts (target 0), or has no target."""
    target_system = getattr(msg, "target_system", 0)
    target_component = getattr(msg, "target_component", 0)
    return target_system in (0, system_id) and target_component in (0, component_id)


def enum_name(enum: str, value: int) -> str:
    """Name of ``value`` in the dialect enum ``enum`` (e.g. 'MAV_MISSION_DENIED'), or a fallback."""
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


def float32(value: float) -> float:
    """``value`` as a MAVLink float field carries it (rounded to float32); ``OverflowError`` if
    it is finite but beyond float32's range."""
    return float(_F32.unpack(_F32.pack(value))[0])


def saturated_float32(value: float) -> float:
    """``value`` clipped into float32's finite range (NaN and +-inf as they are): what a value
    computed in float64 becomes where a float32 field is filled, so that no message fails to
    pack (`struct` refuses a finite value beyond FLOAT32_MAX)."""
    value = float(value)
    if value > FLOAT32_MAX and value != float("inf"):
        return FLOAT32_MAX
    if value < -FLOAT32_MAX and value != float("-inf"):
        return -FLOAT32_MAX
    return value
