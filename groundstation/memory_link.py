"""A link with no network behind it, for a `VehicleConnection` under test (httpx's
MockTransport): the frames are real, encoded and decoded by the link's codec, but they go to
a function and come from `deliver`.

`answer(datagram)` is called with every frame sent, and whoever plays the vehicle hands its own
datagrams to `deliver`; `receive` decodes those waiting. Its `sock` is one end of a local socket
pair that is readable while datagrams wait, so the connection's select() waits on it as on a
UDP socket.
"""

from __future__ import annotations

import socket
from collections import deque
from collections.abc import Callable

from wire.codec import Codec, MavlinkMessage
from wire.links import RxCounters

MEMORY_PEER = ("memory", 0)


class InMemoryLink:
    """One endpoint's link to a peer in the same process (see the module's docstring)."""

    def __init__(self, codec: Codec, answer: Callable[[bytes], None] | None = None) -> None:
        self.codec = codec
        self.answer = answer
        self.peer: tuple[str, int] | None = None  # the peer once it has been heard
        self._inbox: deque[bytes] = deque()
        self.sock, self._bell = socket.socketpair()
        self.sock.setblocking(False)
        self._bell.setblocking(False)

    @property
    def counters(self) -> RxCounters:
        stats = self.codec.stats
        return RxCounters(stats.messages_decoded, stats.bad_frames_dropped + stats.unknown_dropped,
                          stats.bad_datagrams, 0, stats.signing.refused)

    def send(self, msg: MavlinkMessage) -> None:
        frame = self.codec.encode(msg)
        if self.answer is not None:
            self.answer(frame)

    def deliver(self, datagram: bytes) -> None:
        """A datagram from the peer, to be received."""
        self._inbox.append(datagram)
        try:
            self._bell.send(b"\0")
        except BlockingIOError:
            pass  # rung already: one byte waiting is all select() needs

    def receive(self, max_datagrams: int | None = None) -> list[MavlinkMessage]:
        """The messages of the datagrams delivered, at most `max_datagrams` of them (the rest
        wait, and the bell rings again for them), as `wire.links.UdpLink.receive`."""
        try:
            while self.sock.recv(4096):
                pass
        except BlockingIOError:
            pass  # the bell is drained; the inbox holds what it rang for
        msgs: list[MavlinkMessage] = []
        budget = len(self._inbox) if max_datagrams is None else max_datagrams
        while self._inbox and budget > 0:
            msgs += self.codec.decode_datagram(self._inbox.popleft())
            budget -= 1
        if self._inbox:
            try:
                self._bell.send(b"\0")
            except BlockingIOError:
                pass  # rung already
        if msgs:
            self.peer = MEMORY_PEER
        return msgs

    def close(self) -> None:
        self.sock.close()
        self._bell.close()
