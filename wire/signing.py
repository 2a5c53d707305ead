"""MAVLink 2 message signing: the key file, the timestamps, and which frames a signed link takes.

A signed frame carries 13 more bytes after its CRC: the sender's link id (1 byte), a timestamp
(6 bytes, little-endian, in 10 us units since 2015-01-01 00:00:00 UTC) and the signature, the
first 6 bytes of SHA-256(secret key + header + payload + CRC + link id + timestamp)
(mavlink.io, "Message Signing"). The secret key is 32 bytes, read here from a file of 64 hex
characters that only its owner may read (`load_key`).

Outgoing: every frame is signed; its timestamp is the larger of the clock and the last one
used + 1, so it never goes backwards, not even across a restart: the last timestamp is kept in a
file next to the key (`timestamp_path`), saved at start, every `SAVE_INTERVAL_S` while sending and
at `close`, and a start takes max(clock, stored + 1).

Incoming (`LinkSigner.admit`, one per link, as pymavlink keeps one table per connection): a
frame is taken if its signature is right and its timestamp is newer than the last one taken on
its stream, the (system, component, link id) of its sender; the first frame of a new stream may
be at most a minute older than this end's own timestamp. A good timestamp newer than ours moves
ours up to it. Anything else is unsigned, badly signed or replayed; it is counted and dropped,
except the messages a signed link takes unsigned (`UNSIGNED_ACCEPTED`: HEARTBEAT, and
RADIO_STATUS, which radios send unsigned, as the spec suggests), which never count as signed.

Sans-IO: the files (the key, the timestamps) are `wire.signing_files`; the clocks are injected,
so it is tested without sockets or waiting.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from wire.errors import SigningError
from wire.signing_files import KEY_BYTES, TimestampFile, load_key, timestamp_path

__all__ = [
    "KEY_BYTES",
    "MAVLINK_EPOCH_UNIX_S",
    "NEW_STREAM_WINDOW",
    "NO_COUNTS",
    "SAVE_INTERVAL_S",
    "TICKS_PER_S",
    "UNSIGNED_ACCEPTED",
    "LinkSigner",
    "Signing",
    "SigningCounters",
    "SigningError",
    "TimestampClock",
    "TimestampFile",
    "Verdict",
    "load_key",
    "refusal_message",
    "signature",
    "signature_block",
    "timestamp_from_unix",
    "timestamp_path",
]

MAVLINK_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01 00:00:00 UTC as a Unix time
TICKS_PER_S = 100_000  # the timestamp counts 10 us
NEW_STREAM_WINDOW = 60 * TICKS_PER_S  # a new stream may start at most a minute behind us
SAVE_INTERVAL_S = 10.0  # the spec asks for at least once a minute
UNSIGNED_ACCEPTED = frozenset({mavlink.MAVLINK_MSG_ID_HEARTBEAT,
                               mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
"""Message ids a signed link takes unsigned (or badly signed): they change no state."""

SIGNATURE_LEN = 6
_BLOCK_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN  # link id 1 + timestamp 6 + signature 6
_V2_HEADER_LEN = 10
_CRC_LEN = 2
_TIMESTAMP_MAX = (1 << 48) - 1


def timestamp_from_unix(unix_s: float) -> int:
    """The MAVLink signing timestamp (10 us units since 2015-01-01 UTC) of a Unix time."""
    return max(0, int((unix_s - MAVLINK_EPOCH_UNIX_S) * TICKS_PER_S))


def signature(key: bytes, signed_part: bytes) -> bytes:
    """The 6-byte signature of a frame whose bytes up to (and with) the timestamp are
    `signed_part`: the first 48 bits of SHA-256(key + signed_part)."""
    return hashlib.sha256(key + signed_part).digest()[:SIGNATURE_LEN]


def signature_block(frame: bytes) -> tuple[int, int, bytes] | None:
    """(link id, timestamp, signature) of a signed MAVLink 2 frame; None if it is not signed."""
    if (len(frame) < _V2_HEADER_LEN + _CRC_LEN + _BLOCK_LEN
            or frame[0] != mavlink.PROTOCOL_MARKER_V2
            or not frame[2] & mavlink.MAVLINK_IFLAG_SIGNED):
        return None
    block = frame[-_BLOCK_LEN:]
    return block[0], int.from_bytes(block[1:7], "little"), bytes(block[7:])


# --- timestamps -------------------------------------------------------------------------------

class TimestampClock:
    """The timestamps this end signs with: each at least the last + 1, and at least the clock.

    `stored` is the last timestamp a previous run used (from its `TimestampFile`), so the first
    one is max(clock, stored + 1); `now_unix_s` is the wall clock (`time.time`).
    """

    def __init__(self, stored: int | None = None,
                 now_unix_s: Callable[[], float] = time.time) -> None:
        self._now = now_unix_s
        self._last = -1 if stored is None else int(stored)

    @property
    def last(self) -> int:
        """The last timestamp used or seen (-1: none yet)."""
        return self._last

    @property
    def current(self) -> int:
        """This end's timestamp now, without using one: max(clock, last)."""
        return max(timestamp_from_unix(self._now()), self._last)

    def next(self) -> int:
        """The timestamp of the next frame sent."""
        value = max(timestamp_from_unix(self._now()), self._last + 1)
        if value > _TIMESTAMP_MAX:
            raise SigningError(f"signing timestamp {value} does not fit 48 bits")
        self._last = value
        return value

    def observe(self, timestamp: int) -> None:
        """A correctly signed frame came with `timestamp`: ours never lags behind it."""
        self._last = max(self._last, timestamp)


