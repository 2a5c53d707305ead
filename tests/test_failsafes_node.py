"""The node's other failsafes, sans-IO: the ground station lost (FS_GCS_ENABLE / FS_GCS_TMO, as
ArduPilot's FS_GCS_ENABLE and PX4's COM_DL_LOSS_T), numerical trouble (a state that is not
finite or diverges, a law whose output is not finite, the SITL's SIM_FAULT), and the mission
checks that keep the reference reachable (MIS_DIST_1WP, the top speed LIM_SURGE_N / d11)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.numeric_guard import DIVERGENCE_FACTOR
from groundstation.mission_client import MissionUploader
from tests.mavlink_helpers import (
    ARDUSUB_AUTO,
    ARDUSUB_MANUAL,
    ARDUSUB_POSHOLD,
    GCS_IDS,
    MISSION,
    START,
    VEHICLE,
    Harness,
    beat,
    home,
    joined_statustexts,
    m,
    statustexts,
    wp,
)

GCS_TMO_DEFAULT_S = 5.0


def gcs_heartbeat() -> object:
    return m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0,
                                       m.MAV_STATE_ACTIVE, 3)


def flying_the_mission(action: int | None = None) -> Harness:
    h = Harness()
    h.observe(0)
    assert h.param_set("FS_SITL_TMO", 60.0)  # the SITL's silence in these tests is not lost
    if action is not None:
        assert h.param_set("FS_GCS_ENABLE", action)
    h.gcs(gcs_heartbeat())
    assert h.upload(MISSION) == m.MAV_MISSION_ACCEPTED
    assert h.set_mode(ARDUSUB_AUTO).result == m.MAV_RESULT_ACCEPTED
    assert h.arm().result == m.MAV_RESULT_ACCEPTED
    for k in range(1, 5):
        h.observe(k)
    return h


def lost_texts(msgs: list) -> list[str]:
    return [t for t in joined_statustexts(msgs) if "Ground station" in t]


# --- ground station lost -----------------------------------------------------------------------


def test_the_default_holds_position_after_five_silent_seconds() -> None:
    h = flying_the_mission()
    heard = h.now
    assert h.node.next_deadline() <= heard + GCS_TMO_DEFAULT_S
    h.observe(5)
    assert not lost_texts(h.tick(heard + GCS_TMO_DEFAULT_S - 0.01)) and h.node.commander.mission
    out = h.tick(heard + GCS_TMO_DEFAULT_S)
    assert lost_texts(out) == ["Ground station lost: no HEARTBEAT for 5.0 s: holding position"]
    assert {x.severity for x in out if x.get_type() == "STATUSTEXT"
            and "Ground station" in str(x.text)} == {m.MAV_SEVERITY_CRITICAL}
    cmd = h.node.commander
    assert cmd.mode == ARDUSUB_POSHOLD and cmd.armed and cmd.mission is None
    # the hold point is the hand point where the vehicle is, l ahead of O
    h.observe(6)
    l_m = h.node.controller.cfg.hand_point_l_m
    np.testing.assert_allclose(h.node.commander.hold_point, [START[0] + l_m, START[1]], atol=1e-6)
    assert h.node.next_deadline() > heard + GCS_TMO_DEFAULT_S  # said once, no spinning


def test_the_hold_is_told_at_once_not_at_the_next_heartbeat() -> None:
    """The HEARTBEAT showing POSHOLD goes out with the tick that trips the failsafe (a ground
    station coming back learns the mode then, not up to a second later)."""
    h = flying_the_mission()
    heard = h.now
    for t in (0.5, 1.5, 2.5, 3.5, 4.5):  # the 1 Hz HEARTBEAT last went at 4.5 s: next at 5.5
        assert not lost_texts(h.tick(heard + t))
    out = h.tick(heard + GCS_TMO_DEFAULT_S)
    assert lost_texts(out)
    assert beat(out).custom_mode == ARDUSUB_POSHOLD


def test_the_return_is_reported_with_what_the_failsafe_did() -> None:
    h = flying_the_mission()
    heard = h.now
    h.tick(heard + 7.0)
    h.now = heard + 12.5
    replies = h.gcs(gcs_heartbeat())
    (text,) = lost_texts(replies)
    # 5 steps of 30 ms flown: the mission time when it tripped is 4 steps in
    assert text.startswith("Ground station back after 12.5 s; failsafe: holding position "
                           "since mission time 0.1")
    # the operator takes it from here, as in ArduPilot
    assert h.node.commander.mode == ARDUSUB_POSHOLD


def test_stop_disarms_and_continue_goes_on() -> None:
    stop = flying_the_mission(action=2)
    out = stop.tick(stop.now + GCS_TMO_DEFAULT_S)
    assert lost_texts(out) == ["Ground station lost: no HEARTBEAT for 5.0 s: stopped: disarmed"]
    assert not stop.node.commander.armed
    (actuator,) = stop.observe(5).to_sitl
    assert actuator.controls[:2] == [0.0, 0.0]
    go_on = flying_the_mission(action=0)
    out = go_on.tick(go_on.now + GCS_TMO_DEFAULT_S)
    assert lost_texts(out) == ["Ground station lost: no HEARTBEAT for 5.0 s: continuing"]
    assert go_on.node.commander.armed and go_on.node.commander.mission is not None
    assert go_on.node.commander.mode == ARDUSUB_AUTO


def test_no_heartbeat_ever_heard_never_trips_and_the_timeout_is_a_parameter() -> None:
    h = Harness()
    h.observe(0)
    assert h.param_set("FS_SITL_TMO", 60.0)
    assert h.set_mode(ARDUSUB_MANUAL).result == m.MAV_RESULT_ACCEPTED
    assert h.arm().result == m.MAV_RESULT_ACCEPTED
    assert not lost_texts(h.tick(h.now + 59.0)) and h.node.commander.armed
    assert h.param_set("FS_GCS_TMO", 1.5)
    h.gcs(gcs_heartbeat())
    heard = h.now
    h.tick(heard + 1.49)
    assert h.node.commander.mode == ARDUSUB_MANUAL
    assert lost_texts(h.tick(heard + 1.5))
    assert h.node.commander.mode == ARDUSUB_POSHOLD


def test_a_vehicles_heartbeat_is_not_a_ground_stations() -> None:
    h = flying_the_mission()
    heard = h.now
    h.now = heard + 4.0
    h.gcs(m.MAVLink_heartbeat_message(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                                      m.MAV_STATE_ACTIVE, 3))
    assert lost_texts(h.tick(heard + GCS_TMO_DEFAULT_S))


# --- numerical trouble -------------------------------------------------------------------------


def armed_in_auto_holding() -> Harness:
    h = Harness()
    h.observe(0)
    assert h.set_mode(ARDUSUB_POSHOLD).result == m.MAV_RESULT_ACCEPTED
    assert h.arm().result == m.MAV_RESULT_ACCEPTED
    h.observe(1)
    return h


def fault_texts(msgs: list) -> list[str]:
    return [t for t in joined_statustexts(msgs) if t.startswith("Numerical fault")]


def test_a_state_that_is_not_finite_is_held_with_zero_thrust() -> None:
    h = armed_in_auto_holding()
    out = h.observe(2, eta=(math.nan, 6.0, 0.0))
    (actuator,) = out.to_sitl
    assert actuator.controls[:2] == [0.0, 0.0]
    assert not actuator.mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    assert fault_texts(h._to_gcs(out.broadcast)) == [
        "Numerical fault: state not finite at step 2: disarmed"]
    assert beat(h.tick(h.now + 1.0)).system_status == m.MAV_STATE_CRITICAL
    np.testing.assert_array_equal(h.node.last_obs.eta, START)  # the last good state stands
    assert out.telemetry == []  # nothing invented for the bad step


def test_a_diverging_state_trips_at_the_speed_bound() -> None:
    """10x the steady surge speed T_max / d11 of the vehicle file."""
    bound = DIVERGENCE_FACTOR * VEHICLE.max_surge_force_N / VEHICLE.d11
    h = armed_in_auto_holding()
    h.observe(2, nu_r=(0.99 * bound, 0.0, 0.0))
    assert h.node.commander.armed
    out = h.observe(3, nu_r=(1.01 * bound, 0.0, 0.0))
    (text,) = fault_texts(h._to_gcs(out.broadcast))
    assert text.startswith("Numerical fault: state diverging: |u| = ") and "disarmed" in text
    ack, replies = h.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("state diverging" in t for t in statustexts(replies))
    h.observe(4)  # back within bounds: it may be armed again, and the fault is cleared
    assert h.arm().result == m.MAV_RESULT_ACCEPTED
    assert beat(h.tick(h.now + 0.1)).system_status == m.MAV_STATE_ACTIVE


class Singular:
    """The node's controller, but its law's force comes out NaN (a singular law)."""

    def __init__(self, controller: object) -> None:
        self._controller = controller

    def __getattr__(self, name: str) -> object:
        return getattr(self._controller, name)

    def step_result(self, *args, **kwargs):
        return self._controller.step_result(*args, **kwargs)._replace(f=(math.nan, 1.0))


def test_a_law_whose_output_is_not_finite_commands_nothing() -> None:
    h = armed_in_auto_holding()
    h.node.controller = Singular(h.node.controller)
    out = h.observe(2)
    (actuator,) = out.to_sitl
    assert actuator.controls[:2] == [0.0, 0.0]
    assert not actuator.mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    assert fault_texts(h._to_gcs(out.broadcast)) == [
        "Numerical fault: control law output not finite (singular) at step 2: disarmed"]


def test_the_sitls_fault_disarms() -> None:
    h = armed_in_auto_holding()
    said = h._to_gcs(h.node.on_sitl_fault(2).broadcast)
    assert fault_texts(said) == [
        "Numerical fault: SITL could not integrate step 2 (state not finite): disarmed"]
    assert not h.node.commander.armed


# --- missions the vehicle can fly --------------------------------------------------------------


def upload_texts(h: Harness, items: list) -> tuple[int | None, list[str]]:
    """The upload's result and the STATUSTEXTs the ground station got on the way."""
    transfer = MissionUploader(items, 1, 1, own_ids=GCS_IDS)
    pending, seen = transfer.start(h.now), []
    while pending:
        replies = []
        for msg in pending:
            replies += h.gcs(msg)
        seen += joined_statustexts(replies)
        pending = [r for reply in replies for r in transfer.handle(reply, h.now)]
    return transfer.result, seen


