"""The UDP links all three processes use: the URLs and addresses accepted, the receive buffer,
who the peer is (the last sender, or a held one), and sends to extra targets."""

from __future__ import annotations

import os
import select
import socket
import sys
import time
from pathlib import Path

import pytest

from wire.codec import Codec, decode_char_field, mavlink
from wire.links import (
    RECV_BUFFER_BYTES,
    LinkError,
    LinkSpec,
    UdpLink,
    open_udp_socket,
    parse_host_port,
    parse_link,
)


@pytest.mark.parametrize(("url", "spec"), [
    ("udpout:127.0.0.1:14550", LinkSpec("udpout", "127.0.0.1", 14550)),
    ("udpin:0.0.0.0:14540", LinkSpec("udpin", "0.0.0.0", 14540)),
    ("udpout::14550", LinkSpec("udpout", "127.0.0.1", 14550)),
])
def test_link_urls_in_mavproxys_form(url: str, spec: LinkSpec) -> None:
    assert parse_link(url) == spec


@pytest.mark.parametrize("url", ["tcp:127.0.0.1:5760", "udpout:127.0.0.1", "udpin:h:0",
                                 "udpout:h:65536", "udpout:h:port"])
def test_bad_link_urls_are_refused_naming_the_url(url: str) -> None:
    with pytest.raises(LinkError, match=url):
        parse_link(url)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux's socket(7) semantics")
def test_the_receive_buffer_is_as_large_as_the_kernel_allows() -> None:
    # socket(7): the kernel doubles the value set; SO_RCVBUF is capped by rmem_max, and
    # SO_RCVBUFFORCE (root, or CAP_NET_ADMIN) is not
    rmem_max = int(Path("/proc/sys/net/core/rmem_max").read_text())
    sock = open_udp_socket()
    try:
        got = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    finally:
        sock.close()
    if os.geteuid() == 0:
        assert got == 2 * RECV_BUFFER_BYTES
    else:
        assert got == 2 * min(RECV_BUFFER_BYTES, rmem_max)


# --- the link itself, over real loopback sockets ---------------------------------------------

def _datagram(codec: Codec, text: str) -> bytes:
    return codec.encode(mavlink.MAVLink_statustext_message(6, text.encode(), 0, 0))


def _receive_all(link: UdpLink, expected: int, timeout_s: float = 5.0) -> list:
    """Read until `expected` messages came (each datagram is on the loopback before we ask)."""
    got: list = []
    deadline = time.monotonic() + timeout_s
    while len(got) < expected and time.monotonic() < deadline:
        select.select([link.sock], [], [], deadline - time.monotonic())
        got += link.receive()
    return got


def _text(msg) -> str:
    return decode_char_field(msg.text)


def _sender() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def test_host_port_and_link_urls_share_one_parser() -> None:
    assert parse_host_port(":0", "--listen") == ("127.0.0.1", 0)  # 0: any free port
    assert parse_host_port("10.0.0.2:4560", "--sitl") == ("10.0.0.2", 4560)
    with pytest.raises(LinkError, match="--sitl must be HOST:PORT"):
        parse_host_port("localhost", "--sitl")
    with pytest.raises(LinkError, match=r"port 1\.\.65535"):
        parse_link("udpin:127.0.0.1:0")  # a link needs a real port


def test_udpin_link_answers_the_last_sender() -> None:
    link = UdpLink(LinkSpec("udpin", "127.0.0.1", 0), Codec(1, 1))
    a, b = _sender(), _sender()
    try:
        a.sendto(_datagram(Codec(255, 190), "from a"), link.address)
        assert [_text(m) for m in _receive_all(link, 1)] == ["from a"]
        assert link.peer == a.getsockname()
        b.sendto(_datagram(Codec(254, 190), "from b"), link.address)
        assert [_text(m) for m in _receive_all(link, 1)] == ["from b"]
        assert link.peer == b.getsockname()
    finally:
        for s in (a, b):
            s.close()
        link.close()