# --- one process's signing, and each link's -------------------------------------------------

class Verdict(Enum):
    """What a received frame is, to a link with signing on (the value is said in messages)."""

    SIGNED = "signed"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "badly signed"
    REPLAYED = "replayed"


@dataclass(frozen=True)
class SigningCounters:
    """A link's signing counts since it opened: frames refused, and unsigned ones taken."""

    unsigned_refused: int = 0
    bad_signature_refused: int = 0
    replay_refused: int = 0
    """Right signature, but a timestamp not newer than its stream's last (or a new stream more
    than a minute behind us)."""
    unsigned_accepted: int = 0
    """Frames of `UNSIGNED_ACCEPTED` ids taken without a valid signature."""

    @property
    def refused(self) -> int:
        return self.unsigned_refused + self.bad_signature_refused + self.replay_refused

    def __add__(self, other: SigningCounters) -> SigningCounters:
        return SigningCounters(*(a + b for a, b in zip(self._values(), other._values(),
                                                        strict=True)))

    def _values(self) -> tuple[int, int, int, int]:
        return (self.unsigned_refused, self.bad_signature_refused, self.replay_refused,
                self.unsigned_accepted)


NO_COUNTS = SigningCounters()
"""The counters of a codec without signing."""


class Signing:
    """One process's signing: the key, the timestamp clock and where it is kept. Each link
    gets a `LinkSigner` from `link(link_id)`; `close()` saves the last timestamp."""

    def __init__(self, key: bytes, *, store: TimestampFile | None = None,
                 key_file: Path | None = None, now_unix_s: Callable[[], float] = time.time,
                 monotonic: Callable[[], float] = time.monotonic,
                 save_interval_s: float = SAVE_INTERVAL_S,
                 unsigned_accepted: Iterable[int] = UNSIGNED_ACCEPTED) -> None:
        if not isinstance(key, bytes | bytearray) or len(key) != KEY_BYTES:
            raise SigningError(f"a signing key is {KEY_BYTES} bytes")
        self.key = bytes(key)
        self.key_file = key_file
        self.store = store
        self.unsigned_accepted = frozenset(unsigned_accepted)
        self._monotonic = monotonic
        self._save_interval_s = save_interval_s
        self.clock = TimestampClock(store.load() if store is not None else None, now_unix_s)
        self._saved_s = monotonic()
        if store is not None:  # a start is recorded at once: an unwritable file fails here
            store.save(self.clock.current)
        self.links: list[LinkSigner] = []

    @classmethod
    def from_key_file(cls, path: str | Path, **kwargs: Any) -> Signing:
        """Signing with the key in `path`, its timestamps kept in `timestamp_path(path)`."""
        path = Path(path)
        key = load_key(path)
        return cls(key, store=TimestampFile(timestamp_path(path)), key_file=path, **kwargs)

    def link(self, link_id: int) -> LinkSigner:
        signer = LinkSigner(self, link_id)
        self.links.append(signer)
        return signer

    @property
    def counters(self) -> SigningCounters:
        """The counts of all its links together."""
        total = SigningCounters()
        for signer in self.links:
            total += signer.counters
        return total

    def next_timestamp(self) -> int:
        value = self.clock.next()
        if self.store is not None and self._monotonic() - self._saved_s >= self._save_interval_s:
            self.save()
        return value

    def save(self) -> None:
        """Keep the last timestamp used (or seen) for the next start."""
        self._saved_s = self._monotonic()
        if self.store is not None and self.clock.last >= 0:
            self.store.save(self.clock.last)

    def close(self) -> None:
        self.save()


