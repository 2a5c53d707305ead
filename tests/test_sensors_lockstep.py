"""The sensors in the SITL: without a profile the SITL link is what it was; with one, each step is
its samples closed by a HIL_SENSOR tick, at the profile's rates, in the lockstep and over a real
socket to a client playing the autopilot.
"""

from __future__ import annotations

import hashlib
import math
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sitl.__main__ import _setup, build_parser
from sitl.sensors import SampleClock
from tests.process_helpers import ROOT, spawned, start_sitl
from wire.codec import Codec, mavlink
from wire.geo import GeoOrigin
from wire.messages import actuator_message, decode_actuator
from wire.sensor_messages import decode_fix, decode_sensor_tick, is_dvl_odometry
from wire.sensor_profile import with_value

DT_US = 30_000
SITL_IDS = (1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)


def drive(argv: list[str], steps: int) -> list[list]:
    """The SITL's messages to the autopilot per step, the SITL built from its command line as
    `python -m sitl` builds it, answered by an armed command stamped with each step's time."""
    sim = _setup(build_parser().parse_args(argv)).sim
    out = sim.start(0.0)
    per_step = []
    for k in range(steps):
        per_step.append(list(out.to_autopilot))
        u = np.array([0.6 * np.sin(0.05 * k), 0.3 * np.cos(0.03 * k)])
        out = sim.on_command(decode_actuator(actuator_message(sim.time_usec, u, True)), 0.0)
    return per_step


# Digests of the SITL link's bytes over 300 steps (`drive`, every message framed in order by one
# codec) computed with main at 4314b99, before the sensors existed, by the same loop.
BEFORE = {
    ("--vehicle", "ropos", "--speed", "0"):
        "9eda94d68d27ec312086c01228f47026cf8eecbb8fe318c132642cdfa361243c",
    ("--vehicle", "xx-auv", "--speed", "0", "--gm-sigma", "0.05", "--seed", "3"):
        "69a99d446a47cbad066523ec161e186d8f510ea77b2fd1c7855d5079e48f2e56",
}


@pytest.mark.parametrize("argv", list(BEFORE))
def test_without_sensors_the_sitl_link_sends_the_bytes_it_sent_before(argv) -> None:
    codec, digest = Codec(*SITL_IDS), hashlib.sha256()
    for msgs in drive(list(argv), 300):
        for msg in msgs:
            digest.update(codec.encode(msg))
    assert digest.hexdigest() == BEFORE[argv]


def test_with_sensors_no_exact_state_goes_to_the_autopilot() -> None:
    per_step = drive(["--vehicle", "ropos", "--speed", "0", "--sensors", "ropos-usbl"], 400)
    for k, msgs in enumerate(per_step):
        assert msgs[-1].get_type() == "HIL_SENSOR" and msgs[-1].time_usec == k * DT_US
        assert not [m for m in msgs if m.get_type() == "ODOMETRY" and not is_dvl_odometry(m)]
    types = [m.get_type() for msgs in per_step for m in msgs]
    assert "GPS_INPUT" in types and "ODOMETRY" in types


def test_a_resend_repeats_the_step_as_it_was_measured() -> None:
    sim = _setup(build_parser().parse_args(["--speed", "0", "--sensors", "ropos-usbl"])).sim
    first = sim.start(0.0).to_autopilot
    again = sim.tick(1.0).to_autopilot  # after resend_after_s of silence
    frame = [Codec(*SITL_IDS).encode(m) for m in first]
    assert [Codec(*SITL_IDS).encode(m) for m in again] == frame
    assert sim.stats.resends == 1


def write_profile(path: Path) -> Path:
    """The ROV's rates and latency without dropouts or outliers, so every count is exact."""
    path.write_text('name = "exact"\ndescription = "no dropouts"\n'
                    "[ahrs]\nrate_hz = 20.0\nheading_sigma_rad = 0.01\n"
                    "yaw_rate_sigma_rad_s = 0.001\n"
                    "[dvl]\nrate_hz = 5.0\nsigma_u_m_s = 0.01\nsigma_v_m_s = 0.01\n"
                    "[fix]\nrate_hz = 1.0\nsigma_m = 1.5\nlatency_s = 1.5\n")
    return path


