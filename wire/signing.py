"""MAVLink 2 message signing: the key file, the timestamps, and which frames a signed link takes.

A signed frame carries 13 more bytes after its CRC: the sender's link id (1 byte), a timestamp
(6 bytes, little-endian, in 10 us units since 2015-01-01 00:00:00 UTC) and the signature, the
first 6 bytes of SHA-256(secret key + header + payload + CRC + link id + timestamp)
(mavlink.io, "Message Signing"). The secret key is 32 bytes, read here from a file of 64 hex
characters that only its owner may read (`load_key`).

Outgoing: every frame is signed; its timestamp is the larger of the clock and the last one
used + 1, so it never goes backwards, not even across a restart: the last timestamp is kept in a
file next to the key (`timestamp_path`), saved at start, every `SAVE_INTERVAL_S` from a thread of
its own (`TimestampSaver`: no frame sent waits on the file) and at `close`, and a start takes
max(clock, stored + 1).

Incoming (`LinkSigner.admit`, one per link, as pymavlink keeps one table per connection): a
frame is taken if its signature is right and its timestamp is newer than the last one taken on
its stream, the (system, component, link id) of its sender; the first frame of a new stream may
be at most a minute older than this end's own timestamp. A good timestamp newer than ours moves
ours up to it. Anything else is unsigned, badly signed or replayed; it is counted and dropped,
and so, with no state taken from it, is every frame without a valid signature: the ids in
`UNSIGNED_IGNORED` (HEARTBEAT, and RADIO_STATUS, which radios send unsigned) are only counted
apart (`unsigned_ignored`), as what a peer without the key sends harmlessly, not as refusals.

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
from wire.signing_files import KEY_BYTES, TimestampFile, TimestampSaver, load_key, timestamp_path

__all__ = [
    "KEY_BYTES",
    "MAVLINK_EPOCH_UNIX_S",
    "NEW_STREAM_WINDOW",
    "NO_COUNTS",
    "SAVE_INTERVAL_S",
    "TICKS_PER_S",
    "UNSIGNED_IGNORED",
    "LinkSigner",
    "Signing",
    "SigningCounters",
    "SigningError",
    "TimestampClock",
    "TimestampFile",
    "TimestampSaver",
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
UNSIGNED_IGNORED = frozenset({mavlink.MAVLINK_MSG_ID_HEARTBEAT,
                              mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
"""Message ids a signed link drops unsigned (or badly signed) without counting a refusal: a peer
without the key (a radio, a ground station not set up for signing) sends them harmlessly. They
are dropped all the same: no frame without a valid signature reaches anyone."""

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
    unsigned_ignored: int = 0
    """Frames of `UNSIGNED_IGNORED` ids without a valid signature: dropped, not refusals."""

    @property
    def refused(self) -> int:
        return self.unsigned_refused + self.bad_signature_refused + self.replay_refused

    def __add__(self, other: SigningCounters) -> SigningCounters:
        return SigningCounters(*(a + b for a, b in zip(self._values(), other._values(),
                                                        strict=True)))

    def _values(self) -> tuple[int, int, int, int]:
        return (self.unsigned_refused, self.bad_signature_refused, self.replay_refused,
                self.unsigned_ignored)


NO_COUNTS = SigningCounters()
"""The counters of a codec without signing."""


class Signing:
    """One process's signing: the key, the timestamp clock and where it is kept. Each link
    gets a `LinkSigner` from `link(link_id)`; `close()` saves the last timestamp.

    With a `store`, the timestamp is saved at once (an unwritable file fails here, naming it),
    then every `save_interval_s` by a `TimestampSaver` thread (`background`; without it only
    `save()` and `close()` save), a failed save told to `on_save_failed` from that thread."""

    def __init__(self, key: bytes, *, store: TimestampFile | None = None,
                 key_file: Path | None = None, now_unix_s: Callable[[], float] = time.time,
                 save_interval_s: float = SAVE_INTERVAL_S, background: bool = True,
                 on_save_failed: Callable[[str], None] | None = None,
                 unsigned_ignored: Iterable[int] = UNSIGNED_IGNORED) -> None:
        if not isinstance(key, bytes | bytearray) or len(key) != KEY_BYTES:
            raise SigningError(f"a signing key is {KEY_BYTES} bytes")
        self.key = bytes(key)
        self.key_file = key_file
        self.store = store
        self.unsigned_ignored = frozenset(unsigned_ignored)
        self.clock = TimestampClock(store.load() if store is not None else None, now_unix_s)
        self.saver: TimestampSaver | None = None
        if store is not None:
            store.save(self.clock.current)  # a start is recorded at once
            self.saver = TimestampSaver(store, lambda: self.clock.last, save_interval_s,
                                        on_save_failed)
            if background:
                self.saver.start()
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
        """The next frame's timestamp: the clock only, never the file (the saver's job)."""
        return self.clock.next()

    def save(self) -> bool:
        """Keep the last timestamp used (or seen) for the next start, now; False if the save
        failed (told to `on_save_failed`; the file keeps its last good value)."""
        return True if self.saver is None else self.saver.save_now()

    def close(self) -> bool:
        """Stop the saver's thread and save the last timestamp, for the next start."""
        return True if self.saver is None else self.saver.close()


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
        self._unsigned_ignored = 0

    @property
    def counters(self) -> SigningCounters:
        return SigningCounters(self._refused[Verdict.UNSIGNED],
                               self._refused[Verdict.BAD_SIGNATURE],
                               self._refused[Verdict.REPLAYED], self._unsigned_ignored)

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
        says so). Counts what it drops: a refusal, or an `UNSIGNED_IGNORED` id ignored."""
        frame = bytes(msg.get_msgbuf())
        verdict = self.verdict(frame, msg.get_srcSystem(), msg.get_srcComponent())
        if verdict is Verdict.SIGNED:
            msg._signed = True
            msg._link_id = frame[-_BLOCK_LEN]
            return True
        msg._signed = False
        self.failures += 1
        self.last_failure = verdict
        if msg.get_msgId() in self.signing.unsigned_ignored:
            self._unsigned_ignored += 1
            return False  # no state from a frame without a valid signature, HEARTBEAT included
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