class LinkSigner:
    """Signing on one link: its link id on what it sends, the streams it has heard, its counts.

    `arm`/`disarm` bracket one pymavlink send (they set the key, link id and timestamp on
    pymavlink's `MAVLink.signing`, which then signs); `admit` judges one decoded message.
    """

    def __init__(self, signing: Signing, link_id: int) -> None:
        if not isinstance(link_id, int) or not 0 <= link_id <= 255:
            raise SigningError(f"link_id must be an int in 0..255, got {link_id!r}")
        self.signing = signing
        self.link_id = link_id
        self.streams: dict[tuple[int, int, int], int] = {}  # (system, component, link id) -> ts
        self.failures = 0  # frames without a valid signature, taken or not
        self.refusals = 0  # those of them refused
        self.last_failure: Verdict | None = None
        self._refused = {Verdict.UNSIGNED: 0, Verdict.BAD_SIGNATURE: 0, Verdict.REPLAYED: 0}
        self._unsigned_accepted = 0

    @property
    def counters(self) -> SigningCounters:
        return SigningCounters(self._refused[Verdict.UNSIGNED],
                               self._refused[Verdict.BAD_SIGNATURE],
                               self._refused[Verdict.REPLAYED], self._unsigned_accepted)

    def arm(self, state: Any) -> None:
        """Make pymavlink's signing state `state` sign the next frame."""
        state.secret_key = self.signing.key
        state.link_id = self.link_id
        state.timestamp = self.signing.next_timestamp()
        state.sign_outgoing = True

    @staticmethod
    def disarm(state: Any) -> None:
        """Back to no key: pymavlink's own (unused) checks stay off while parsing."""
        state.secret_key = None
        state.sign_outgoing = False

    def verdict(self, frame: bytes, system_id: int, component_id: int) -> Verdict:
        """What `frame` (its bytes as received) is; a SIGNED one is recorded on its stream."""
        block = signature_block(frame)
        if block is None:
            return Verdict.UNSIGNED
        link_id, timestamp, sig = block
        if not hmac.compare_digest(sig, signature(self.signing.key, frame[:-SIGNATURE_LEN])):
            return Verdict.BAD_SIGNATURE
        stream = (system_id, component_id, link_id)
        last = self.streams.get(stream)
        if last is None:
            if timestamp + NEW_STREAM_WINDOW < self.signing.clock.current:
                return Verdict.REPLAYED
        elif timestamp <= last:
            return Verdict.REPLAYED
        self.streams[stream] = timestamp
        self.signing.clock.observe(timestamp)
        return Verdict.SIGNED

    def admit(self, msg: Any) -> bool:
        """True if the decoded message `msg` may go on: validly signed (then its `get_signed()`
        says so), or of an id taken unsigned. Counts what it refuses."""
        frame = bytes(msg.get_msgbuf())
        verdict = self.verdict(frame, msg.get_srcSystem(), msg.get_srcComponent())
        if verdict is Verdict.SIGNED:
            msg._signed = True
            msg._link_id = frame[-_BLOCK_LEN]
            return True
        msg._signed = False
        self.failures += 1
        self.last_failure = verdict
        if msg.get_msgId() in self.signing.unsigned_accepted:
            self._unsigned_accepted += 1
            return True
        self._refused[verdict] += 1
        self.refusals += 1
        return False


_HINTS = {
    Verdict.UNSIGNED: "signing is on here: is --signing-key-file missing there?",
    Verdict.BAD_SIGNATURE: "not signed with this key: is the key file the same on both sides?",
    Verdict.REPLAYED: "timestamps not newer than that sender's last, or a minute behind ours",
}


def refusal_message(prog: str, verdict: Verdict, addr: tuple[str, int]) -> str:
    """The line a process says (once per sender and kind) when its link refuses frames."""
    return (f"{prog}: refusing {verdict.value} frames from {addr[0]}:{addr[1]} "
            f"({_HINTS[verdict]})")
