"""UDP links in MAVProxy's URL spelling, the thin I/O shell around the sans-IO protocol code.

`udpout:HOST:PORT` sends to a listening peer and keeps it: datagrams from anyone else are dropped
(and counted), or, with `connected`, refused by the kernel before they take any room in the
socket's buffer (the autopilot's SITL link: a stranger's flood must never crowd out a state).
`udpin:HOST:PORT` listens and answers its peer: the last sender of a valid frame (junk adopts no
one), or, given `peer_hold_s`, the one it has until that peer has been silent so
long (the SITL serves one autopilot at a time this way). Each datagram is parsed on its own.
Each link owns its socket and its MAVLink codec; all three processes use it.

`receive` hands on only frames that passed the link's checks: from its peer (a udpin link's
adopted one, a udpout link's own), and, with signing on, validly signed (the codec drops the
rest). So whatever a process does with what it receives (a failsafe's clock, a peer's state)
follows the peer it serves, never a stranger or a frame without the key.
The tables of senders refused and said are bounded (`wire.bounded`, SENDERS_SAID_MAX each):
once one has had to forget a sender, new senders are counted but no longer named.
"""

from __future__ import annotations

import select
import socket
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields

from wire.bounded import RecentKeys
from wire.codec import Codec, MavlinkMessage
from wire.errors import LinkError
from wire.signing import Verdict

RECV_BUFFER_BYTES = 8 * 1024 * 1024  # a burst of per-step telemetry while the reader is busy
COMMAND_BUFFER_BYTES = 256 * 1024  # a link that takes commands: a flood queues less ahead of one
BATCH_BYTES = 1400  # a queued datagram at most: within one Ethernet frame, never fragmented
BATCH_DELAY_S = 0.005  # the longest a queued frame waits for others
DEFAULT_HOST = "127.0.0.1"
SENDERS_SAID_MAX = 64  # senders (or sender and kind) remembered as said, least recent dropped
Address = tuple[str, int]

# Linux's SO_RCVBUFFORCE (asm-generic/socket.h), which Python's socket module does not export
SO_RCVBUFFORCE: int | None = getattr(socket, "SO_RCVBUFFORCE",
                                     33 if sys.platform.startswith("linux") else None)


@dataclass(frozen=True)
class LinkSpec:
    mode: str  # "udpout" or "udpin"
    host: str
    port: int

    @property
    def url(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


@dataclass(frozen=True)
class RxCounters:
    """What links have received and thrown away since they opened (summed with `+`)."""

    frames: int = 0  # good frames decoded
    bad_frames: int = 0  # runs of garbage bytes, frames with a bad CRC or length, unknown ids
    bad_datagrams: int = 0  # datagrams that held anything but good frames
    dropped_datagrams: int = 0  # from senders that are not, and may not become, the peer
    signing_refused: int = 0  # frames unsigned, wrongly signed or replayed (signing on)

    def __add__(self, other: RxCounters) -> RxCounters:
        return RxCounters(*(getattr(self, f.name) + getattr(other, f.name)
                            for f in fields(self)))


def rx_counters(links: Iterable[UdpLink]) -> RxCounters:
    total = RxCounters()
    for link in links:
        total += link.counters
    return total


def parse_host_port(text: str, what: str, *, any_port: bool = True) -> Address:
    """`HOST:PORT` (an empty host is 127.0.0.1); port 0, "any free one", only with `any_port`."""
    host, sep, port = text.rpartition(":")
    lowest = 0 if any_port else 1
    if not sep or not port.isdigit() or not lowest <= int(port) < 65536:
        free = " (port 0: any free)" if any_port else f", port {lowest}..65535"
        raise LinkError(f"{what} must be HOST:PORT{free}, got {text!r}")
    return host or DEFAULT_HOST, int(port)


def parse_link(url: str) -> LinkSpec:
    mode, _, rest = url.partition(":")
    if mode not in ("udpout", "udpin") or ":" not in rest:
        raise LinkError(f"link must be udpout:HOST:PORT or udpin:HOST:PORT, got {url!r}")
    return LinkSpec(mode, *parse_host_port(rest, f"link {url!r}", any_port=False))


def open_udp_socket(bind: Address = (DEFAULT_HOST, 0),
                    recv_buffer_bytes: int = RECV_BUFFER_BYTES) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # Room for a burst of per-step telemetry while the reader is busy (as root, past rmem_max).
    for opt in (SO_RCVBUFFORCE, socket.SO_RCVBUF):
        if opt is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, recv_buffer_bytes)
            break
        except OSError:
            continue
    try:
        sock.bind(bind)
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    return sock


