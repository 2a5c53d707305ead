"""The ground station's mission run: which steps are the mission's and how each becomes a row
of the recording (MAVLink frames in, no sockets), and a run that stalls (its telemetry turned
off mid-mission, real processes) ends with the vehicle disarmed and a complete recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundstation.client import GroundStationError, VehicleConnection
from groundstation.mission_run import MissionRun
from groundstation.missions import trajectory_items
from groundstation.processes import sitl_and_autopilot
from groundstation.recording import Recorder, read_recording
from groundstation.session import run_mission
from tests.test_signal_table import documented_signals
from wire.codec import Codec, mavlink
from wire.modes import MODE_AUTO
from wire.records import FLOAT_ARRAY_MSG_ID, TELEMETRY, TRUTH

DT_S = 0.03
START, END = 5, 15  # the arming step in AUTO, and the step that reports the mission complete
NO_TRUTH = 9  # a step whose truth never arrives


def _telemetry(step: int) -> dict[str, float]:
    """Distinct values per field and step (exact in float32), and the mission's state."""
    values = {f: 100.0 * step + 0.25 * i for i, f in enumerate(TELEMETRY.fields)}
    flying = START <= step < END
    values |= {"step": float(step), "armed": float(step >= START), "mode": float(MODE_AUTO),
               "mission_time_s": max(0.0, (step - START) * DT_S),
               "mission_state": float(mavlink.MISSION_STATE_ACTIVE if flying or step < START
                                      else mavlink.MISSION_STATE_COMPLETE)}
    return values


def _truth(step: int) -> dict[str, float]:
    return {f: -100.0 * step - 0.5 * i for i, f in enumerate(TRUTH.fields)} | {"step": step}


