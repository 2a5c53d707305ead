"""MAVProxy, the stock ground station, driven through its real interactive console (pexpect)
against the real `python -m sitl` and `python -m autopilot` on free loopback ports.

MAVProxy listens (`--master=udpin:127.0.0.1:PORT`), the autopilot sends there
(`--gcs udpout:127.0.0.1:PORT`). What MAVProxy prints is read from its console; what crossed the
link is read back from the telemetry log it writes (`--logfile`, a tlog) with pymavlink. The
expected values come from the mission file written here, the MAVLink definitions (MAV_CMD,
MAV_FRAME, MAV_MISSION_RESULT, MISSION_STATE) and the ArduSub mode numbers.
"""

from __future__ import annotations

import math
import re
import socket
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pexpect
import pytest
from pymavlink import mavutil

from tests.mavlink_helpers import ARDUSUB_AUTO, metres_per_degree
from tests.process_helpers import spawned, start_autopilot, start_sitl
from wire.codec import mavlink

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
m = mavlink  # the project's pymavlink dialect (MAVLink 2, common) for the constants
ORIGIN = (36.8, -121.9)  # the autopilot's default --origin (docs/usage.md)
CONSOLE_TIMEOUT_S = 30.0

# The mission file: home, a speed, then four waypoints on a 20 m square 10..30 m north of home,
# in MAV_FRAME_GLOBAL_RELATIVE_ALT (3). Columns of QGC WPL 110: index, current, frame, command,
# param1-4, lat, lon, alt, autocontinue.
# 1 m/s: ROPOS, starting some 11 m from the first corner, comes within the default 2 m
# acceptance radius of every corner (at 2 m/s it lags the square by more and misses them)
SPEED_M_S = 1.0
SQUARE_NE_M = [(10.0, 0.0), (30.0, 0.0), (30.0, 20.0), (10.0, 20.0)]


def _latlon(north_m: float, east_m: float) -> tuple[float, float]:
    """A point north/east of the origin, rounded to the degE7 grid MAVLink carries."""
    per_deg_n, per_deg_e = metres_per_degree(ORIGIN[0])
    return (round(ORIGIN[0] + north_m / per_deg_n, 7), round(ORIGIN[1] + east_m / per_deg_e, 7))


@dataclass(frozen=True)
class Row:
    frame: int
    command: int
    params: tuple[float, float, float, float]
    lat: float
    lon: float
    alt: float = 0.0


ROWS = [
    Row(m.MAV_FRAME_GLOBAL, m.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0), *ORIGIN),
    Row(m.MAV_FRAME_MISSION, m.MAV_CMD_DO_CHANGE_SPEED, (1, SPEED_M_S, -1, 0), 0.0, 0.0),
    *(Row(m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0), *_latlon(n, e))
      for n, e in SQUARE_NE_M),
]
WAYPOINT_SEQS = [i for i, r in enumerate(ROWS) if i > 0 and r.command == m.MAV_CMD_NAV_WAYPOINT]


def write_wpl(path: Path) -> None:
    lines = ["QGC WPL 110"]
    for i, r in enumerate(ROWS):
        lines.append("\t".join(str(v) for v in (
            i, 0, r.frame, r.command, *r.params, f"{r.lat:.7f}", f"{r.lon:.7f}", r.alt, 1)))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def poll(condition: Callable[[], object], timeout_s: float, what: str) -> object:
    """Poll `condition` until it returns something truthy, or fail after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


class Console:
    """MAVProxy's interactive console; every byte it printed is kept in `seen`."""

    def __init__(self, child: pexpect.spawn) -> None:
        self.child = child

    def send(self, line: str) -> None:
        self.child.sendline(line)

    def expect(self, pattern: str, timeout_s: float = CONSOLE_TIMEOUT_S) -> re.Match:
        try:
            self.child.expect(pattern, timeout=timeout_s)
        except pexpect.TIMEOUT as exc:
            tail = (self.child.before or "")[-2000:]
            raise AssertionError(
                f"MAVProxy never printed {pattern!r}; last output:\n{tail}") from exc
        return self.child.match

    def run(self, line: str, pattern: str, timeout_s: float = CONSOLE_TIMEOUT_S) -> re.Match:
        self.send(line)
        return self.expect(pattern, timeout_s)


MISSION_WALL_S = 60.0  # a bound on flying the square (3 legs of 20 m at SPEED_M_S)