def test_a_sitl_with_sensors_sends_them_at_their_rates_on_a_real_socket(tmp_path: Path) -> None:
    steps = 400
    profile = write_profile(tmp_path / "exact.toml")
    with spawned() as spawn:
        sitl, port = start_sitl(spawn, "--sensors", str(profile), "--max-steps", str(steps))
        ticks, heading_steps, dvl_times, fix_arrivals = play_autopilot(sitl, port)
    fix_times = set(fix_arrivals)
    # the tick every step 0 .. steps (the last one sent before it stops)
    assert ticks == set(range(steps + 1))
    expected = {name: [k for k in range(steps + 1) if SampleClock.of(rate, DT_US).due(k)]
                for name, rate in (("ahrs", 20.0), ("dvl", 5.0), ("fix", 1.0))}
    # independently of the clock: one at step 0, then one per period crossed
    assert len(expected["dvl"]) == math.floor(steps * 0.03 * 5.0) + 1
    assert heading_steps == set(expected["ahrs"])
    assert dvl_times == {k * DT_US for k in expected["dvl"]}
    late = 50  # 1.5 s / 0.03 s
    assert fix_times == {k * DT_US for k in expected["fix"] if k + late <= steps}
    # each fix came with the tick of the step it was measured at plus the latency
    assert {t // DT_US + late for t in fix_times} == set(fix_arrivals.values())
    assert all(step - t // DT_US == late for t, step in fix_arrivals.items())


def play_autopilot(sitl, port: int) -> tuple[set, set, set, dict]:
    """A bare client on a real UDP socket: it greets the SITL, answers every HIL_SENSOR tick
    with an armed HIL_ACTUATOR_CONTROLS of that time, and collects what came until the SITL
    exits after its --max-steps: the ticks' steps, the steps with an AHRS sample, the DVL
    samples' times, and each fix's time with the step it arrived in (a step's samples come
    before its tick: the step after the last tick heard)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    codec, addr = Codec(1, 1), ("127.0.0.1", port)
    sock.sendto(codec.encode(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 3)), addr)
    ticks: set[int] = set()
    heading_steps: set[int] = set()
    dvl_times: set[int] = set()
    fix_arrivals: dict[int, int] = {}
    last_tick = -1
    deadline = time.monotonic() + 300.0  # a failure bound only: the run ends when the SITL exits
    while sitl.poll() is None and time.monotonic() < deadline:
        if not select.select([sock], [], [], 0.5)[0]:
            continue
        for msg in codec.decode_datagram(sock.recv(65536)):
            kind = msg.get_type()
            if kind == "HIL_SENSOR":
                tick = decode_sensor_tick(msg)
                ticks.add(tick.time_usec // DT_US)
                last_tick = max(last_tick, tick.time_usec // DT_US)
                if tick.heading is not None:
                    heading_steps.add(tick.time_usec // DT_US)
                sock.sendto(codec.encode(actuator_message(
                    msg.time_usec, np.array([0.2, 0.1]), True)), addr)
            elif kind == "ODOMETRY":
                assert is_dvl_odometry(msg), "an exact state went out with sensors on"
                dvl_times.add(msg.time_usec)
            elif kind == "GPS_INPUT":
                fix_arrivals.setdefault(msg.time_usec, last_tick + 1)
    sock.close()
    assert sitl.poll() == 0, "the SITL did not stop after --max-steps"
    return ticks, heading_steps, dvl_times, fix_arrivals


def test_a_sensor_failed_while_running_goes_silent_from_the_next_step() -> None:
    sim = _setup(build_parser().parse_args(["--speed", "0", "--sensors", "ropos-usbl"])).sim
    out = sim.start(0.0)
    dvl_before = dvl_after = 0
    for k in range(600):
        dvl = sum(is_dvl_odometry(m) for m in out.to_autopilot)
        if k <= 300:
            dvl_before += dvl
        else:
            dvl_after += dvl
        if k == 300:  # what a SITL fault parameter does: a new profile, one knob changed
            sim.sensors.set_profile(with_value(sim.sensors.profile, "dvl.failed", True))
        out = sim.on_command(decode_actuator(actuator_message(
            sim.time_usec, np.array([0.2, 0.0]), True)), 0.0)
    # 46 measured at steps 0 .. 300 (floor(300 dt 5 Hz) + 1); 2 % lost: fewer than 30 kept has
    # a binomial probability under 1e-20
    assert dvl_before >= 30 and dvl_after == 0


def test_a_sitl_without_sensors_imports_none_of_them() -> None:
    code = ("import sys, sitl.__main__ as m; m._setup(m.build_parser().parse_args([])); "
            "print(sorted(n for n in sys.modules if 'sensor' in n))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout
    assert out.strip() == "[]"


def test_the_fixes_are_placed_by_the_origin_given_as_the_autopilot_is_given_it() -> None:
    origin = GeoOrigin(-33.9, 151.2, 0.0)
    sim = _setup(build_parser().parse_args(["--speed", "0", "--sensors", "ropos-usbl",
                                            "--origin=-33.9,151.2,0"])).sim
    assert sim.sensors.origin == origin
    sim.sensors.set_profile(with_value(sim.sensors.profile, "fix.outlier_probability", 0.0))
    out, fixes = sim.start(0.0), []
    while not fixes:
        fixes = [m for m in out.to_autopilot if m.get_type() == "GPS_INPUT"]
        out = sim.on_command(decode_actuator(actuator_message(
            sim.time_usec, np.array([0.0, 0.0]), True)), 0.0)
    # at rest at the start (-2, 6) m: a miss beyond 5 sigma = 7.5 m has probability
    # exp(-25 / 2) = 4e-6 (the distance of a 2-D normal error is Rayleigh)
    fix = decode_fix(fixes[0], origin)
    assert math.hypot(fix.north_m + 2.0, fix.east_m - 6.0) < 7.5
    assert abs(fixes[0].lat / 1e7 - (-33.9)) < 1e-3 and abs(fixes[0].lon / 1e7 - 151.2) < 1e-3


def test_a_bad_profile_stops_the_sitl_before_it_listens(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\ndescription = "x"\n[fix]\nrate_hz = 1.0\nsigma_m = -1.0\n')
    done = subprocess.run([sys.executable, "-m", "sitl", "--sensors", str(bad), "--listen",
                           "127.0.0.1:0"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 2
    assert f"sitl: {bad}: fix.sigma_m = -1 outside (0, 10000]" in done.stderr
    assert "listening" not in done.stderr
