"""Garbage on every port of the real processes: the SITL's listen port, the autopilot's
ground-station link (from a stranger, and from the ground station's own socket, the only sender
a `udpout` link hears), the autopilot's SITL-side socket, and the port of a flying
`python -m groundstation run`. Random bytes, single bit flips and truncations of valid frames,
bad CRCs, well-framed MAVLink 2 frames of an id the dialect lacks, datagrams of sizes up to the
largest UDP payload (65,507 bytes), bursts of thousands, and the 2-byte `\\xfd\\xff` (a start
marker promising 255 bytes). Nothing may crash, stall, or be hijacked, and a lockstepped run
flooded from start to end must fly exactly the trajectory of an unflooded one."""

from __future__ import annotations

import json
import os
import random
import select
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import psutil
import pytest

from groundstation.client import GroundStationError, VehicleConnection
from groundstation.recording import read_recording
from tests.process_helpers import (
    read_port,
    read_stderr_until,
    spawned,
    start_autopilot,
    start_sitl,
)
from wire.codec import Codec, decode_char_field, mavlink

m = mavlink
MAX_UDP_PAYLOAD = 65_507  # 65,535 - 8 (UDP header) - 20 (IPv4 header)
REPLY_BOUND_S = 2.0  # a PARAM_REQUEST_READ answered within this while the flood runs
RESEND_S = 0.25
GCS_IDS = (255, 190)
STRANGER_IDS = (250, 190)
Address = tuple[str, int]


def x25_crc(data: bytes) -> int:
    """MAVLink's CRC-16/MCRF4XX (X.25), computed here from its definition."""
    crc = 0xFFFF
    for byte in data:
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def unknown_id_frame(seq: int, msg_id: int, payload: bytes) -> bytes:
    """A well-framed MAVLink 2 frame (start 0xFD, length, flags 0, seq, ids, 24-bit id, CRC)
    whose message id is not in the dialect (its CRC extra cannot be known: 0 is used)."""
    assert msg_id not in m.mavlink_map
    header = bytes([len(payload), 0, 0, seq & 0xFF, *GCS_IDS]) + msg_id.to_bytes(3, "little")
    crc = x25_crc(header + payload + b"\x00")
    return b"\xfd" + header + payload + crc.to_bytes(2, "little")


def valid_frames(ids: tuple[int, int]) -> list[bytes]:
    """Harmless requests, framed as a ground station frames them."""
    codec = Codec(*ids)
    msgs = [
        m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
        m.MAVLink_param_request_read_message(1, 1, b"CTRL_KV_X", -1),
        m.MAVLink_param_request_list_message(1, 1),
        m.MAVLink_mission_request_list_message(1, 1, 0),
        m.MAVLink_command_long_message(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0),
    ]
    return [codec.encode(msg) for msg in msgs * 4]