def test_a_first_waypoint_beyond_mis_dist_1wp_is_refused_with_distance_and_time() -> None:
    h = Harness()
    h.observe(0)
    assert h.upload(MISSION) == m.MAV_MISSION_ACCEPTED
    far = [home(), wp(1, 100_000.0, 6.0)]
    result, texts = upload_texts(h, far)
    assert result == m.MAV_MISSION_DENIED
    # the hand point starts at (-0.7, 6.0): 100,000.7 m away; top speed 5000 N / 725 kg/s
    top = VEHICLE.max_surge_force_N / VEHICLE.d11
    assert (f"Mission refused: item 1: first waypoint 100001 m away, over MIS_DIST_1WP 1000 m "
            f"(at least {100_000.7 / top:.0f} s at the top speed {top:.2f} m/s)") in texts
    # the mission in force is intact (`current` marks the item in force, not part of the plan)
    assert [replace(i, current=0) for i in h.download()] == MISSION
    assert h.upload([home(), wp(1, 999.0 - 0.7, 6.0)]) == m.MAV_MISSION_ACCEPTED
    assert h.param_set("MIS_DIST_1WP", 0.0)
    assert h.upload(far) == m.MAV_MISSION_ACCEPTED


def test_wp_speed_beyond_the_top_speed_is_refused_and_replans_keep_within_it() -> None:
    top = VEHICLE.max_surge_force_N / VEHICLE.d11
    h = Harness()
    h.observe(0)
    replies = h.param_set("WP_SPEED", top * 1.01)
    (value,) = [r for r in replies if r.get_type() == "PARAM_VALUE"]
    assert value.param_value == pytest.approx(0.5)  # the old value, echoed
    assert any("beyond the vehicle's top speed" in t for t in statustexts(replies))
    assert h.upload(MISSION) == m.MAV_MISSION_ACCEPTED
    h.param_set("WP_SPEED", 1.0)  # the stored mission is replanned at the new speed
    assert h.node.commander.plan.times_s[1] == pytest.approx(0.5 / 1.0)
    # lowering the surge limit below what WP_SPEED needs is refused, nothing half-applied
    replies = h.param_set("LIM_SURGE_N", 0.5 * VEHICLE.d11)
    assert any("LIM_SURGE_N refused" in t for t in statustexts(replies))
    assert h.node.params["LIM_SURGE_N"] == VEHICLE.max_surge_force_N
    assert h.node.controller.cfg.limits[0] == VEHICLE.max_surge_force_N


def test_a_reposition_beyond_mis_dist_1wp_is_denied() -> None:
    """MAV_CMD_DO_REPOSITION to a point 0.1 deg of latitude north (about 11 km): denied, the mode
    unchanged; 0.001 deg (about 111 m) is taken."""
    from tests.mavlink_helpers import ORIGIN

    h = Harness()
    h.observe(0)
    ack, replies = h.command(m.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan,
                             ORIGIN.lat_deg + 0.1, ORIGIN.lon_deg, 0)
    assert ack.result == m.MAV_RESULT_DENIED
    assert any("over MIS_DIST_1WP 1000 m" in t for t in joined_statustexts(replies))
    assert h.node.commander.mode == ARDUSUB_MANUAL
    ack, _ = h.command(m.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan,
                       ORIGIN.lat_deg + 0.001, ORIGIN.lon_deg, 0)
    assert ack.result == m.MAV_RESULT_ACCEPTED


def test_set_mode_with_parameters_that_are_not_numbers_is_denied() -> None:
    h = Harness()
    ack, replies = h.command(m.MAV_CMD_DO_SET_MODE, math.nan, 19)
    assert ack.result == m.MAV_RESULT_DENIED
    assert any("must be numbers" in t for t in joined_statustexts(replies))
