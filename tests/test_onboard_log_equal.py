"""The onboard log and the ground station's recording of one flight hold the same samples: the
ground station flies the first 15 s of the seed's ROPOS sine (`run_mission`, real SITL and
autopilot processes) while the autopilot logs the flight itself; both files are read back with
the ground station's reader.

What can and cannot be equal, and why:
- steps and simulated times: equal, exactly (both are the lockstep's step and its time_usec);
- every telemetry signal (all of the signal table's QVTLM fields): the ground station has them
  from DEBUG_FLOAT_ARRAY, whose values are float32; the log has them before they are packed, as
  the autopilot computed them (float64). So the log's value rounded to float32 is the ground
  station's, exactly, and is compared so; that the log is not itself float32 is checked too;
- the truth signals (truth/current/*): the SITL's, sent to the ground station only (its
  --truth); not in the log, and not in this ground station's recording either (no --truth);
- the steps: the ground station records the mission (from its arming to its completion), the
  log the whole flight (arming to disarming): every recorded sample of the one is in the other.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from groundstation.client import VehicleConnection
from groundstation.missions import trajectory_items
from groundstation.processes import sitl_and_autopilot
from groundstation.recording import RecordingData, read_recording
from groundstation.session import run_mission
from tests.live_viewer import wait_for
from wire.recording.signal_table import SIGNALS
from wire.records import TELEMETRY

LOG_CLOSE_S = 60.0  # after the disarm: a step at --speed 0, the writer's last flush, a rename
TELEMETRY_PATHS = frozenset(s.path for s in SIGNALS if s.record is TELEMETRY)


def log_holds_samples(onboard: RecordingData, gs: RecordingData) -> int:
    """Every sample of the ground station's recording `gs` is in the onboard log, at its step
    and time, and the log's value rounded to float32 is the ground station's exactly (the
    module's docstring); both hold every telemetry signal and nothing else. Returns how many of
    the log's values those are not float32 themselves."""
    assert set(gs.scalars) == set(onboard.scalars) == TELEMETRY_PATHS
    not_float32 = 0
    for path in sorted(TELEMETRY_PATHS):
        g, o = gs.scalars[path], onboard.scalars[path]
        at = np.searchsorted(o.step, g.step)
        assert at[-1] < len(o.step), path
        np.testing.assert_array_equal(o.step[at], g.step, err_msg=path)
        np.testing.assert_array_equal(o.sim_time_ns[at], g.sim_time_ns, err_msg=path)
        rounded = o.values[at].astype(np.float32).astype(np.float64)
        np.testing.assert_array_equal(rounded, g.values, err_msg=path)
        not_float32 += int(np.count_nonzero(o.values[at] != rounded))
    return not_float32


def test_the_onboard_log_holds_the_ground_stations_samples(tmp_path: Path) -> None:
    items = trajectory_items("sine")[:8]  # home, p_d(0), then three 5 s legs with their speeds
    out, log_dir = tmp_path / "gs.rrd", tmp_path / "logs"
    log = log_dir / "00000001.rrd"
    conn = VehicleConnection(("127.0.0.1", 0))
    try:
        with sitl_and_autopilot("ropos", "qv", conn.port,
                                autopilot_args=["--log-dir", str(log_dir)]):
            run_mission(conn, items, out, {"vehicle": "ropos", "trajectory": "sine",
                                           "controller": "qv"})
            conn.arm(False)  # the flight ends: its log is closed on the first disarmed step
            wait_for(lambda: log if log.exists() else None, LOG_CLOSE_S, "the flight's log")
    finally:
        conn.close()
    gs, onboard = read_recording(out), read_recording(log)

    steps = gs.scalars["qv/K"].step
    assert len(steps) == gs.run_info["steps"] > 400  # 15 s at 30 ms, none lost
    assert log_holds_samples(onboard, gs) > 0  # the log keeps the autopilot's precision
    # the flight is longer than the mission: armed before it starts, disarmed after it ends
    log_steps = onboard.scalars["qv/K"].step
    assert log_steps[0] <= steps[0] and log_steps[-1] > steps[-1]
    assert "disarmed" in onboard.event_texts
