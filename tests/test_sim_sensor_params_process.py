"""The sensors' SIM_* parameters on the real processes.

1. The real SITL (`python -m sitl --sensors FILE --speed 0 --max-steps N`) and a bare client on a
   UDP socket playing the autopilot, which sends the SITL (component 191) PARAM_SET
   SIM_DVL_FAIL 1 before it answers step 100's tick. The SITL reads its datagrams in order, so
   the set arrives with step 100's samples out: the text must name step 101 (docs/sensors.md,
   "SIM_* while it runs"). The profile has no dropouts, so the DVL's ODOMETRY must be exactly one
   per step where its 5 Hz clock ticks before step 101 (at step 0, then every crossing of a
   0.2 s period: k dt 5 Hz's floor changes), and none after.
2. Stock MAVProxy, the autopilot and the SITL with --sensors ropos-usbl: `param fetch` lists the
   sensors' group after the thrusters' (the autopilot learns it from the SITL's table), and
   `param set SIM_DVL_FAIL 1` is answered by the SITL's text relayed, its value read back. The
   autopilot is never armed, so the SITL's clock stands at step 0 (sitl/lockstep.py), whose
   samples went out: the change is measured from step 1.
3. The autopilot's reaction, with its navigation filter on the SITL's sensors: SIM_DVL_FAIL and
   SIM_FIX_FAIL set while armed make the filter coast until the navigation failsafe disarms.
"""

from __future__ import annotations

import math
import re
import select
import socket
import time
from pathlib import Path

import numpy as np

from groundstation.client import VehicleConnection
from tests.process_helpers import spawned, start_autopilot, start_sitl
from tests.test_mavproxy_params import SPECS, fetched, mavproxy_console
from tests.test_sensors_lockstep import write_profile
from tests.test_stock_mavproxy import free_udp_port
from wire.codec import Codec, decode_char_field, mavlink
from wire.messages import actuator_message
from wire.sensor_messages import decode_sensor_tick, is_dvl_odometry
from wire.sim_params import SITL_COMPONENT_ID, sim_param_specs
from wire.vehicle import load_vehicle

DT_US = 30_000
STEPS = 300
SET_AT = 100  # the set goes before the command answering this step's tick
N_THRUSTERS = 4 * 2 + 1  # lag, rate, deadband, efficiency per channel; the stuck mask
N_SENSORS = 10  # docs/sensors.md's table
MANUAL = 19  # ArduSub's custom_mode number


class Heard:
    def __init__(self) -> None:
        self.dvl_steps: list[int] = []
        self.texts: list[str] = []
        self.values: list[tuple[str, float]] = []


