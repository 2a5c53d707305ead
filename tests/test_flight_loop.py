"""The ground station's flight loop without sockets or processes: a fake vehicle answers through
in-memory links with real MAVLink frames, and what the loop records and summarises is checked
against the numbers the fake was given (a single vehicle, a fleet of two, a stalled flight)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.client import GroundStationError, VehicleConnection
from groundstation.fleet import FleetMember, fly_fleet
from groundstation.missions import trajectory_items
from groundstation.recording import read_recording
from groundstation.session import run_mission
from tests.fake_vehicle import FakeVehicle
from wire.codec import mavlink
from wire.records import FLOAT_ARRAY_LEN

DT_US = 30_000
DT_S = DT_US * 1e-6
START, STEPS = 7, 50  # the arming step, and the mission's steps from it to its completion
LOST = 20  # a step whose record never arrives
CONSTANTS = {"QV_N1": 2.0, "QV_N2": 3.0, "QV_N3": 4.0, "QV_Y23": 0.5, "QV_YINV": 1.5}
LABELS = {"vehicle": "fake", "trajectory": "linear", "controller": "qv"}


def values(step: int, scale: float = 1.0) -> dict[str, float]:
    """Numbers exact in float32: a 3-4-5 position error, a surge force growing by 2 N a step."""
    return {"dxi1_m": 3.0 * scale, "dxi2_m": 4.0 * scale, "tau_u_N": 2.0 * (step - START),
            "K_J": 0.5 * scale, "hand_x_m": 0.25 * step, "hand_y_m": -0.25 * step}


def truth(step: int) -> dict[str, float]:
    return {"current_x_m_s": 0.125 * step}


def fake(system_id: int = 1, scale: float = 1.0, **kwargs: object) -> FakeVehicle:
    return FakeVehicle(system_id=system_id, constants=CONSTANTS, dt_us=DT_US,
                       origin_deg=(36.8, -121.9), start=START, steps=STEPS,
                       values=lambda k: values(k, scale), truth=truth, **kwargs)


def connection(vehicle: FakeVehicle, system_id: int = 1) -> VehicleConnection:
    return VehicleConnection(link=vehicle.link, extra_links={"truth": vehicle.truth_link},
                             system_id=system_id)


def test_one_vehicle_is_recorded_and_summarised_from_its_numbers(tmp_path: Path) -> None:
    vehicle = fake(lost={LOST}, texts={10: "halfway"})
    out = tmp_path / "one.rrd"
    conn = connection(vehicle)
    try:
        summary = run_mission(conn, trajectory_items("linear"), out, LABELS, with_truth=True)
    finally:
        conn.close()
    assert vehicle.arm_commands == [True, False]  # armed for the mission, disarmed at its end
    assert len(vehicle.items) == len(trajectory_items("linear"))
    recorded = [k for k in range(START, START + STEPS) if k != LOST]
    assert summary["steps"] == STEPS
    assert summary["telemetry_samples"] == STEPS - 1
    assert summary["sim_time_s"] == pytest.approx(STEPS * DT_S)
    assert summary["final_error_m"] == 5.0
    assert summary["max_abs_tau_u_N"] == 2.0 * (STEPS - 1)
    assert summary["mean_K_total_J"] == 0.5
    assert summary["N"] == [2.0, 3.0, 4.0] and summary["Y23"] == 0.5
    assert summary["Yinv_norm"] == 1.5

    data = read_recording(out)
    x = data.scalars["errors/position/x"]
    np.testing.assert_array_equal(x.step, recorded)
    np.testing.assert_array_equal(x.sim_time_ns, np.array(recorded) * DT_US * 1000)
    np.testing.assert_array_equal(x.values, 3.0)
    np.testing.assert_array_equal(data.scalars["control/tau_u"].values,
                                  [2.0 * (k - START) for k in recorded])
    np.testing.assert_array_equal(data.scalars["truth/current/x"].values,
                                  [0.125 * k for k in recorded])
    np.testing.assert_array_equal(data.scalars["state/hand/x"].values,
                                  [0.25 * k for k in recorded])
    assert data.event_texts == ["halfway"]
    assert data.events[0].sim_time_s == pytest.approx(10 * DT_S)
    assert data.run_info["steps"] == STEPS and data.run_info["telemetry_lost"] == 1
    assert data.recording_name == "fake linear qv"


def test_a_fleet_of_two_records_each_vehicle_in_its_tree(tmp_path: Path) -> None:
    vehicles = [fake(1, scale=1.0), fake(2, scale=2.0)]
    conns = [connection(v, i + 1) for i, v in enumerate(vehicles)]
    out = tmp_path / "two.rrd"
    try:
        summaries = fly_fleet(
            [FleetMember(c, trajectory_items("linear"), {**LABELS, "vehicle": f"fake{i}"},
                         with_truth=True) for i, c in enumerate(conns)],
            out, progress=False)
    finally:
        for c in conns:
            c.close()
    assert [s["vehicle"] for s in summaries] == ["fake0", "fake1"]
    assert [s["final_error_m"] for s in summaries] == [5.0, 10.0]
    assert [s["telemetry_samples"] for s in summaries] == [STEPS, STEPS]
    assert all(v.arm_commands == [True, False] for v in vehicles)
    data = read_recording(out)
    assert data.vehicle_trees == ["vehicle_1", "vehicle_2"]
    for tree, scale in (("vehicle_1", 1.0), ("vehicle_2", 2.0)):
        part = data.vehicle(tree)
        np.testing.assert_array_equal(part.scalars["errors/position/y"].values, 4.0 * scale)
        np.testing.assert_array_equal(part.scalars["qv/K"].step, range(START, START + STEPS))
        assert part.run_info["system_id"] == int(tree[-1])


def test_a_flight_whose_steps_stop_disarms_and_keeps_its_recording(tmp_path: Path) -> None:
    """The records stop before the mission completes: the run stalls, disarms on its way out,
    and the file holds every step that came."""
    last = START + 30
    vehicle = fake(lost=set(range(last, START + STEPS + 3)))
    out = tmp_path / "stalled.rrd"
    conn = connection(vehicle)
    try:
        with pytest.raises(GroundStationError, match=r"no new control step for 0\.2 s"):
            run_mission(conn, trajectory_items("linear"), out, LABELS, with_truth=True,
                        stall_timeout_s=0.2)
    finally:
        conn.close()
    assert vehicle.arm_commands == [True, False]
    data = read_recording(out)
    np.testing.assert_array_equal(data.scalars["qv/K"].step, range(START, last))
    assert data.run_info["steps"] == last - START


def raw_record(name: bytes, time_usec: int, step: float) -> object:
    """A DEBUG_FLOAT_ARRAY as any sender may make it: `step` in field 0, whatever it is."""
    data = [step] + [0.0] * (FLOAT_ARRAY_LEN - 1)
    return mavlink.MAVLink_debug_float_array_message(time_usec, name, 0, data)


def test_bad_frames_from_the_vehicle_never_lose_the_recording(tmp_path: Path, capfd) -> None:
    """Mid-mission the vehicle's link carries records no step can be: a NaN step, a step past
    float32's exact integers (2^24), a step whose time is not step x DT_US (forged), and a
    truth record with a NaN step. Each is refused and counted, said once per cause; the
    recording holds exactly the clean run's steps and values."""
    bad_at = START + 10
    vehicle = fake(after={bad_at: [raw_record(b"QVTLM", 0, math.nan),
                                   raw_record(b"QVTLM", 0, 2.0**30),
                                   raw_record(b"QVTLM", 12345, float(bad_at + 1))]},
                   truth_after={bad_at: [raw_record(b"TRUTH", 0, math.nan)]})
    out = tmp_path / "bad.rrd"
    conn = connection(vehicle)
    try:
        summary = run_mission(conn, trajectory_items("linear"), out, LABELS, with_truth=True)
    finally:
        conn.close()
    assert summary["steps"] == STEPS and summary["telemetry_samples"] == STEPS
    data = read_recording(out)
    steps = list(range(START, START + STEPS))
    np.testing.assert_array_equal(data.scalars["errors/position/x"].step, steps)
    np.testing.assert_array_equal(data.scalars["control/tau_u"].values,
                                  [2.0 * (k - START) for k in steps])
    np.testing.assert_array_equal(data.scalars["truth/current/x"].values,
                                  [0.125 * k for k in steps])
    assert data.run_info["telemetry_lost"] == 0
    assert data.run_info["groundstation_faults"] == {"MSG": 4}
    said = [line for line in capfd.readouterr().err.splitlines() if "counted in ERR_MSG" in line]
    assert len(said) == 2  # one cause per link: the vehicle's records, the truth records