def test_a_held_peer_is_kept_until_it_falls_silent() -> None:
    """The SITL's rule: one autopilot at a time; another is refused (once reported) while the
    first was heard within the hold, and taken over after it has been silent that long."""
    clock = [100.0]
    adopted: list = []
    refused: list = []
    link = UdpLink(LinkSpec("udpin", "127.0.0.1", 0), Codec(1, 1), peer_hold_s=2.0,
                   now=lambda: clock[0], on_peer=adopted.append, on_refused=refused.append)
    first, second = _sender(), _sender()
    try:
        first.sendto(_datagram(Codec(1, 191), "first"), link.address)
        assert [_text(m) for m in _receive_all(link, 1)] == ["first"]
        assert adopted == [first.getsockname()]
        clock[0] += 1.9  # the first was heard 1.9 s ago: held
        for _ in range(2):
            second.sendto(_datagram(Codec(1, 192), "second"), link.address)
        first.sendto(_datagram(Codec(1, 191), "first again"), link.address)
        assert [_text(m) for m in _receive_all(link, 1)] == ["first again"]
        assert refused == [second.getsockname()]  # reported once, though it sent twice
        clock[0] += 2.0  # now the first has been silent for the whole hold
        second.sendto(_datagram(Codec(1, 192), "second"), link.address)
        assert [_text(m) for m in _receive_all(link, 1)] == ["second"]
        assert adopted == [first.getsockname(), second.getsockname()]
        assert link.peer == second.getsockname()
    finally:
        for s in (first, second):
            s.close()
        link.close()


def test_send_to_sends_one_frame_to_each_target_and_not_to_the_peer() -> None:
    link = UdpLink(LinkSpec("udpout", "127.0.0.1", 9), Codec(1, 1))  # peer: the discard port
    targets = [UdpLink(LinkSpec("udpin", "127.0.0.1", 0), Codec(255, 190)) for _ in range(2)]
    try:
        link.send_to(mavlink.MAVLink_statustext_message(6, b"truth", 0, 0),
                     [t.address for t in targets])
        got = [_receive_all(t, 1) for t in targets]
        assert [[_text(m) for m in g] for g in got] == [["truth"], ["truth"]]
        assert got[0][0].get_seq() == got[1][0].get_seq()  # one frame, one sequence number
    finally:
        for t in (link, *targets):
            t.close()


def test_junk_adopts_no_peer_and_a_stranger_cannot_take_a_udpout_link() -> None:
    vehicle = UdpLink(LinkSpec("udpin", "127.0.0.1", 0), Codec(1, 1))
    gcs, stranger = _sender(), _sender()
    try:
        gcs.sendto(_datagram(Codec(255, 190), "gcs"), vehicle.address)
        assert [_text(m) for m in _receive_all(vehicle, 1)] == ["gcs"]
        stranger.sendto(b"\xfd\xff", vehicle.address)  # no valid frame: no new peer
        stranger.sendto(bytes(range(256)) * 4, vehicle.address)
        select.select([vehicle.sock], [], [], 5.0)  # loopback queues both at sendto
        assert vehicle.receive() == []
        assert vehicle.peer == gcs.getsockname()
        gcs.sendto(_datagram(Codec(255, 190), "gcs again"), vehicle.address)
        assert [_text(m) for m in _receive_all(vehicle, 1)] == ["gcs again"]
        assert vehicle.peer == gcs.getsockname()

        out = UdpLink(LinkSpec("udpout", "localhost", gcs.getsockname()[1]), Codec(1, 1))
        try:
            assert out.peer == gcs.getsockname()  # resolved, as recvfrom names it
            stranger.sendto(_datagram(Codec(254, 190), "take over"), out.address)
            gcs.sendto(_datagram(Codec(255, 190), "reply"), out.address)
            assert [_text(m) for m in _receive_all(out, 1)] == ["reply"]
            assert out.peer == gcs.getsockname() and out.dropped_datagrams == 1
        finally:
            out.close()
    finally:
        for s in (gcs, stranger):
            s.close()
        vehicle.close()