def play_autopilot_and_fail_the_dvl(sitl, port: int) -> Heard:
    """Answer every tick with an armed command until the SITL exits after --max-steps; before
    the command for step SET_AT, a PARAM_SET SIM_DVL_FAIL 1 to component 191."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    codec, addr, heard = Codec(1, 1), ("127.0.0.1", port), Heard()
    sock.sendto(codec.encode(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 3)), addr)
    deadline = time.monotonic() + 300.0  # a failure bound only: the run ends when the SITL exits
    while sitl.poll() is None and time.monotonic() < deadline:
        if not select.select([sock], [], [], 0.5)[0]:
            continue
        for msg in codec.decode_datagram(sock.recv(65536)):
            kind = msg.get_type()
            if kind == "HIL_SENSOR":
                step = decode_sensor_tick(msg).time_usec // DT_US
                if step == SET_AT and not heard.values:
                    sock.sendto(codec.encode(mavlink.MAVLink_param_set_message(
                        1, SITL_COMPONENT_ID, b"SIM_DVL_FAIL", 1.0,
                        mavlink.MAV_PARAM_TYPE_REAL32)), addr)
                sock.sendto(codec.encode(actuator_message(
                    msg.time_usec, np.array([0.2, 0.1]), True)), addr)
            elif kind == "ODOMETRY" and is_dvl_odometry(msg):
                heard.dvl_steps.append(msg.time_usec // DT_US)
            elif kind == "STATUSTEXT":
                heard.texts.append(msg.text)
            elif kind == "PARAM_VALUE":
                heard.values.append((decode_char_field(msg.param_id), msg.param_value))
    sock.close()
    assert sitl.poll() == 0, "the SITL did not stop after --max-steps"
    return heard


def test_sim_dvl_fail_stops_the_dvl_from_the_step_the_sitl_names(tmp_path: Path) -> None:
    profile = write_profile(tmp_path / "exact.toml")
    with spawned() as spawn:
        sitl, port = start_sitl(spawn, "--sensors", str(profile), "--max-steps", str(STEPS))
        heard = play_autopilot_and_fail_the_dvl(sitl, port)
    assert heard.values == [("SIM_DVL_FAIL", 1.0)]
    said = [t for t in heard.texts if t.startswith("SITL: SIM_DVL_FAIL")]
    assert said == [f"SITL: SIM_DVL_FAIL = 1 from step {SET_AT + 1}"]
    due = [k for k in range(SET_AT + 1)
           if k == 0 or math.floor(k * 0.03 * 5.0) != math.floor((k - 1) * 0.03 * 5.0)]
    assert len(due) == math.floor(SET_AT * 0.03 * 5.0) + 1  # 16: at 0, then each 0.2 s
    assert heard.dvl_steps == due


def test_mavproxy_sets_sim_dvl_fail_through_the_autopilot(tmp_path: Path) -> None:
    count = len(SPECS) + N_THRUSTERS + N_SENSORS
    assert count == len(SPECS) + len(sim_param_specs(load_vehicle("ropos"))) + N_SENSORS
    port = free_udp_port()
    with spawned() as spawn, mavproxy_console(tmp_path, port) as console:
        _, sitl_port = start_sitl(spawn, "--sensors", "ropos-usbl")
        start_autopilot(spawn, sitl_port, port)
        console.expect(r"Detected vehicle 1:1 on link 0")
        console.expect(r"Received \d+ parameters", timeout_s=60)
        # fetched again: the first download may have begun before the SITL's table was heard
        assert console.run("param fetch", r"Received (\d+) parameters").group(1) == str(count)
        assert fetched(console, "SIM_DVL_FAIL") == 0.0
        # the profile's 0.02, as MAVProxy prints a PARAM_VALUE (%.7f of the float32)
        assert fetched(console, "SIM_DVL_DROP") == 0.02
        # disarmed, the SITL's clock stands at step 0, whose samples went out: from step 1
        console.run("param set SIM_DVL_FAIL 1", r"AP: SITL: SIM_DVL_FAIL = 1 from step 1\b")
        assert fetched(console, "SIM_DVL_FAIL") == 1.0
        console.run("param set SIM_FIX_DROP 1", re.escape(
            "AP: PARAM_SET SIM_FIX_DROP refused: 1 means the sensor never works: set its "
            "SIM_*_FAIL"))
        assert fetched(console, "SIM_FIX_DROP") == 0.05  # unchanged


def test_the_dvl_and_fixes_failed_while_armed_trip_the_navigation_failsafe() -> None:
    """3. The reaction: the SITL and the autopilot both on ropos-usbl (the autopilot's filter
    on the SITL's sensors), armed in MANUAL at rest. For 400 steps (12 s, a dozen fixes) the
    filter's position sigma, once under NAV_POS_SD_MAX = 1 m after the first fixes, stays under
    it and nothing is said; then
    SIM_DVL_FAIL 1 and SIM_FIX_FAIL 1 are set through the autopilot, the filter coasts on the
    model and the AHRS, and the navigation failsafe disarms (tests/test_navigation_process.py's
    text) only after the step the SITL names. Its time bound: the sigma grows by about 0.04 m/s
    without fixes or DVL (tests/test_navigation_process.py, from tests/navigation_loop.py), so
    from under 1 m it passes 1 m within some 25 s (830 steps) of coasting; 1300 steps in 150 s
    needs 9 steps/s, a tenth of what docs/navigation.md measured under load 10."""
    conn = VehicleConnection(("127.0.0.1", 0))
    sd_at: dict[int, float] = {}

    def on_vehicle(msg) -> None:
        if msg.get_type() == "ESTIMATOR_STATUS":
            sd_at[msg.time_usec // DT_US] = msg.pos_horiz_accuracy

    def said(prefix: str) -> list[str]:
        return [t for t in conn.statustexts if t.startswith(prefix)]

    conn.on_message(on_vehicle)
    with spawned() as spawn:
        try:
            _, port = start_sitl(spawn, "--sensors", "ropos-usbl")
            start_autopilot(spawn, port, conn.port, conn.port, "--sensors", "ropos-usbl")
            conn.wait_vehicle()
            conn.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                         mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 10_000)
            assert conn.set_param("NAV_POS_SD_MAX", 1.0) == 1.0
            conn.set_mode(MANUAL)
            conn.arm(True)
            conn.wait_for(lambda m: bool(sd_at) and max(sd_at) >= 400, 150.0, "400 steps")
            assert said("Navigation:") == []
            assert conn.set_param("SIM_DVL_FAIL", 1.0) == 1.0
            assert conn.set_param("SIM_FIX_FAIL", 1.0) == 1.0
            conn.wait_for(lambda m: bool(said("Navigation:")), 150.0, "the failsafe's text")
            (line,) = said("Navigation:")
            assert re.fullmatch(r"Navigation: position sd 1\.0\d m over NAV_POS_SD_MAX 1 m: "
                                r"disarmed", line), line
        finally:
            conn.close()
    steps = {}
    for name in ("SIM_DVL_FAIL", "SIM_FIX_FAIL"):
        (text,) = said(f"SITL: {name}")
        match = re.fullmatch(rf"SITL: {name} = 1 from step (\d+)", text)
        assert match, text
        steps[name] = int(match.group(1))
    failed_from = max(steps.values())
    assert failed_from >= 400
    # the estimate good (the failsafe's precondition, docs/navigation.md) once the first fixes
    # came, and good from then until the set
    good_from = min(k for k, sd in sd_at.items() if sd < 1.0)
    before = [sd for k, sd in sd_at.items() if good_from <= k < steps["SIM_DVL_FAIL"]]
    # a report every 10 ms of wall time: the 200 steps or more from good_from to the set last
    # at least 60 ms at docs/performance.md's 0.3 ms a step, so 6 reports at the least
    assert good_from < 200 and len(before) >= 5 and max(before) < 1.0
    assert max(sd_at.values()) > 1.0 and max(sd_at) > failed_from
