"""No state from an unsigned frame when signing is on, HEARTBEAT included, and the ground-station
failsafe's clock follows only the ground station the vehicle serves (SYSID_MYGCS, ArduPilot's,
default 255) and only frames that passed the link's checks. Frames go through the real codecs
(the node sans-IO), and a link through real sockets on 127.0.0.1."""

from __future__ import annotations

import secrets
import socket
import time

from groundstation.client import GCS_COMPONENT_ID, GCS_SYSTEM_ID, VehicleConnection
from groundstation.memory_link import InMemoryLink
from tests.mavlink_helpers import (
    ARDUSUB_MANUAL,
    GCS_IDS,
    VEHICLE_IDS,
    Harness,
    joined_statustexts,
    m,
)
from wire.codec import Codec
from wire.links import LinkSpec, UdpLink
from wire.signing import Signing, Verdict

KEY = secrets.token_bytes(32)
TMO_S = 1.0  # FS_GCS_TMO in these tests, the issue's


def gcs_heartbeat() -> object:
    return m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0,
                                       m.MAV_STATE_ACTIVE, 3)


class SignedVehicle:
    """A node behind a signing codec, as the autopilot's ground-station link is."""

    def __init__(self) -> None:
        self.h = Harness()
        self.rx = Codec(*VEHICLE_IDS, signing=Signing(KEY), link_id=1)
        self.h.observe(0)
        assert self.h.param_set("FS_SITL_TMO", 60.0)
        assert self.h.param_set("FS_GCS_TMO", TMO_S)
        assert self.h.set_mode(ARDUSUB_MANUAL).result == m.MAV_RESULT_ACCEPTED
        assert self.h.arm().result == m.MAV_RESULT_ACCEPTED

    def receive(self, frame: bytes, now_s: float) -> int:
        """The node takes what the codec hands on; how many messages that was."""
        msgs = self.rx.decode_datagram(frame)
        for msg in msgs:
            self.h.node.on_gcs_from(0, msg, now_s)
        return len(msgs)

    def lost_texts(self, now_s: float) -> list[str]:
        return [t for t in joined_statustexts(self.h.tick(now_s)) if "Ground station lost" in t]


def test_unsigned_heartbeats_do_not_keep_the_gcs_failsafe_quiet() -> None:
    """The issue's case: the signed station stops, unsigned HEARTBEATs go on from it (what a
    spoofer of its address sends): lost after FS_GCS_TMO all the same."""
    v = SignedVehicle()
    signed, unsigned = Codec(*GCS_IDS, signing=Signing(KEY)), Codec(*GCS_IDS)
    heard_s = 10.0
    assert v.receive(signed.encode(gcs_heartbeat()), heard_s) == 1
    for i in range(1, 40):  # 4 s of unsigned HEARTBEATs, ten a second
        t = heard_s + 0.1 * i
        assert v.receive(unsigned.encode(gcs_heartbeat()), t) == 0
        lost = v.lost_texts(t)
        if t < heard_s + TMO_S - 1e-9:
            assert lost == []
        elif lost:
            assert t <= heard_s + TMO_S + 0.1 + 1e-9  # at the first tick due after FS_GCS_TMO
            break
    else:
        raise AssertionError("the ground station was never lost")
    assert v.rx.stats.signing.unsigned_ignored >= 1 and v.rx.stats.signing.refused == 0


def test_signed_heartbeats_keep_it_quiet() -> None:
    v = SignedVehicle()
    signed = Codec(*GCS_IDS, signing=Signing(KEY))
    for i in range(40):
        t = 10.0 + 0.1 * i
        assert v.receive(signed.encode(gcs_heartbeat()), t) == 1
        assert v.lost_texts(t) == []