def fly_with_mavproxy(console: Console, mission_file: Path,
                      in_flight: Callable[[Console], None] | None = None) -> None:
    """What a user types to fly a mission in MAVProxy, from the vehicle's detection to the
    disarm after "Mission complete"; `in_flight` runs once the vehicle flies AUTO."""
    console.expect(r"Detected vehicle 1:1 on link 0")
    console.expect(r"Received \d+ parameters", timeout_s=60)
    console.send(f"wp load {mission_file}")
    console.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
    console.run("arm throttle", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
    console.run("mode AUTO", r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
    if in_flight is not None:
        in_flight(console)
    console.expect(r"Mission complete", timeout_s=MISSION_WALL_S)
    console.run("disarm", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")


def tlog_messages(path: Path, types: list[str]) -> list:
    """The vehicle's (1, 1) messages of `types` in MAVProxy's telemetry log so far, in order
    (the log also holds what MAVProxy sent)."""
    if not path.exists():
        return []
    log = mavutil.mavlink_connection(str(path))
    out = []
    try:
        while (msg := log.recv_match(type=types)) is not None:
            if (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1):
                out.append(msg)
    finally:
        log.close()
    return out


@dataclass
class Session:
    console: Console
    tlog: Path
    mission_file: Path
    logdir: Path


@pytest.fixture(scope="module")
def mavproxy(tmp_path_factory) -> Iterator[Session]:
    tmp = tmp_path_factory.mktemp("mavproxy")
    mission_file = tmp / "square.txt"
    write_wpl(mission_file)
    tlog = tmp / "mav.tlog"
    port = free_udp_port()
    with spawned() as spawn:
        _, sitl_port = start_sitl(spawn)
        child = pexpect.spawn(
            str(MAVPROXY),
            [f"--master=udpin:127.0.0.1:{port}", f"--logfile={tlog}", f"--state-basedir={tmp}"],
            cwd=str(tmp), encoding="utf-8", codec_errors="replace", timeout=CONSOLE_TIMEOUT_S,
            env={"PATH": str(MAVPROXY.parent) + ":/usr/bin:/bin", "HOME": str(tmp),
                 "TERM": "dumb"},
        )
        child.logfile_read = (tmp / "console.txt").open("w", encoding="utf-8")
        console = Console(child)
        try:
            console.expect("Waiting for heartbeat")  # its socket is bound
            start_autopilot(spawn, sitl_port, port)
            console.expect(r"Detected vehicle 1:1 on link 0")
            # MAVProxy tries MAVFTP first, then falls back to PARAM_REQUEST_LIST
            console.expect(r"Received \d+ parameters", timeout_s=60)
            yield Session(console, tlog, mission_file, tmp)
        finally:
            child.terminate(force=True)
            child.close()
            child.logfile_read.close()


def test_connects_as_ardusub_in_manual(mavproxy: Session) -> None:
    beats = poll(lambda: tlog_messages(mavproxy.tlog, ["HEARTBEAT"]), 10, "a logged HEARTBEAT")
    hb = beats[-1]
    assert (hb.type, hb.autopilot) == (m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA)
    # MAVProxy names the mode from ArduSub's table: MANUAL is 19
    assert hb.custom_mode == 19
    mavproxy.console.run("status HEARTBEAT", r"custom_mode : 19")


def test_param_fetch_gets_every_parameter(mavproxy: Session) -> None:
    count = int(mavproxy.console.run("param fetch", r"Received (\d+) parameters").group(1))

    def all_logged() -> list:
        # MAVProxy prints the count before its tlog writer has flushed the last PARAM_VALUE
        values = tlog_messages(mavproxy.tlog, ["PARAM_VALUE"])
        return values if len({v.param_id for v in values}) >= count else []

    values = poll(all_logged, CONSOLE_TIMEOUT_S, f"{count} parameter names in the tlog")
    assert {v.param_count for v in values} == {count}
    names = {v.param_id for v in values}
    assert len(names) == count
    assert {v.param_index for v in values} == set(range(count))
    # documented parameters (docs/protocol.md, section 6)
    assert {"WP_SPEED", "CTRL_HAND_L", "CTRL_KV_X", "LIM_SURGE_N"} <= names


def test_param_set_changes_the_vehicles_value(mavproxy: Session) -> None:
    console = mavproxy.console
    console.run("param set WP_SPEED 0.75", r"AP: WP_SPEED = 0\.75")  # the vehicle's STATUSTEXT
    console.run("param show WP_SPEED", r"WP_SPEED\s+0\.75")

    def echoed() -> bool:
        return any(v.param_id == "WP_SPEED" and v.param_value == pytest.approx(0.75)
                   for v in tlog_messages(mavproxy.tlog, ["PARAM_VALUE"]))

    poll(echoed, 10, "PARAM_VALUE WP_SPEED 0.75 in the tlog")
    # and the vehicle says so when asked again, not only in the echo of the set
    console.run("param fetch WP_SPEED", r"WP_SPEED = 0\.7500000")


def _wp_list(console: Console, n: int) -> list[tuple[int, int, float, float, list[float]]]:
    """`wp list`'s printed items: command, frame, x (lat), y (lon), param1-4."""
    console.send("wp list")
    console.expect(rf"Requesting {n} waypoints")
    rows = []
    line = re.compile(r"(\d+) (\d+) (-?[\d.]+) (-?[\d.]+) (-?[\d.]+) p1=(-?[\d.]+) "
                      r"p2=(-?[\d.]+) p3=(-?[\d.]+) p4=(-?[\d.]+) cur=\d auto=\d")
    for _ in range(n):
        g = console.expect(line.pattern).groups()
        rows.append((int(g[0]), int(g[1]), float(g[2]), float(g[3]),
                     [float(v) for v in g[5:9]]))
    return rows


def _load(console: Console, mission_file: Path) -> None:
    console.send(f"wp load {mission_file}")
    console.expect(rf"Sent all {len(ROWS)} waypoints")
    # the vehicle's STATUSTEXT: the square's 3 legs of 20 m at SPEED_M_S
    console.expect(rf"AP: Mission accepted: {len(WAYPOINT_SEQS)} waypoints, "
                   rf"{3 * 20.0 / SPEED_M_S:.1f} s")
    # MAV_MISSION_ACCEPTED (0) for the mission type (0), as MAVProxy prints it
    console.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED")


def test_wp_load_then_wp_list_gives_the_file_back(mavproxy: Session) -> None:
    console = mavproxy.console
    _load(console, mavproxy.mission_file)
    listed = _wp_list(console, len(ROWS))
    for seq, (row, got) in enumerate(zip(ROWS, listed, strict=True)):
        command, frame, lat, lon, params = got
        assert command == row.command, seq
        if seq > 0:  # home (item 0) is the vehicle's: ArduPilot-style, its frame is not kept
            assert frame == row.frame, seq
        # x, y travel as degE7 integers: equal to 1e-7 deg; params are printed to 0.1
        assert lat == pytest.approx(row.lat, abs=0.6e-7), seq
        assert lon == pytest.approx(row.lon, abs=0.6e-7), seq
        assert params == pytest.approx(list(row.params), abs=0.051), seq
    # what crossed the link: MISSION_ITEM_INT, degE7 exactly as the file's 7 decimals say
    def downloaded() -> dict:
        items = {i.seq: i for i in tlog_messages(mavproxy.tlog, ["MISSION_ITEM_INT"])}
        return items if sorted(items) == list(range(len(ROWS))) else {}

    items = poll(downloaded, 10, "the vehicle's MISSION_ITEM_INTs in the tlog")
    for seq in WAYPOINT_SEQS:
        assert (items[seq].x, items[seq].y) == (round(ROWS[seq].lat * 1e7),
                                                round(ROWS[seq].lon * 1e7))
    assert math.isclose(items[1].param2, SPEED_M_S, rel_tol=0)


def test_arm_and_auto_fly_the_mission_to_its_end(mavproxy: Session) -> None:
    console = mavproxy.console
    _load(console, mavproxy.mission_file)
    console.run("arm throttle", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
    console.send("mode AUTO")
    console.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
    # MAVProxy announces each new current item; the last waypoint comes last
    for seq in WAYPOINT_SEQS[1:]:
        console.expect(rf"waypoint {seq}\b", timeout_s=60)
    console.expect(r"Mission complete", timeout_s=60)

    def finished() -> list:
        cur = [c for c in tlog_messages(mavproxy.tlog, ["MISSION_CURRENT"])]
        return cur if cur and cur[-1].mission_state == m.MISSION_STATE_COMPLETE else []

    current = poll(finished, 15, "MISSION_CURRENT COMPLETE in the tlog")
    active = [c.seq for c in current if c.mission_state == m.MISSION_STATE_ACTIVE]
    # the current item only moves forward, through every waypoint after the first
    assert active == sorted(active)
    assert set(WAYPOINT_SEQS[1:]) <= set(active)
    assert current[-1].seq == WAYPOINT_SEQS[-1]
    assert current[-1].total == len(ROWS)
    reached = {r.seq for r in tlog_messages(mavproxy.tlog, ["MISSION_ITEM_REACHED"])}
    assert set(WAYPOINT_SEQS) <= reached
    hb = tlog_messages(mavproxy.tlog, ["HEARTBEAT"])[-1]
    assert hb.custom_mode == ARDUSUB_AUTO
    assert hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED


def test_wp_clear_empties_the_vehicles_mission(mavproxy: Session) -> None:
    console = mavproxy.console
    _load(console, mavproxy.mission_file)
    console.run("wp clear", r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
    _wp_list(console, 0)
    console.run("disarm", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")


def test_velocity_in_guided_is_followed_until_it_lapses(mavproxy: Session) -> None:
    """MAVProxy's `velocity X Y Z` (SET_POSITION_TARGET_LOCAL_NED, BODY_NED, type_mask 4039):
    beyond the top speed refused naming it, within it followed, its vz said not flown, and
    lapsed after GUID_TIMEOUT (3 s of the SITL's time) with the hold point said."""
    console = mavproxy.console
    console.run("mode GUIDED", r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
    console.run("arm throttle", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
    # ropos: LIM_SURGE_N / d11 = 5000 / 725 = 6.9 m/s
    console.run("velocity 9 0 0", r"AP: position target refused: velocity 9 m/s is beyond the "
                                  r"vehicle's top speed 6\.9 m/s")
    console.run("velocity 0.25 0 0", r"AP: GUIDED: vz not flown")
    console.expect(r"AP: GUIDED target lapsed: no new one for 3 s \(GUID_TIMEOUT\): holding",
                   timeout_s=60)
    console.run("disarm", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