def garbage(rng: random.Random) -> dict[str, list[bytes]]:
    """Every kind of bad datagram, by kind. None of them is a valid frame: a single bit flip
    is always caught by the CRC-16 (or breaks the framing), truncation leaves a frame short."""
    good = valid_frames(GCS_IDS)

    def flipped(frame: bytes) -> bytes:
        out = bytearray(frame)
        bit = rng.randrange(8 * len(out))
        out[bit // 8] ^= 1 << (bit % 8)
        return bytes(out)

    unknown_ids = [i for i in range(1, 2**24) if i not in m.mavlink_map]
    sizes = [*range(0, 300), *range(300, MAX_UDP_PAYLOAD, 1009), MAX_UDP_PAYLOAD]
    return {
        "random bytes": [rng.randbytes(rng.randrange(1, 300)) for _ in range(300)],
        "bit flips": [flipped(rng.choice(good)) for _ in range(300)],
        "truncated": [f[: rng.randrange(1, len(f))] for f in good for _ in range(10)],
        "bad crc": [f[:-2] + bytes([f[-2] ^ 0x5A, f[-1]]) for f in good],
        "unknown id": [unknown_id_frame(k, rng.choice(unknown_ids), rng.randbytes(20))
                       for k in range(100)],
        "every size": [bytes([0xFD]) * n if n % 3 == 0 else rng.randbytes(n) for n in sizes],
        "fd ff": [b"\xfd\xff"] * 50,
    }


class Flood(threading.Thread):
    """Sends `datagrams` round and round from `sock` to `target` until stopped: bursts of
    `burst`, a short pause after each (so the kernel's receive buffer is not simply overrun),
    or none at all with pause_s = 0."""

    def __init__(self, sock: socket.socket, target: Address, datagrams: list[bytes],
                 burst: int = 500, pause_s: float = 0.002) -> None:
        super().__init__(daemon=True)
        self.sock, self.target, self.datagrams = sock, target, datagrams
        self.burst, self.pause_s = burst, pause_s
        self.stopping = threading.Event()
        self.sent = 0

    def run(self) -> None:
        k = 0
        while not self.stopping.is_set():
            for _ in range(self.burst):
                try:
                    self.sock.sendto(self.datagrams[k % len(self.datagrams)], self.target)
                except OSError:  # ENOBUFS or ECONNREFUSED: UDP drops it, the flood goes on
                    pass
                k += 1
            self.sent = k
            if self.pause_s:
                self.stopping.wait(self.pause_s)

    def stop(self) -> int:
        self.stopping.set()
        self.join(timeout=10)
        return self.sent


def udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def nothing_for(sock: socket.socket) -> bool:
    """True if no datagram is waiting on `sock`."""
    ready, _, _ = select.select([sock], [], [], 0)
    return not ready


def param_round_trip_s(conn: VehicleConnection) -> float:
    """Time from the first PARAM_REQUEST_READ to its PARAM_VALUE, resent every RESEND_S as a
    ground station does (a flood that fills the autopilot's receive buffer makes the kernel
    drop datagrams, requests too); fails past REPLY_BOUND_S."""
    start = time.monotonic()
    while True:
        conn.send(m.MAVLink_param_request_read_message(1, 1, b"CTRL_KP_X", -1))
        try:
            reply = conn.wait_for(lambda r: r.get_type() == "PARAM_VALUE"
                                  and decode_char_field(r.param_id) == "CTRL_KP_X", RESEND_S,
                                  "PARAM_VALUE CTRL_KP_X during the flood")
        except GroundStationError:
            if time.monotonic() - start > REPLY_BOUND_S:
                raise
            continue
        assert reply.param_value == 1.0  # the seed's QV k_p (eq. 50)
        return time.monotonic() - start


class Stack:
    """SITL + autopilot + one ground station, and the three addresses garbage is sent to."""

    def __init__(self, conn: VehicleConnection, sitl: Address, autopilot_sitl_side: Address,
                 autopilot_gcs_side: Address, autopilot: subprocess.Popen,
                 sitl_proc: subprocess.Popen) -> None:
        self.conn, self.sitl, self.autopilot_sitl_side = conn, sitl, autopilot_sitl_side
        self.autopilot_gcs_side, self.autopilot, self.sitl_proc = (
            autopilot_gcs_side, autopilot, sitl_proc)
        self.texts: list[str] = []
        conn.on_message(lambda r: self.texts.append(decode_char_field(r.text))
                        if r.get_type() == "STATUSTEXT" else None)


@pytest.fixture(scope="module")
def stack() -> Iterator[Stack]:
    conn = VehicleConnection(("127.0.0.1", 0))
    with spawned() as spawn:
        try:
            sitl, sitl_port = start_sitl(spawn)
            autopilot = start_autopilot(spawn, sitl_port, conn.port)
            side = int(read_stderr_until(sitl, rb"autopilot at 127\.0\.0\.1:(\d+)"))
            conn.wait_vehicle()
            assert conn.link.peer is not None
            yield Stack(conn, ("127.0.0.1", sitl_port), ("127.0.0.1", side), conn.link.peer,
                        autopilot, sitl)
            assert autopilot.poll() is None and sitl.poll() is None
        finally:
            conn.close()


TARGETS = ("sitl port, from a stranger", "autopilot gcs link, from a stranger",
           "autopilot gcs link, from the ground station's socket",
           "autopilot sitl side, from a stranger")


@pytest.mark.parametrize("target", TARGETS)
def test_garbage_neither_crashes_nor_stalls_nor_hijacks(stack: Stack, target: str) -> None:
    conn = stack.conn
    rng = random.Random(TARGETS.index(target))
    kinds = garbage(rng)
    stranger = udp_socket()
    try:
        to = {"sitl": stack.sitl, "gcs link": stack.autopilot_gcs_side,
              "sitl side": stack.autopilot_sitl_side}
        address = to["sitl side" if "sitl side" in target else
                     "sitl" if "sitl port" in target else "gcs link"]
        sender = conn.sock if "ground station's socket" in target else stranger
        datagrams = [d for kind in kinds.values() for d in kind]
        if sender is stranger:  # a stranger also tries valid requests: it must get no answer
            datagrams += valid_frames(STRANGER_IDS) * 20
        rng.shuffle(datagrams)
        texts_before = len(stack.texts)
        heartbeats: list[float] = []

        def listener(msg) -> None:
            if msg.get_type() == "HEARTBEAT":
                heartbeats.append(time.monotonic())

        conn.on_message(listener)
        flood = Flood(sender, address, datagrams)
        flood.start()
        started = time.monotonic()
        try:
            round_trips = [param_round_trip_s(conn) for _ in range(5)]
            # HEARTBEAT is 1 Hz: at least one within 1.5 s of flood
            conn.wait_for(lambda _: any(t > started for t in heartbeats), 3.0,
                          "a HEARTBEAT during the flood")
            while time.monotonic() - started < 1.5 or flood.sent < 3 * len(datagrams):
                conn.poll(0.05)
        finally:
            sent = flood.stop()
            conn.remove_listener(listener)
        assert sent >= 3 * len(datagrams)  # every kind went, three times over
        assert max(round_trips) < REPLY_BOUND_S
        assert stack.autopilot.poll() is None and stack.sitl_proc.poll() is None
        assert nothing_for(stranger)  # the stranger heard nothing, not even a HEARTBEAT
        # the SITL kept serving the autopilot: no failsafe, still STANDBY with SITL data
        assert not any(t.startswith("SITL lost") for t in stack.texts[texts_before:])
        assert conn.last_heartbeat.system_status == m.MAV_STATE_STANDBY
    finally:
        stranger.close()


def test_the_kernel_refuses_a_stranger_on_the_autopilots_sitl_side(stack: Stack) -> None:
    """The autopilot's SITL-side socket is connected to the SITL, so Linux delivers it nothing
    else: a stranger's datagram is answered with ICMP port unreachable, which a connected
    sender sees as ECONNREFUSED on its next call (a socket that took it would stay silent)."""
    stranger = udp_socket()
    try:
        stranger.connect(stack.autopilot_sitl_side)
        stranger.send(valid_frames(STRANGER_IDS)[0])
        stranger.settimeout(REPLY_BOUND_S)
        with pytest.raises(ConnectionRefusedError):
            stranger.recv(65535)
    finally:
        stranger.close()
    assert stack.autopilot.poll() is None and stack.sitl_proc.poll() is None


def named_int(conn: VehicleConnection, name: str, at_least: int | None = None,
              timeout_s: float = 5.0) -> int:
    """The next NAMED_VALUE_INT `name` (1 Hz), or the first that has reached `at_least`."""
    msg = conn.wait_for(lambda r: r.get_type() == "NAMED_VALUE_INT"
                        and decode_char_field(r.name) == name
                        and (at_least is None or r.value >= at_least), timeout_s, name)
    return int(msg.value)


def paced_send(conn: VehicleConnection, sock: socket.socket, target: Address,
               datagrams: list[bytes], burst: int = 25) -> None:
    """Bursts small enough that the kernel's receive buffer never overflows (what it drops
    would not be counted by anyone), with the ground station's socket read in between."""
    for k in range(0, len(datagrams), burst):
        for data in datagrams[k:k + burst]:
            sock.sendto(data, target)
        conn.poll(0.002)


def test_bad_frames_and_strangers_datagrams_are_counted(stack: Stack) -> None:
    """RX_BAD grows by one per bad-CRC datagram from the ground station's own socket, RX_DROP by
    one per datagram from a stranger (whatever it holds), exactly (the lead's counters)."""
    conn = stack.conn
    good = valid_frames(GCS_IDS)
    n_bad, n_dropped = 400, 300
    bad = [good[k % len(good)][:-1] + bytes([good[k % len(good)][-1] ^ 0xFF])
           for k in range(n_bad)]
    bad_before = named_int(conn, "RX_BAD")
    drop_before = named_int(conn, "RX_DROP")
    paced_send(conn, conn.sock, stack.autopilot_gcs_side, bad)
    assert named_int(conn, "RX_BAD", bad_before + n_bad) == bad_before + n_bad
    stranger = udp_socket()
    try:
        junk = [*valid_frames(STRANGER_IDS), b"\xfd\xff", b"", os.urandom(100)] * 100
        paced_send(conn, stranger, stack.autopilot_gcs_side, junk[:n_dropped])
        assert named_int(conn, "RX_DROP", drop_before + n_dropped) == drop_before + n_dropped
        sys_status = conn.wait_for(lambda r: r.get_type() == "SYS_STATUS", 5.0, "SYS_STATUS")
        assert sys_status.errors_count1 >= n_bad and sys_status.errors_count2 >= n_dropped
        # and nothing else was counted meanwhile
        assert named_int(conn, "RX_BAD") == bad_before + n_bad
        assert named_int(conn, "RX_DROP") == drop_before + n_dropped
    finally:
        stranger.close()


# --- a lockstepped run, flooded from start to end, against an unflooded one ----------------------

def fly_linear(out: Path, flood_everything: bool) -> tuple[dict, dict]:
    """`groundstation run linear` against SITL (--speed 0) and autopilot; with
    `flood_everything`, garbage from strangers on every port from before the autopilot starts
    until the ground station exits. Returns the summary and the flood's datagram counts."""
    rng = random.Random(7)
    datagrams = [d for kind in garbage(rng).values() for d in kind]
    rng.shuffle(datagrams)
    floods: dict[str, Flood] = {}
    sockets: list[socket.socket] = []

    def flood(name: str, target: Address) -> None:
        sock = udp_socket()
        sockets.append(sock)
        floods[name] = Flood(sock, target, datagrams, burst=100, pause_s=0.005)
        floods[name].start()

    try:
        with spawned() as spawn:
            sitl, sitl_port = start_sitl(spawn)
            gcs = spawn("groundstation", "run", "linear", "--out", str(out), "--json",
                        "--vehicle", "ropos", "--listen", "127.0.0.1:0", stdout=subprocess.PIPE)
            gcs_port = read_port(gcs)
            if flood_everything:
                flood("sitl", ("127.0.0.1", sitl_port))
                flood("groundstation", ("127.0.0.1", gcs_port))
            autopilot = start_autopilot(spawn, sitl_port, gcs_port, gcs_port)
            if flood_everything:
                side = int(read_stderr_until(sitl, rb"autopilot at 127\.0\.0\.1:(\d+)"))
                flood("autopilot sitl side", ("127.0.0.1", side))
                gcs_side = poll_gcs_side(autopilot.pid, side)
                flood("autopilot gcs link", ("127.0.0.1", gcs_side))
            stdout, err = gcs.communicate(timeout=120)
            assert gcs.returncode == 0, err
            assert autopilot.poll() is None and sitl.poll() is None
    finally:
        sent = {name: f.stop() for name, f in floods.items()}
        for sock in sockets:
            sock.close()
    return json.loads(stdout), sent


def poll_gcs_side(pid: int, sitl_side: int, timeout_s: float = 30.0) -> int:
    """The autopilot's ground-station socket: its bound UDP port that is not the SITL side."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ports = {c.laddr.port for c in psutil.Process(pid).net_connections(kind="udp")}
        if len(ports - {sitl_side}) == 1:
            return (ports - {sitl_side}).pop()
        time.sleep(0.01)  # a bounded poll for the child's sockets
    raise AssertionError(f"autopilot {pid}: no single ground-station socket")


def test_a_run_flooded_from_start_to_end_flies_the_same_trajectory(tmp_path: Path) -> None:
    quiet, _ = fly_linear(tmp_path / "quiet.rrd", flood_everything=False)
    flooded, sent = fly_linear(tmp_path / "flooded.rrd", flood_everything=True)
    assert set(sent) == {"sitl", "groundstation", "autopilot sitl side", "autopilot gcs link"}
    assert min(sent.values()) > 1000, sent  # the flood really ran, on every port
    assert quiet["steps"] == flooded["steps"] == 4000  # 120 s at 0.03 s (seed Sec. 4)
    a = read_recording(tmp_path / "quiet.rrd").scalars
    b = read_recording(tmp_path / "flooded.rrd").scalars
    assert set(a) == set(b)
    for path in a:  # the lockstep is deterministic: bit for bit the same run
        np.testing.assert_array_equal(a[path].step, b[path].step, err_msg=path)
        np.testing.assert_array_equal(a[path].values, b[path].values, err_msg=path)
    skip = {"wall_time_s", "rrd"}
    assert {k: v for k, v in quiet.items() if k not in skip} == {
        k: v for k, v in flooded.items() if k not in skip}


def test_the_sitls_counters_reach_its_truth_listener() -> None:
    """The SITL's link counters are visible over MAVLink (NAMED_VALUE_INT RX_BAD, as the
    autopilot's): bad-CRC datagrams sent to its port, before any autopilot, counted exactly."""
    listener = udp_socket()
    sender = udp_socket()
    n_bad = 50
    good = valid_frames(GCS_IDS)
    bad = [good[k % len(good)][:-1] + bytes([good[k % len(good)][-1] ^ 0xFF])
           for k in range(n_bad)]
    codec = Codec(255, 190)
    try:
        with spawned() as spawn:
            _, port = start_sitl(spawn, "--truth", f"127.0.0.1:{listener.getsockname()[1]}")
            for data in bad:
                sender.sendto(data, ("127.0.0.1", port))
            # the counters come once a second; this bound only stops a test whose SITL is gone
            deadline = time.monotonic() + 60.0
            seen: dict[str, int] = {}
            while seen.get("RX_BAD") != n_bad and time.monotonic() < deadline:
                if select.select([listener], [], [], 0.5)[0]:
                    for msg in codec.decode_datagram(listener.recv(65_535)):
                        if msg.get_type() == "NAMED_VALUE_INT":
                            seen[decode_char_field(msg.name)] = msg.value
    finally:
        listener.close()
        sender.close()
    assert seen["RX_BAD"] == n_bad
    assert seen["RX_DROP"] == 0 and seen["RX_SIGN"] == 0
