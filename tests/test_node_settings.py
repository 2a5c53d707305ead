"""Autopilot node: parameters that are refused whole, limits below full scale, telemetry rates,
stick timeout and GUIDED targets (DO_REPOSITION, body-frame offsets)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from autopilot.sticks import MANUAL_TIMEOUT_S
from tests.mavlink_helpers import (
    ARDUSUB_GUIDED,
    ARDUSUB_MANUAL,
    CONTROL,
    MISSION,
    ORIGIN,
    START,
    VEHICLE,
    Harness,
    m,
    param_set,
    statustexts,
    telemetry,
)
from wire.codec import decode_char_field
from wire.vehicle import load_vehicle_file


def test_unusable_parameter_is_refused_and_nothing_changes() -> None:
    xx = Harness(load_vehicle_file("xx-auv"))  # Y23 = -5.2 / 94.1 = -0.0553
    old = xx.node.controller
    replies = xx.param_set("CTRL_HAND_L", 0.01)  # l + Y23 < 0: hand point behind the pivot
    value = next(r for r in replies if r.get_type() == "PARAM_VALUE")
    assert value.param_value == pytest.approx(1.5)  # the previous value, still in force
    assert xx.node.params["CTRL_HAND_L"] == pytest.approx(1.5)
    assert xx.node.controller is old
    assert any("CTRL_HAND_L refused" in t for t in statustexts(replies))
    replies = xx.param_set("CTRL_HAND_L", 0.06)  # l + Y23 = 0.0047 > 0: usable
    assert xx.node.controller.cfg.hand_point_l_m == pytest.approx(0.06)


def test_param_value_after_set_goes_to_every_link() -> None:
    h = Harness()
    (rx,) = h.vehicle_rx.decode(h.gcs_tx.encode(param_set("CTRL_KV_X", 5.0)))
    out = h.node.on_gcs_from(1, rx, h.now)
    assert [r for r in out.broadcast if r.get_type() == "PARAM_VALUE"]
    assert not [r for _, r in out.to_link if r.get_type() == "PARAM_VALUE"]


def test_unstable_gains_are_accepted_with_a_warning() -> None:
    h = Harness()
    replies = h.param_set("CTRL_KI_X", 10.0)  # k_v k_p = 4 < 10: Routh-Hurwitz fails
    assert h.node.controller.cfg.gains.ki_x == 10.0
    assert any("x loop unstable" in t for t in statustexts(replies))


def test_surge_limit_below_full_scale_saturates_not_rescales() -> None:
    h = Harness()
    h.param_set("LIM_SURGE_N", 1000.0)
    h.observe(0)
    h.set_mode(ARDUSUB_MANUAL)
    h.arm()
    h.gcs(m.MAVLink_manual_control_message(1, 1000, 0, 500, 0, 0))
    out = h.observe(0)
    (act,) = out.to_sitl
    # full stick wants 5000 N; the limit clips it to 1000 N, sent as 1000 / 5000 of full scale
    assert act.controls[0] == pytest.approx(1000.0 / VEHICLE.max_surge_force_N)
    assert telemetry(out)["tau_u_N"] == pytest.approx(1000.0)
    assert telemetry(out)["tau_u_sf"] == pytest.approx(1000.0 * CONTROL.s_f)
    refused = h.param_set("LIM_SURGE_N", 2 * VEHICLE.max_surge_force_N)
    assert any("refused" in t for t in statustexts(refused))


def test_sticks_time_out() -> None:
    h = Harness()
    h.observe(0)
    h.set_mode(ARDUSUB_MANUAL)
    h.arm()
    h.gcs(m.MAVLink_manual_control_message(1, 500, 0, 500, 0, 0))
    (act,) = h.observe(1).to_sitl
    assert act.controls[0] == pytest.approx(0.5)
    h.now += MANUAL_TIMEOUT_S + 0.01  # no MANUAL_CONTROL for longer than the timeout
    (act,) = h.observe(2).to_sitl
    assert act.controls[0] == 0.0


def test_telemetry_interval_decimates_by_whole_steps() -> None:
    h = Harness()
    ack, _ = h.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, 350, 90_000.0, link=3)  # 3 steps
    assert ack.result == m.MAV_RESULT_ACCEPTED
    sent = [step for step in range(12)
            if 3 in h.node.telemetry_targets(h.observe(step).telemetry[0])]
    assert sent == [0, 3, 6, 9]
    ack, _ = h.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, 350, -5.0, link=3)
    assert ack.result == m.MAV_RESULT_DENIED


def test_telemetry_interval_asked_before_the_sitl_announces_its_step_uses_that_step() -> None:
    h = Harness()  # the node assumes the default 30 ms until the SITL says otherwise
    h.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, 350, 180_000.0, link=3)  # 6 steps of 30 ms
    h.node.set_dt_us(60_000)  # the SITL runs at 60 ms: 180 ms is 3 of its steps
    # the record's field 0 is its step number, all telemetry_targets reads of it
    every = [k for k in range(12) if 3 in h.node.telemetry_targets(SimpleNamespace(data=[k]))]
    assert every == [0, 3, 6, 9]


def test_reposition_switches_to_guided_and_holds_there() -> None:
    h = Harness()
    h.observe(0)
    lat, lon = ORIGIN.to_global(10.0, -4.0)
    replies = h.gcs(m.MAVLink_command_int_message(
        1, 1, m.MAV_FRAME_GLOBAL, m.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
        round(lat * 1e7), round(lon * 1e7), 0.0))
    (ack,) = [r for r in replies if r.get_type() == "COMMAND_ACK"]
    assert ack.result == m.MAV_RESULT_ACCEPTED
    assert h.node.commander.mode == ARDUSUB_GUIDED
    # degE7 quantisation: 1e-7 deg is about 1.1 cm
    np.testing.assert_allclose(h.node.commander.hold_point, [10.0, -4.0], atol=0.02)
    h.arm()
    tlm = telemetry(h.observe(1))
    assert (tlm["hand_d_x_m"], tlm["hand_d_y_m"]) == pytest.approx((10.0, -4.0), abs=0.02)


def test_body_frame_target_is_rotated_by_the_heading() -> None:
    h = Harness()
    psi = math.pi / 2  # facing east
    h.observe(0, eta=(START[0], START[1], psi))
    h.set_mode(ARDUSUB_GUIDED)
    h.gcs(m.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, m.MAV_FRAME_BODY_NED, 0b110111111000, 3.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
    hand = np.array([START[0], START[1] + CONTROL.hand_point_l_m])  # l ahead, facing east
    np.testing.assert_allclose(h.node.commander.hold_point, hand + np.array([0.0, 3.0]), atol=1e-5)
    replies = h.gcs(m.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, m.MAV_FRAME_LOCAL_ENU, 0, 1.0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert any("not supported" in decode_char_field(r.text) for r in replies
               if r.get_type() == "STATUSTEXT")


def test_a_late_old_observation_is_ignored_and_a_restart_resets() -> None:
    h = Harness()
    h.observe(0)
    h.set_mode(ARDUSUB_MANUAL)
    h.arm()
    for step in range(1, 6):
        h.observe(step)
    late = h.observe(3)  # a reordered datagram from the past
    assert late.to_sitl == [] and late.telemetry == []
    assert h.observe(6).to_sitl  # the lockstep goes on
    restart = h.observe(0)  # a restarted SITL counts from 0 again
    (actuator,) = restart.to_sitl  # answered, with no thrust: it waits for an arm
    assert actuator.controls[:2] == [0.0, 0.0]
    assert not actuator.mode & m.MAV_MODE_FLAG_SAFETY_ARMED and not h.node.commander.armed
    said = h._to_gcs(restart.broadcast)
    assert any(t.startswith("SITL step jumped to 0: state reset, disarm") for t in
               statustexts(said))


def test_mission_start_while_armed_starts_at_the_next_step() -> None:
    h = Harness()
    h.observe(0)
    assert h.upload(MISSION) == m.MAV_MISSION_ACCEPTED
    h.set_mode(ARDUSUB_MANUAL)
    h.arm()
    for step in range(1, 4):
        h.observe(step)  # step 3 is answered, armed, in MANUAL
    ack, _ = h.command(m.MAV_CMD_MISSION_START)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    tlm = telemetry(h.observe(4))
    assert tlm["mission_time_s"] == 0.0
    assert tlm["mission_state"] == m.MISSION_STATE_ACTIVE
    # the first waypoint of MISSION (after home) is (0, 6)
    assert (tlm["hand_d_x_m"], tlm["hand_d_y_m"]) == pytest.approx((0.0, 6.0), abs=1e-6)


def test_mission_start_needs_arming_and_a_mission() -> None:
    h = Harness()
    h.observe(0)
    ack, _ = h.command(m.MAV_CMD_MISSION_START)
    assert ack.result == m.MAV_RESULT_DENIED  # no mission
    h.upload(MISSION)
    ack, replies = h.command(m.MAV_CMD_MISSION_START)
    assert ack.result == m.MAV_RESULT_DENIED  # not armed
    assert any("arm first" in t for t in statustexts(replies))


@pytest.mark.parametrize(("name", "value"), [("CTRL_TYPE", 0.5), ("CTRL_EQ42", 0.3),
                                             ("CTRL_AW", 0.5)])
def test_switches_take_whole_numbers_only(name: str, value: float) -> None:
    h = Harness()
    before = h.node.params[name]
    replies = h.param_set(name, value)
    assert h.node.params[name] == before
    assert any(f"{name} refused" in t for t in statustexts(replies))

