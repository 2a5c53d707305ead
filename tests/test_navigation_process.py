"""The navigation filter in the real processes: `python -m sitl --sensors ropos-usbl` (an AHRS,
a DVL, a USBL a second and a half late with outliers; no exact state) and `python -m autopilot
--sensors ropos-usbl` fly the linear mission over UDP; the ground station records every step.
The estimate the autopilot flew on (its QVTLM hand point) stays within a few of its own sigmas
of the truth the SITL publishes (TRUTH), and the autopilot streams the estimate in ODOMETRY and
ESTIMATOR_STATUS. The time bound is run_mission's own stall timeout, in simulated steps."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from groundstation.client import VehicleConnection
from groundstation.missions import trajectory_items
from groundstation.processes import sitl_and_autopilot
from groundstation.recording import read_recording
from groundstation.session import run_mission
from tests.process_helpers import ROOT, spawned, start_autopilot, start_sitl
from wire.codec import MavlinkMessage, mavlink
from wire.records import TRUTH
from wire.vehicle import load_vehicle_file

PROFILE = ["--sensors", "ropos-usbl"]
LABELS = {"vehicle": "ropos", "trajectory": "linear", "controller": "qv"}
MANUAL = 19  # ArduSub's custom_mode number


def test_a_mission_flown_on_the_sitls_sensors(tmp_path: Path) -> None:
    conn = VehicleConnection(("127.0.0.1", 0), {"truth": ("127.0.0.1", 0)})
    truth: dict[int, dict[str, float]] = {}
    heard: dict[str, MavlinkMessage] = {}
    sd_at: dict[int, float] = {}  # step -> the position 1-sigma ESTIMATOR_STATUS reported

    def on_truth(msg: MavlinkMessage) -> None:
        if TRUTH.matches(msg):
            record = TRUTH.decode(msg)
            truth[round(record["step"])] = record

    def on_vehicle(msg: MavlinkMessage) -> None:
        if msg.get_type() in ("ODOMETRY", "ESTIMATOR_STATUS"):
            heard[msg.get_type()] = msg
        if msg.get_type() == "ESTIMATOR_STATUS":
            sd_at[msg.time_usec // 30_000] = msg.pos_horiz_accuracy

    conn.on_message(on_truth, "truth")
    conn.on_message(on_vehicle)
    try:
        with sitl_and_autopilot("ropos", "qv", conn.port, conn.extra_port("truth"),
                                sitl_args=PROFILE, autopilot_args=PROFILE):
            conn.wait_vehicle()
            # ESTIMATOR_STATUS at the streams' fastest (10 ms of wall time) on this link: a
            # 4000-step run at --speed 0 lasts seconds, so at least a few hundred reports
            conn.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                         mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 10_000)
            summary = run_mission(conn, trajectory_items("linear"), tmp_path / "nav.rrd",
                                  LABELS, with_truth=True)
    finally:
        conn.close()
    assert summary["steps"] == summary["telemetry_samples"] == 4000
    odo, est = heard["ODOMETRY"], heard["ESTIMATOR_STATUS"]
    assert odo.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_AUTOPILOT
    assert odo.pose_covariance[0] > 0 and math.isnan(odo.pose_covariance[11])
    assert est.flags & mavlink.ESTIMATOR_POS_HORIZ_ABS
    data = read_recording(summary["rrd"])
    hand_x, hand_y = data.scalars["state/hand/x"], data.scalars["state/hand/y"]
    index = {int(k): i for i, k in enumerate(hand_x.step)}
    l_m = load_vehicle_file("ropos").control.hand_point_l_m
    # the steps ESTIMATOR_STATUS reported at, after the first fixes
    steps = [k for k in sorted(sd_at) if k in truth and k in index and k * 0.03 >= 10.0]
    assert len(steps) >= 50
    normalised = []
    for k in steps:
        x, y, psi = truth[k]["x_m"], truth[k]["y_m"], truth[k]["psi_rad"]
        error = math.hypot(hand_x.values[index[k]] - (x + l_m * math.cos(psi)),
                           hand_y.values[index[k]] - (y + l_m * math.sin(psi)))
        normalised.append(error / sd_at[k])
    # the hand point's error over the filter's own position sigma at the same step: two axes
    # each within its sigma make an RMS of about sqrt(2); a few sigma at most
    rms = float(np.sqrt(np.mean(np.square(normalised))))
    assert rms < 2.5
    assert max(normalised) < 5.0
    assert max(sd_at[k] for k in steps) < 1.5  # better than one fix: the DVL and the model help


def test_the_navigation_failsafe_stops_the_vehicle_when_the_fixes_stop(tmp_path: Path) -> None:
    """The real processes on a ROPOS profile whose DVL has failed and whose fixes stop at 30 s
    (an outage to the end): armed in MANUAL at rest, the filter coasts on the model and the
    AHRS, its position sigma grows past NAV_POS_SD_MAX, and the autopilot says so and disarms
    (NAV_FS_ACTION 1, the default); ESTIMATOR_STATUS stops claiming an absolute position.
    Sans-IO over the plant with these figures (tests/navigation_loop.py) the sigma is 0.63 m at
    30 s with fixes and no DVL, and grows by about 0.04 m/s once they stop: the bound of 1 m is
    passed about 10 s (330 steps) into the outage, some 1400 steps from the start."""
    text = (ROOT / "wire" / "sensor_profiles" / "ropos-usbl.toml").read_text()
    text = text.replace("dropout_probability = 0.02", "dropout_probability = 0.02\nfailed = true")
    text = text.replace("outages_s = []", "outages_s = [[30.0, 1.0e6]]")
    profile = tmp_path / "outage.toml"
    profile.write_text(text)
    conn = VehicleConnection(("127.0.0.1", 0))
    with spawned() as spawn:
        try:
            _, port = start_sitl(spawn, "--sensors", str(profile))
            start_autopilot(spawn, port, conn.port, conn.port, "--sensors", str(profile))
            conn.wait_vehicle()
            assert conn.set_param("NAV_POS_SD_MAX", 1.0) == 1.0
            conn.set_mode(MANUAL)
            conn.arm(True)

            def said() -> list[str]:
                return [t for t in conn.statustexts if t.startswith("Navigation:")]

            # about 1400 steps at --speed 0: 120 s allows 12 steps/s, a tenth of what this
            # machine did under load 10 (docs/navigation.md)
            conn.wait_for(lambda m: bool(said()), 120.0, "the navigation failsafe's text")
            (line,) = said()
            assert re.fullmatch(r"Navigation: position sd 1\.0\d m over NAV_POS_SD_MAX 1 m: "
                                r"disarmed", line), line
            conn.wait_for(lambda m: m.get_type() == "HEARTBEAT"
                          and not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 10.0,
                          "a disarmed HEARTBEAT")
            status = conn.wait_for(lambda m: m.get_type() == "ESTIMATOR_STATUS", 10.0,
                                   "ESTIMATOR_STATUS")
            assert status.pos_horiz_accuracy > 1.0
            assert not status.flags & mavlink.ESTIMATOR_POS_HORIZ_ABS
        finally:
            conn.close()