def _through_the_wire(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    (decoded,) = Codec(255, 190).decode_datagram(Codec(1, 1).encode(msg))
    return decoded


def test_the_missions_steps_become_rows_with_their_documented_fields(tmp_path: Path) -> None:
    run = MissionRun(with_truth=True)
    run.bounds.earliest_start = 2  # the newest step seen before the arm command
    out = tmp_path / "rows.rrd"
    with Recorder(out, recording_name="rows") as rec:
        for step in range(0, END + 3):
            t_usec = step * 30_000
            run.on_vehicle(_through_the_wire(TELEMETRY.message(t_usec, _telemetry(step))))
            if step != NO_TRUTH:
                run.on_truth(_through_the_wire(TRUTH.message(t_usec, _truth(step))))
            run.commit(rec, DT_S)
        # waiting for the missing truth
        assert list(run.recorded.steps) == list(range(START, NO_TRUTH))
        assert not run.done
        run.commit(rec, DT_S, final=True)  # the end of the run: no more waiting
    assert (run.bounds.start_step, run.bounds.end_step) == (START, END)
    assert run.done
    assert run.telemetry_lost == 0
    assert list(run.recorded.steps) == list(range(START, END))
    np.testing.assert_allclose(run.recorded.t_s, (np.arange(START, END) - START) * DT_S)

    data = read_recording(out)
    for path, record, field, _, _ in documented_signals():
        series = data.scalars[path]
        steps = [k for k in range(START, END) if record == "QVTLM" or k != NO_TRUTH]
        np.testing.assert_array_equal(series.step, steps, err_msg=path)
        source = _telemetry if record == "QVTLM" else _truth
        np.testing.assert_array_equal(series.values, [source(k)[field] for k in steps],
                                      err_msg=path)
        np.testing.assert_array_equal(series.sim_time_ns, np.array(steps) * 30_000_000)


def test_telemetry_before_the_earliest_start_is_not_taken_as_the_start() -> None:
    """Samples of an earlier mission may still be in flight when ours is armed."""
    run = MissionRun(with_truth=False)
    run.bounds.earliest_start = START + 2
    for step in range(0, END):
        run.on_vehicle(_through_the_wire(TELEMETRY.message(step * 30_000, _telemetry(step))))
    assert run.bounds.start_step is None and not run.buffer.pending  # step 5's start came too early


def test_the_step_is_taken_from_dt_us_as_the_vehicle_sends_it_only() -> None:
    """Found by the fuzzing (tests/test_fuzz_telemetry.py): a NAMED_VALUE_FLOAT named DT_US
    (the vehicle sends DT_US as a NAMED_VALUE_INT of whole microseconds) of 30000.004 replaced
    the step, and a record stamped 7,500,001 us, not step 250 x 30,000 us, passed for step 250.
    Likewise a QV constant comes as NAMED_VALUE_FLOAT, an RX counter as NAMED_VALUE_INT."""
    run = MissionRun(with_truth=False)
    run.bounds.earliest_start = 0
    named_int, named_float = (mavlink.MAVLink_named_value_int_message,
                              mavlink.MAVLink_named_value_float_message)
    for msg in (named_int(0, b"DT_US", 30_000), named_float(0, b"DT_US", 30000.004),
                named_int(0, b"QV_N1", 7), named_float(0, b"QV_N1", 2.5),
                named_float(0, b"RX_BAD", float("nan")), named_int(0, b"RX_BAD", 3)):
        run.on_vehicle(_through_the_wire(msg))  # none raises
    assert run.facts.constants == {"DT_US": 30_000.0, "QV_N1": 2.5}
    assert run.facts.vehicle_rx == {"RX_BAD": 3}
    forged = _telemetry(250) | {"step": 250.0}
    with pytest.raises(ValueError, match="time_usec 7500001 is not step 250"):
        run.on_vehicle(_through_the_wire(TELEMETRY.message(7_500_001, forged)))
    run.on_vehicle(_through_the_wire(TELEMETRY.message(7_500_000, forged)))
    assert run.newest_step == 250


def test_the_runs_step_is_the_first_dt_us_told(tmp_path: Path) -> None:
    """Found by the fuzzing: a DT_US of 1 us told mid-run let step 8 be stamped 8 us, before
    step 5's 150,000 us, and the recording's steps went back in time; a DT_US of 0 turned the
    time check off. The first positive DT_US is the run's step."""
    run = MissionRun(with_truth=False)
    run.bounds.earliest_start = 0
    dt_us = mavlink.MAVLink_named_value_int_message
    run.on_vehicle(_through_the_wire(dt_us(0, b"DT_US", 0)))
    assert "DT_US" not in run.facts.constants
    run.on_vehicle(_through_the_wire(dt_us(0, b"DT_US", 30_000)))
    for step in range(START, START + 3):
        run.on_vehicle(_through_the_wire(TELEMETRY.message(step * 30_000, _telemetry(step))))
    for forged in (1, 0, -5):
        run.on_vehicle(_through_the_wire(dt_us(0, b"DT_US", forged)))
    assert run.facts.constants["DT_US"] == 30_000.0
    with pytest.raises(ValueError, match="time_usec 8 is not step 8 x DT_US 30000"):
        run.on_vehicle(_through_the_wire(TELEMETRY.message(8, _telemetry(8))))
    with Recorder(tmp_path / "dt.rrd", recording_name="dt") as rec:
        run.commit(rec, DT_S, final=True)
    series = read_recording(tmp_path / "dt.rrd").scalars["errors/position/x"]
    assert list(series.step) == [START, START + 1, START + 2]


def test_a_record_beyond_the_recordings_timeline_is_refused(tmp_path: Path) -> None:
    """Found by the fuzzing: step 2^23 of a 2^31 - 1 us step (DT_US is an int32) is stamped
    1.8e16 us, 1.8e19 ns, beyond the recording's int64 nanoseconds: the commit raised
    OverflowError out of the flight loop. Such a record is refused, as a garbled one is."""
    run = MissionRun(with_truth=False)
    run.bounds.earliest_start = 0
    dt_us = 2**31 - 1
    run.on_vehicle(_through_the_wire(mavlink.MAVLink_named_value_int_message(
        0, b"DT_US", dt_us)))
    values = _telemetry(2**23) | {"mission_time_s": 0.0}
    with pytest.raises(ValueError, match="beyond the recording's timeline"):
        run.on_vehicle(_through_the_wire(TELEMETRY.message(2**23 * dt_us, values)))
    with Recorder(tmp_path / "late.rrd", recording_name="late") as rec:
        run.commit(rec, DT_S, final=True)
    assert list(run.recorded.steps) == []


def test_a_stalled_run_disarms_the_vehicle_and_keeps_its_recording(tmp_path: Path) -> None:
    """The per-step telemetry stops (turned off on the link, as another ground station could)
    while the SITL and the vehicle fly on: the run stalls, and its way out disarms."""
    out = tmp_path / "stalled.rrd"
    labels = {"vehicle": "xx-auv", "trajectory": "linear", "controller": "qv"}
    conn = VehicleConnection(("127.0.0.1", 0))
    try:
        # at 20x real time the 120 s mission lasts 6 s of wall time: the progress callback
        # (once a wall second) is sure to come while it flies, however fast the machine
        with sitl_and_autopilot("xx-auv", "qv", conn.port, speed=20.0) as children:
            said_before_stop: list[int] = []  # how many texts the vehicle had said by then

            def stop_the_telemetry_once_flying(t_s: float, total_s: float) -> None:
                if t_s > 1.0 and not said_before_stop:
                    said_before_stop.append(len(conn.statustexts))
                    conn.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, FLOAT_ARRAY_MSG_ID, -1.0)

            with pytest.raises(GroundStationError, match="no new control step for 2 s"):
                run_mission(conn, trajectory_items("linear"), out, labels,
                            progress=stop_the_telemetry_once_flying, stall_timeout_s=2.0)
            # the SITL is alive: no SITL-loss failsafe disarmed the vehicle, run_mission did
            assert children.sitl.poll() is None
            conn.wait_for(lambda m: "Disarmed" in conn.statustexts[said_before_stop[0]:], 10.0,
                          "the vehicle's 'Disarmed'")
            armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            conn.wait_for(lambda m: m.get_type() == "HEARTBEAT"
                          and m.type == mavlink.MAV_TYPE_SUBMARINE and not m.base_mode & armed,
                          10.0, "a HEARTBEAT of the disarmed vehicle")
    finally:
        conn.close()
    data = read_recording(out)
    steps = data.scalars["errors/position/x"].step
    assert len(steps) > 1.0 / DT_S  # it flew and recorded until the telemetry stopped
    np.testing.assert_array_equal(np.diff(steps), 1)
    assert data.run_info["steps"] == len(steps)
