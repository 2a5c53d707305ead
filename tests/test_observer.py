"""The observer (`groundstation record`) through the one flight loop, without sockets: a fake
vehicle that another ground station flies (tests/fake_vehicle.py's `WatchedVehicle`) answers on
an in-memory link with real MAVLink frames. What the observer sends is checked against the
MAVLink messages that only read (the spec's requests for a message, an interval, a parameter,
a mission download); what it records against the steps the fake was given: arm to disarm,
the first disarmed record kept, as the onboard log keeps it."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from groundstation.client import (
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    GroundStationError,
    VehicleConnection,
)
from groundstation.mission_run import MissionRun
from groundstation.missions import trajectory_items
from groundstation.observer import record_flight
from groundstation.recording import Recorder, read_recording
from groundstation.run_bounds import FlightBounds
from tests.fake_vehicle import WatchedVehicle
from wire.codec import Codec, MavlinkMessage, mavlink
from wire.records import TELEMETRY

DT_US = 30_000
START, AUTO, STEPS = 7, 12, 50  # the arming step (MANUAL), AUTO from here, armed steps
END = START + STEPS  # the first disarmed record: the flight's last
CONSTANTS = {"QV_N1": 2.0, "QV_N2": 3.0, "QV_N3": 4.0, "QV_Y23": 0.5, "QV_YINV": 1.5}
MISSION = trajectory_items("linear")

# What a ground station that only watches may send (MAVLink common): requests that read, and
# the mission download's messages. Nothing else: no HEARTBEAT either (its docstring says why).
READS = {"PARAM_REQUEST_READ", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_ACK"}
READ_COMMANDS = {mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL}


def values(step: int) -> dict[str, float]:
    """Numbers exact in float32: a 3-4-5 position error, a surge force growing 2 N a step."""
    return {"dxi1_m": 3.0, "dxi2_m": 4.0, "tau_u_N": 2.0 * (step - START), "K_J": 0.5}


def watched(**kwargs: object) -> WatchedVehicle:
    return WatchedVehicle(
        system_id=1, constants=CONSTANTS, dt_us=DT_US, origin_deg=(36.8, -121.9), start=START,
        steps=STEPS, values=values, auto=AUTO,
        mission=[item.to_message(GCS_SYSTEM_ID, GCS_COMPONENT_ID) for item in MISSION],
        **kwargs)


def static_entities(path: Path) -> set[str]:
    """The entities a recording logs as static (run/info, the map's layers, the path)."""
    (entry,) = rr.chunk.RrdReader(path).recordings()
    return {chunk.entity_path.lstrip("/")
            for chunk in rr.chunk.RrdReader(path).stream(store=entry) if chunk.is_static}


def observe(vehicle: WatchedVehicle, out: Path, **kwargs: object) -> dict[str, object]:
    conn = VehicleConnection(link=vehicle.link, system_id=1)
    try:
        return record_flight(conn, out, vehicle="fake", progress=False, **kwargs)
    finally:
        conn.close()


def assert_only_reads(vehicle: WatchedVehicle) -> None:
    kinds = [m.get_type() for m in vehicle.received]
    assert set(kinds) <= READS | {"COMMAND_LONG"}, kinds
    commands = {m.command for m in vehicle.received if m.get_type() == "COMMAND_LONG"}
    assert commands <= READ_COMMANDS, commands
    assert vehicle.arm_commands == [] and vehicle.items == {}  # no arming, no upload


def test_the_observer_sends_only_reads_and_records_arm_to_disarm(tmp_path: Path) -> None:
    lost = 20
    vehicle = watched(lost={lost})
    out = tmp_path / "observed.rrd"
    summary = observe(vehicle, out)

    assert_only_reads(vehicle)
    # the mission in force was read once the vehicle flew AUTO, item by item, and drawn
    asked = [m.seq for m in vehicle.received if m.get_type() == "MISSION_REQUEST_INT"]
    assert asked == list(range(len(MISSION)))
    assert "map/desired_path" in static_entities(out)

    recorded = [k for k in range(START, END + 1) if k != lost]
    assert summary["steps"] == END + 1 - START
    assert summary["telemetry_samples"] == len(recorded)
    assert (summary["vehicle"], summary["trajectory"], summary["controller"]) == (
        "fake", "observed", "qv")
    data = read_recording(out)
    tau = data.scalars["control/tau_u"]
    np.testing.assert_array_equal(tau.step, recorded)
    np.testing.assert_array_equal(tau.sim_time_ns, np.array(recorded) * DT_US * 1000)
    # the first disarmed record is the one kept, not the repeats after it (other values)
    np.testing.assert_array_equal(tau.values, [2.0 * (k - START) for k in recorded])
    assert data.run_info["telemetry_lost"] == 1


def test_a_lost_first_armed_record_starts_the_flight_at_the_step_it_rested_on(
        tmp_path: Path) -> None:
    summary = observe(watched(lost={START}), tmp_path / "observed.rrd")
    assert summary["steps"] == END + 1 - START  # from the resting step, not the first heard
    assert summary["telemetry_samples"] == END - START


def test_a_disarm_that_computes_the_last_step_again_ends_the_flight_on_that_record(
        tmp_path: Path) -> None:
    """The onboard log holds both records of that step and is read back as the later: so is
    the observer's recording (one row: the disarmed record replaces the armed one)."""
    out = tmp_path / "observed.rrd"
    summary = observe(watched(recomputed_tau_u_N=-7.0), out)
    recorded = list(range(START, END))  # the first disarmed record is at END - 1
    assert summary["steps"] == summary["telemetry_samples"] == len(recorded)
    tau = read_recording(out).scalars["control/tau_u"]
    np.testing.assert_array_equal(tau.step, recorded)
    np.testing.assert_array_equal(tau.values, [2.0 * (k - START) for k in recorded[:-1]] + [-7.0])


def _record(step: int, armed: bool, tau_u_N: float = 0.0) -> MavlinkMessage:
    """A per-step record of `step` as it comes off the wire."""
    values = {"step": float(step), "armed": float(armed), "tau_u_N": tau_u_N}
    (msg,) = Codec(GCS_SYSTEM_ID, GCS_COMPONENT_ID).decode_datagram(
        Codec(1, 1).encode(TELEMETRY.message(step * DT_US, values)))
    return msg


def test_a_flights_newest_step_waits_until_a_later_one_or_its_disarmed_record(
        tmp_path: Path) -> None:
    """Committed between every record, as the flight loop does: the newest armed step is not
    recorded until the next step's record shows it will not be made again; a step made again
    (a mode change as the SITL resent its state) is its later record, as the log reads back."""
    run = MissionRun(with_truth=False, bounds=FlightBounds())
    with Recorder(tmp_path / "held.rrd", recording_name="held") as rec:
        for msg in (_record(5, False), _record(5, False), _record(5, True, 1.0),
                    _record(6, True, 2.0), _record(6, True, 2.5), _record(7, True, 3.0)):
            run.on_vehicle(msg)
            run.commit(rec, DT_US * 1e-6)
        assert list(run.recorded.steps) == [5, 6] and not run.done  # step 7 held
        run.on_vehicle(_record(7, False, -7.0))  # the disarm, step 7 computed again
        run.commit(rec, DT_US * 1e-6)
        assert list(run.recorded.steps) == [5, 6, 7] and run.done
        for msg in (_record(7, False, -8.0), _record(8, False)):  # the disarmed SITL's repeats
            run.on_vehicle(msg)
        run.commit(rec, DT_US * 1e-6, final=True)
    assert list(run.recorded.inputs["control/tau_u"]) == [1.0, 2.5, -7.0]
    assert run.expected_steps == 3


def test_max_seconds_ends_a_flight_under_way_with_its_recording_complete(
        tmp_path: Path) -> None:
    vehicle = watched(disarms=False)  # armed to END - 1, then silent steps (no disarm)
    began = time.monotonic()
    summary = observe(vehicle, tmp_path / "cut.rrd", max_seconds=1.0)
    assert time.monotonic() - began >= 1.0
    assert summary["steps"] == summary["telemetry_samples"] == END - START
    assert_only_reads(vehicle)


def test_a_vehicle_nobody_arms_ends_at_max_seconds_with_no_flight(tmp_path: Path) -> None:
    vehicle = watched(arms=False)
    began = time.monotonic()
    with pytest.raises(GroundStationError, match=r"--max-seconds 0.5 passed and the vehicle "
                                                 r"never armed"):
        observe(vehicle, tmp_path / "none.rrd", max_seconds=0.5)
    assert time.monotonic() - began >= 0.5
    assert_only_reads(vehicle)
