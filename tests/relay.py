"""A lossy UDP relay for the tests: it sits between a client (who sends first) and a server, and
drops, duplicates and reorders datagrams at random, with a seeded numpy Generator.

Each datagram meets one fate, drawn in arrival order: dropped (p `drop`), sent twice
(`duplicate`), held and sent after the next datagram of the same direction (`reorder`; one held
at a time, so a datagram drawn for reordering while another is held just passes), or passed. The
relay counts every fate per direction ("up": client to server, "down": server to client) and
decodes what it relays (wire.codec), so that it knows which per-step telemetry records
(wire.records.TELEMETRY, "QVTLM") reached the far side, and how many copies of each.
"""

from __future__ import annotations

import select
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from wire.codec import Codec
from wire.records import TELEMETRY

Address = tuple[str, int]
DIRECTIONS = ("up", "down")


@dataclass
class Counts:
    """What one direction of the relay did, datagram by datagram."""

    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    sent: int = 0  # datagrams that left the relay (a duplicate counts twice)


@dataclass
class Relayed:
    """One datagram's telemetry records, and how many copies of it reached the far side."""

    samples: list[dict[str, float]]
    copies: int = 0


@dataclass
class _Held:
    data: bytes
    record: Relayed | None
    sock: socket.socket
    to: Address


@dataclass
class _Direction:
    counts: Counts = field(default_factory=Counts)
    codec: Codec = field(default_factory=lambda: Codec(250, 250))
    held: _Held | None = None
    telemetry: list[Relayed] = field(default_factory=list)


class LossyRelay(threading.Thread):
    """Listens on `port` (127.0.0.1) for the client and relays to 127.0.0.1:`server_port` from
    a socket of its own, whose replies go back to the client's last address."""

    def __init__(self, server_port: int, seed: int, *, drop: float = 0.10,
                 duplicate: float = 0.05, reorder: float = 0.05,
                 duplicate_first_telemetry: int = 0) -> None:
        """`duplicate_first_telemetry`: so many datagrams with QVTLM records in each direction
        are duplicated whatever the draw (a short run may otherwise draw no duplicate at all)."""
        super().__init__(daemon=True, name=f"relay->{server_port}")
        if not 0.0 <= drop + duplicate + reorder <= 1.0:
            raise ValueError("the probabilities must add up to at most 1")
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.server: Address = ("127.0.0.1", server_port)
        self.client: Address | None = None
        self.rng = np.random.default_rng(seed)
        self.p = (drop, duplicate, reorder)
        self.forced_duplicates = duplicate_first_telemetry
        self.ways = {d: _Direction() for d in DIRECTIONS}
        self._stop_event = threading.Event()

    @property
    def port(self) -> int:
        return self.front.getsockname()[1]

    def counts(self, direction: str) -> Counts:
        return self.ways[direction].counts

    def telemetry(self, direction: str) -> list[Relayed]:
        """Every datagram with QVTLM records the relay got that way, in arrival order; read it
        after `stop()` (a datagram still held then never arrived: 0 copies)."""
        return self.ways[direction].telemetry

    def run(self) -> None:
        while not self._stop_event.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.front:
                    self.client = addr
                    self._relay("up", data, self.back, self.server)
                elif self.client is not None:
                    self._relay("down", data, self.front, self.client)

    def stop(self) -> None:
        self._stop_event.set()
        self.join(timeout=5.0)
        self.front.close()
        self.back.close()

    def __enter__(self) -> LossyRelay:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _relay(self, direction: str, data: bytes, sock: socket.socket, to: Address) -> None:
        way = self.ways[direction]
        way.counts.received += 1
        samples = [TELEMETRY.decode(m) for m in way.codec.decode_datagram(data)
                   if TELEMETRY.matches(m)]
        record = None
        if samples:
            record = Relayed(samples)
            way.telemetry.append(record)
        drop, duplicate, reorder = self.p
        u = self.rng.random()
        if record is not None and len(way.telemetry) <= self.forced_duplicates:
            u = drop  # within [drop, drop + duplicate): this one is duplicated
        if u < drop:
            way.counts.dropped += 1
        elif u < drop + duplicate:
            way.counts.duplicated += 1
            self._send(way, data, record, sock, to)
            self._send(way, data, record, sock, to)
        elif u < drop + duplicate + reorder and way.held is None:
            way.counts.reordered += 1
            way.held = _Held(data, record, sock, to)
            return
        else:
            self._send(way, data, record, sock, to)
        if way.held is not None:
            held, way.held = way.held, None
            self._send(way, held.data, held.record, held.sock, held.to)

    def _send(self, way: _Direction, data: bytes, record: Relayed | None, sock: socket.socket,
              to: Address) -> None:
        try:
            sock.sendto(data, to)
        except OSError:
            return  # nobody listening there (yet): as on a real link, the datagram is gone
        way.counts.sent += 1
        if record is not None:
            record.copies += 1


def lost_steps(relayed: list[Relayed], keep: Callable[[dict[str, float]], bool]) -> set[int]:
    """The steps of the samples that `keep` selects of which no copy got through."""
    arrived: dict[int, int] = {}
    for record in relayed:
        for sample in record.samples:
            if keep(sample):
                step = round(sample["step"])
                arrived[step] = arrived.get(step, 0) + record.copies
    return {step for step, copies in arrived.items() if copies == 0}