def spin_for(sock: socket.socket, seconds: float) -> bool:
    """Poll `sock` without sleeping for up to `seconds`; True as soon as a datagram waits. Two
    processes in lockstep wake each other every step, and waking a sleeping process costs more
    than a short poll when the answer is a few tens of microseconds away."""
    end = time.perf_counter() + seconds
    while True:
        if select.select((sock,), (), (), 0.0)[0]:
            return True
        if time.perf_counter() >= end:
            return False


class UdpLink:
    """One socket, one codec, one peer. `receive` takes every waiting datagram (never blocks).

    `now` is the clock the peer hold is measured in (`time.monotonic` by default); `on_peer`
    is called with a newly adopted peer before `receive` returns its messages, `on_refused` once
    per sender refused while the peer is held. `dropped_datagrams` counts datagrams from senders
    that are not (and may not become) the peer. A sender is heard (and may become the peer) only
    on a frame `adopt` approves (any, by default) and, with signing on in the codec, only on a
    validly signed one; `on_signing_refused` is called once per sender and kind (unsigned, badly
    signed, replayed) of frame that was refused, or ignored unsigned (a HEARTBEAT) from a
    sender that is not its peer. Once either table of senders said has had to forget one
    (SENDERS_SAID_MAX), new ones are no longer named: `on_too_many` is told so, once.

    A `connected` udpout link connect()s its socket to the peer: Linux then delivers it only
    the peer's datagrams, so a stranger's are neither queued nor counted, and a peer that is
    not (yet) listening costs one failed receive (ECONNREFUSED), taken like any other.
    """

    def __init__(
        self,
        spec: LinkSpec,
        codec: Codec,
        *,
        peer_hold_s: float = 0.0,
        now: Callable[[], float] | None = None,
        on_peer: Callable[[Address], None] | None = None,
        on_refused: Callable[[Address], None] | None = None,
        adopt: Callable[[MavlinkMessage], bool] | None = None,
        recv_buffer_bytes: int = RECV_BUFFER_BYTES,
        on_signing_refused: Callable[[Address, Verdict], None] | None = None,
        on_too_many: Callable[[str], None] | None = None,
        connected: bool = False,
    ) -> None:
        if connected and spec.mode != "udpout":
            raise LinkError(f"link {spec.url}: only a udpout link can be connected to its peer")
        self.spec = spec
        self.codec = codec
        self.peer_hold_s = peer_hold_s
        self._now = now
        self._on_peer = on_peer
        self._on_refused = on_refused
        self._refused: RecentKeys[Address] = RecentKeys(SENDERS_SAID_MAX)
        self._adopt = adopt
        self._on_signing_refused = on_signing_refused
        self._signing_said: RecentKeys[tuple[Address, Verdict]] = RecentKeys(SENDERS_SAID_MAX)
        self._on_too_many = on_too_many
        self._too_many_said = False
        self._peer_heard_s = -float("inf")
        self._batches: dict[Address, tuple[list[bytes], int, float]] = {}  # queued frames
        self.dropped_datagrams = 0
        if spec.mode == "udpin":
            self.sock = open_udp_socket((spec.host, spec.port), recv_buffer_bytes)
            self.peer: Address | None = None
        else:
            try:  # as recvfrom will name it, so that its replies are recognised
                host = socket.gethostbyname(spec.host)
            except OSError as exc:
                raise LinkError(f"link {spec.url}: cannot resolve {spec.host!r}") from exc
            # loopback peers are reached from loopback; any other from every interface
            local = host if host.startswith("127.") else "0.0.0.0"
            self.sock = open_udp_socket((local, 0), recv_buffer_bytes)
            self.peer = (host, spec.port)
            if connected:
                self.sock.connect(self.peer)

    @property
    def address(self) -> Address:
        """Where this link's socket is bound."""
        host, port = self.sock.getsockname()[:2]
        return host, port

    @property
    def counters(self) -> RxCounters:
        stats = self.codec.stats
        return RxCounters(stats.messages_decoded, stats.bad_frames_dropped + stats.unknown_dropped,
                          stats.bad_datagrams, self.dropped_datagrams, stats.signing.refused)

    def send(self, msg: MavlinkMessage) -> None:
        if self.peer is not None:
            self._flush_to(self.peer)  # what was queued for the peer goes first, in order
            self._sendto(self.codec.encode(msg), self.peer)

    def send_to(self, msg: MavlinkMessage, targets: Iterable[Address]) -> None:
        """One frame (one sequence number) to each of `targets`, not to the peer."""
        frame = self.codec.encode(msg)
        for target in targets:
            self._flush_to(target)
            self._sendto(frame, target)

    def queue(self, msg: MavlinkMessage, now_s: float) -> None:
        """Send `msg` to the peer in a datagram with the next ones (per-step records): several
        frames in one datagram, as MAVLink over UDP allows, cost one system call instead of
        several. The datagram leaves when it holds BATCH_BYTES, when anything else is sent to
        the same address, or at `flush(now)` once the oldest frame has waited BATCH_DELAY_S."""
        if self.peer is not None:
            self.queue_to(msg, (self.peer,), now_s)

    def queue_to(self, msg: MavlinkMessage, targets: Iterable[Address], now_s: float) -> None:
        frame = self.codec.encode(msg)
        for target in targets:
            pending = self._batches.get(target)
            if pending is None:
                self._batches[target] = ([frame], len(frame), now_s)
                continue
            frames, size, since_s = pending
            if size + len(frame) > BATCH_BYTES:
                self._flush_to(target)
                self._batches[target] = ([frame], len(frame), now_s)
            else:
                frames.append(frame)
                self._batches[target] = (frames, size + len(frame), since_s)

    def flush(self, now_s: float | None = None) -> None:
        """Send the queued datagrams that have waited BATCH_DELAY_S (all of them: `now_s` None)."""
        for target, (_, _, since_s) in list(self._batches.items()):
            if now_s is None or now_s - since_s >= BATCH_DELAY_S:
                self._flush_to(target)

    def flush_deadline(self) -> float:
        """When `flush` next has something to send (inf: nothing queued)."""
        return min((since_s + BATCH_DELAY_S for _, _, since_s in self._batches.values()),
                   default=float("inf"))

    def _flush_to(self, target: Address) -> None:
        pending = self._batches.pop(target, None)
        if pending is not None:
            self._sendto(b"".join(pending[0]), target)

    def _sendto(self, frame: bytes, addr: Address) -> None:
        try:
            self.sock.sendto(frame, addr)
        except OSError:
            pass  # nobody listening (ECONNREFUSED from an earlier datagram): UDP drops it

    def receive(self, max_datagrams: int | None = None) -> list[MavlinkMessage]:
        """The messages of the datagrams waiting, at most `max_datagrams` of them (the rest wait
        for the next call, so a flood on one link cannot starve another)."""
        msgs: list[MavlinkMessage] = []
        budget = -1 if max_datagrams is None else max_datagrams
        while budget != 0:
            budget -= 1
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return msgs
            except OSError:
                continue
            if not self._may_hear(addr):
                self.dropped_datagrams += 1
                continue
            signer = self.codec.signer
            failures, refusals = (0, 0) if signer is None else (signer.failures, signer.refusals)
            got = self.codec.decode_datagram(data)
            adopts = bool(got) and self._adopts(got)
            # said: a frame refused, or one ignored unsigned (a HEARTBEAT) from a non-peer
            if signer is not None and signer.failures != failures and (
                    signer.refusals != refusals or not (adopts or addr == self.peer)):
                self._signing_refused(addr, signer.last_failure)
            if not got:
                continue
            if not (adopts or addr == self.peer):
                self.dropped_datagrams += 1  # valid, but from a sender that is not the peer
                continue
            if adopts:
                self._heard(addr)
            msgs += got
        return msgs

    def _may_hear(self, addr: Address) -> bool:
        if self.spec.mode == "udpout":
            return addr == self.peer
        if addr == self.peer or self.peer is None or self.peer_hold_s <= 0.0:
            return True
        if self._clock() - self._peer_heard_s >= self.peer_hold_s:
            return True
        if self._newly_said(self._refused, addr) and self._on_refused is not None:
            self._on_refused(addr)
        return False

    def _newly_said(self, table: RecentKeys, key: object) -> bool:
        """Note `key` in `table`; True if it is to be said: new, and no sender forgotten yet."""
        full_before = table.dropped > 0
        if not table.add(key):
            return False
        if not full_before and table.dropped == 0:
            return True
        if not self._too_many_said:
            self._too_many_said = True
            if self._on_too_many is not None:
                self._on_too_many(f"more than {SENDERS_SAID_MAX} senders refused on "
                                  f"{self.spec.url}: further ones are counted, not named")
        return False

    def _adopts(self, msgs: list[MavlinkMessage]) -> bool:
        """One of a datagram's messages makes its sender heard (see the class)."""
        signed = self.codec.signer is not None
        return any((not signed or m.get_signed()) and (self._adopt is None or self._adopt(m))
                   for m in msgs)

    def _signing_refused(self, addr: Address, verdict: Verdict | None) -> None:
        if verdict is None or not self._newly_said(self._signing_said, (addr, verdict)):
            return
        if self._on_signing_refused is not None:
            self._on_signing_refused(addr, verdict)

    def _heard(self, addr: Address) -> None:
        """A valid frame came from `addr`, which may be heard: it is (now) the peer."""
        self._peer_heard_s = self._clock()
        if addr != self.peer:
            self.peer = addr
            if self._on_peer is not None:
                self._on_peer(addr)

    def _clock(self) -> float:
        return (self._now or time.monotonic)()

    def close(self) -> None:
        self.flush()
        self.sock.close()