def test_only_sysid_mygcs_heartbeats_count() -> None:
    """ArduPilot's SYSID_MYGCS (default 255): another ground station's HEARTBEAT (system 254)
    is not this vehicle's ground station; once SYSID_MYGCS names it, it is."""
    h = Harness()
    h.observe(0)
    assert h.node.params["SYSID_MYGCS"] == 255
    assert h.param_set("FS_SITL_TMO", 60.0) and h.param_set("FS_GCS_TMO", TMO_S)
    assert h.set_mode(ARDUSUB_MANUAL).result == m.MAV_RESULT_ACCEPTED
    assert h.arm().result == m.MAV_RESULT_ACCEPTED
    h.now = 10.0
    h.gcs(gcs_heartbeat())  # ours, system 255
    other = Codec(254, 190)
    for i in range(1, 15):
        h.now = 10.0 + 0.1 * i
        (msg,) = h.vehicle_rx.decode(other.encode(gcs_heartbeat()))
        h.node.on_gcs_from(0, msg, h.now)
        h.tick(h.now)
    assert h.node.gcs.lost  # 254's HEARTBEATs did not count
    assert h.param_set("SYSID_MYGCS", 254.0)
    (msg,) = h.vehicle_rx.decode(other.encode(gcs_heartbeat()))
    h.node.on_gcs_from(0, msg, h.now)
    assert not h.node.gcs.lost


def test_an_unsigned_heartbeat_changes_nothing_in_a_signed_ground_station() -> None:
    """A HEARTBEAT POWEROFF from the vehicle's address, unsigned: the ground station neither
    stops nor counts the vehicle heard."""
    vehicle_tx = Codec(1, 1, signing=Signing(KEY))
    link = InMemoryLink(Codec(GCS_SYSTEM_ID, GCS_COMPONENT_ID, signing=Signing(KEY)))
    conn = VehicleConnection(link=link, extra_links={})
    try:
        link.deliver(vehicle_tx.encode(m.MAVLink_heartbeat_message(
            m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, m.MAV_STATE_STANDBY, 3)))
        conn.wait_vehicle(timeout_s=60.0)
        heard_s = conn.heard_s
        link.deliver(Codec(1, 1).encode(m.MAVLink_heartbeat_message(
            m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, m.MAV_STATE_POWEROFF, 3)))
        assert conn.poll(0.0) == []
        assert conn.last_heartbeat.system_status == m.MAV_STATE_STANDBY
        assert conn.heard_s == heard_s
    finally:
        conn.close()


def _wait(condition, what: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, what


def test_a_signed_link_hands_on_only_its_peers_signed_frames() -> None:
    """A udpin link with signing (the SITL's, a ground station's): its peer's signed frames
    come through; a stranger's unsigned HEARTBEATs are counted (not as refusals), said once,
    and handed to no one; the peer stays."""
    said: list[tuple[tuple[str, int], Verdict]] = []
    link = UdpLink(LinkSpec("udpin", "127.0.0.1", 0), Codec(*VEHICLE_IDS, signing=Signing(KEY)),
                   peer_hold_s=2.0, on_signing_refused=lambda a, v: said.append((a, v)))
    peer, stranger = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    try:
        for sock in (peer, stranger):
            sock.bind(("127.0.0.1", 0))
        peer.sendto(Codec(*GCS_IDS, signing=Signing(KEY)).encode(gcs_heartbeat()), link.address)
        got: list = []
        _wait(lambda: got.extend(link.receive()) or got, "the peer's HEARTBEAT")
        assert link.peer == peer.getsockname()
        plain = Codec(*GCS_IDS)
        for _ in range(5):
            stranger.sendto(plain.encode(gcs_heartbeat()), link.address)
        # the peer is held: the stranger is dropped before decoding, counted as such
        _wait(lambda: link.receive() == [] and link.dropped_datagrams >= 5, "5 datagrams")
        assert link.peer == peer.getsockname()
        peer.sendto(plain.encode(gcs_heartbeat()), link.address)  # the peer's own, unsigned
        _wait(lambda: link.receive() == [] and link.codec.stats.signing.unsigned_ignored >= 1,
              "the peer's unsigned HEARTBEAT")
        assert said == []  # a peer without the key sending a HEARTBEAT is no attack
    finally:
        peer.close()
        stranger.close()
        link.close()
