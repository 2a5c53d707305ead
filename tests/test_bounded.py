"""Tables keyed by what a sender chooses stay bounded, the least recently heard dropped first
(wire.bounded and its users: a link's senders refused and said, the command handler's last
answers, the ground station's texts and refused senders); the fault log counts per kind and says
each cause once; float32 saturation where records are made, against IEEE 754's largest finite
binary32, (2 - 2^-23) 2^127."""

from __future__ import annotations

import socket
import struct
import time

import pytest

from autopilot.mavlink.commands import SENDERS_MAX, CommandHandler
from groundstation.statustext import HISTORY_MAX, OPEN_TEXTS_MAX, TextHistory, TextJoiner
from wire.bounded import RecentKeys, RecentMap
from wire.codec import Codec, mavlink, saturated_float32
from wire.faults import FaultLog
from wire.links import SENDERS_SAID_MAX, LinkSpec, UdpLink
from wire.records import TELEMETRY

FLOAT32_MAX = (2 - 2**-23) * 2.0**127


def test_recent_keys_drop_the_least_recently_seen_first() -> None:
    keys: RecentKeys[int] = RecentKeys(3)
    assert [keys.add(k) for k in (1, 2, 3)] == [True, True, True]
    assert keys.add(1) is False  # seen again: now the most recent
    assert keys.add(4) is True and list(keys) == [3, 1, 4] and keys.dropped == 1  # 2 went
    assert 2 not in keys and keys.add(2) is True  # forgotten: new again


def test_recent_map_keeps_its_bound_and_reading_refreshes() -> None:
    table: RecentMap[int, str] = RecentMap(2)
    table[1], table[2] = "a", "b"
    assert table.get(1) == "a"
    table[3] = "c"
    assert table.keys() == [1, 3] and len(table) == 2 and table.dropped == 1


def test_the_fault_log_counts_each_fault_and_says_each_cause_once() -> None:
    log = FaultLog()
    first = log.record("MSG", "SET_MODE from link 0", RuntimeError("boom"))
    assert first is not None and "RuntimeError: boom" in first and "ERR_MSG" in first
    assert log.record("MSG", "SET_MODE from link 0", RuntimeError("boom again")) is None
    assert log.record("MSG", "SET_MODE from link 0", KeyError("x")) is not None  # another cause
    assert log.record("TX", "DEBUG_FLOAT_ARRAY to link 1", "cannot pack") is not None
    assert log.counts["MSG"] == 3 and log.total == 4
    assert log.nonzero() == [("MSG", 3), ("TX", 1)]
    with pytest.raises(KeyError):
        log.record("NOPE", "x", "y")


def test_float32_saturation_is_at_ieee_754s_largest_finite_value() -> None:
    assert struct.unpack("<f", struct.pack("<f", FLOAT32_MAX))[0] == FLOAT32_MAX
    assert saturated_float32(1e39) == FLOAT32_MAX and saturated_float32(-1e39) == -FLOAT32_MAX
    assert saturated_float32(float("inf")) == float("inf")  # inf packs as it is
    assert saturated_float32(3.0) == 3.0
    record = TELEMETRY.message(0, {"step": 1, "dxi1_m": 1e39, "dxi2_m": -1e300})
    (decoded,) = Codec(1, 1).decode(Codec(1, 1).encode(record))
    assert decoded.data[TELEMETRY.index["dxi1_m"]] == FLOAT32_MAX
    assert decoded.data[TELEMETRY.index["dxi2_m"]] == -FLOAT32_MAX


def test_the_command_handlers_last_answers_are_bounded() -> None:
    handler = CommandHandler(1, 1, {})
    for sysid in range(1, SENDERS_MAX + 20):
        msg = mavlink.MAVLink_command_long_message(1, 1, 12345, 0, 0, 0, 0, 0, 0, 0, 0)
        (wire,) = Codec(1, 1).decode(Codec(sysid, 190).encode(msg))
        (ack,) = handler.handle(wire, 0.0)
        assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    assert len(handler._last) == SENDERS_MAX


def test_the_statustext_history_keeps_the_last_texts_and_counts_all() -> None:
    history = TextHistory()
    seen = HISTORY_MAX + 5
    history += [f"text {i}" for i in range(seen)]
    assert len(history) == seen  # every text counted
    assert next(iter(history)) == "text 5" and len(list(history)) == HISTORY_MAX
    assert history[seen - 2:] == [f"text {seen - 2}", f"text {seen - 1}"]
    assert history[0:3] == []  # forgotten


def test_open_chunked_texts_are_bounded() -> None:
    joiner, given = TextJoiner(), []
    for chunk_id in range(1, OPEN_TEXTS_MAX + 4):  # first chunks whose last never comes
        msg = mavlink.MAVLink_statustext_message(6, b"x" * 50, chunk_id, 0)
        given += joiner.add(msg)
    assert len(joiner._open) == OPEN_TEXTS_MAX
    assert [text for _, text in given] == ["x" * 50] * 3  # the oldest given as far as it came


def test_a_links_tables_of_senders_said_are_bounded_and_say_when_they_are_full() -> None:
    """More strangers than SENDERS_SAID_MAX, each sending to a held udpin link: each of the
    first is named once; then one line says the rest are counted, not named."""
    named, too_many = [], []
    link = UdpLink(LinkSpec("udpin", "127.0.0.1", 0), Codec(1, 1), peer_hold_s=3600.0,
                   on_refused=named.append, on_too_many=too_many.append)
    hb = Codec(255, 190).encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    socks = []
    try:
        peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        socks.append(peer)
        peer.sendto(hb, link.address)
        deadline = time.monotonic() + 60.0
        while link.peer is None:
            assert time.monotonic() < deadline
            link.receive()
        for _ in range(SENDERS_SAID_MAX + 10):
            stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(stranger)
            stranger.sendto(hb, link.address)
        while link.dropped_datagrams < SENDERS_SAID_MAX + 10:
            assert time.monotonic() < deadline, link.dropped_datagrams
            link.receive()
        assert len(named) == SENDERS_SAID_MAX and len(set(named)) == SENDERS_SAID_MAX
        assert len(too_many) == 1 and "counted, not named" in too_many[0]
        assert len(link._refused) == SENDERS_SAID_MAX
    finally:
        for sock in socks:
            sock.close()
        link.close()