@pytest.mark.parametrize("connected", [False, True])
def test_a_connected_udpout_link_keeps_its_buffer_for_its_peer(connected: bool) -> None:
    """A stranger's flood larger than the receive buffer, then one frame from the peer: an
    unconnected udpout link reads the flood (each datagram dropped, counted) and has lost the
    peer's frame to the full buffer; a connected one (the kernel delivers only the peer's
    datagrams) reads the peer's frame and nothing else."""
    buffer_bytes = 64 * 1024
    peer, stranger = _sender(), _sender()
    link = UdpLink(LinkSpec("udpout", "127.0.0.1", peer.getsockname()[1]), Codec(1, 1),
                   recv_buffer_bytes=buffer_bytes, connected=connected)
    try:
        frame = _datagram(Codec(254, 190), "peer")
        # each the size of the peer's frame, together 4 times what the kernel's buffer holds
        # (doubled, socket(7)) even without the overhead it counts per datagram
        n_flood = 4 * (2 * buffer_bytes) // len(frame)
        for _ in range(n_flood):
            stranger.sendto(bytes(len(frame)), link.address)  # loopback: queued or dropped
        peer.sendto(frame, link.address)
        got: list = []
        while select.select([link.sock], [], [], 0.0)[0]:
            got += link.receive()
        texts = [_text(m) for m in got]
        if connected:
            assert texts == ["peer"] and link.dropped_datagrams == 0
        else:
            assert texts == [] and 0 < link.dropped_datagrams < n_flood
    finally:
        link.close()
        for s in (peer, stranger):
            s.close()


def test_only_a_udpout_link_can_be_connected() -> None:
    with pytest.raises(LinkError, match="only a udpout link"):
        UdpLink(LinkSpec("udpin", "127.0.0.1", 0), Codec(1, 1), connected=True)


def test_queued_frames_share_datagrams_in_order_and_wait_no_longer_than_the_delay() -> None:
    """queue(): several frames to a datagram (at most BATCH_BYTES), sent in order, before
    anything sent directly to the same peer, and by flush() once BATCH_DELAY_S has passed."""
    from wire.links import BATCH_BYTES, BATCH_DELAY_S

    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(2.0)
    link = UdpLink(LinkSpec("udpout", "127.0.0.1", listener.getsockname()[1]), Codec(1, 1))
    reader = Codec(2, 1)
    try:
        texts = [mavlink.MAVLink_statustext_message(6, f"record {k}".encode(), 0, 0)
                 for k in range(40)]
        for k, msg in enumerate(texts[:3]):
            link.queue(msg, now_s=10.0 + 0.001 * k)
        assert link.flush_deadline() == pytest.approx(10.0 + BATCH_DELAY_S)
        link.flush(now_s=10.0 + BATCH_DELAY_S / 2)  # not yet
        link.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))  # flushes the queue
        first, _ = listener.recvfrom(65535)
        assert [decode_char_field(m.text) for m in reader.decode_datagram(first)] == [
            "record 0", "record 1", "record 2"]
        second, _ = listener.recvfrom(65535)
        assert [m.get_type() for m in reader.decode_datagram(second)] == ["HEARTBEAT"]
        for msg in texts[3:]:
            link.queue(msg, now_s=20.0)
        link.flush(now_s=20.0 + 2 * BATCH_DELAY_S)
        got: list[str] = []
        while len(got) < 37:
            data, _ = listener.recvfrom(65535)
            assert len(data) <= BATCH_BYTES
            got += [decode_char_field(m.text) for m in reader.decode_datagram(data)]
        assert got == [f"record {k}" for k in range(3, 40)]
        assert link.flush_deadline() == float("inf")
    finally:
        link.close()
        listener.close()


def test_spin_for_sees_a_waiting_datagram_and_gives_up_on_none() -> None:
    from wire.links import spin_for

    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b.bind(("127.0.0.1", 0))
    try:
        assert spin_for(b, 1e-4) is False  # nothing was sent
        a.sendto(b"x", b.getsockname())
        assert spin_for(b, 5.0) is True  # returns as soon as it is there
        assert b.recv(16) == b"x"
    finally:
        a.close()
        b.close()
