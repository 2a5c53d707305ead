"""Streams (autopilot.streams; the builders of autopilot.message_builders and
autopilot.step_record): the default rates, MAV_CMD_SET_MESSAGE_INTERVAL per link (MAVLink:
interval in us, -1 = off, 0 = the default rate; the interval applies to the link the command came
on), MESSAGE_INTERVAL (-1 off, 0 not available, else the interval), and the message builders
against hand-computed numbers (R(psi) for NED velocities, cdeg headings, degE7 positions from the
WGS-84 series for the length of a degree). Ticks fall on a grid of 1/64 s, on which every interval
here is a whole number of ticks, exactly."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from autopilot.laws.qv import qv_model
from autopilot.mavlink.commands import CommandParams, CommandRejected
from autopilot.message_builders import BUILDERS
from autopilot.outbox import Outbox
from autopilot.step_record import telemetry_message
from autopilot.streams import SITL_READY, Streams
from autopilot.tracking import ControlOutput
from autopilot.vehicle_status import VehicleStatus
from tests.mavlink_helpers import (
    DT_US,
    ORIGIN,
    VEHICLE,
    VEHICLE_IDS,
    Harness,
    m,
    metres_per_degree,
    received,
)
from wire.codec import Codec, decode_char_field
from wire.links import RxCounters
from wire.messages import Observation
from wire.planner import Reference
from wire.records import TELEMETRY

QV = qv_model(VEHICLE.M)
TICK_S = 1 / 64
OBS = Observation(step=411, time_usec=12_345_678, eta=np.array([100.0, 50.0, 3 * math.pi / 4]),
                  nu_r=np.array([1.0, 0.5, 0.1]))
ATTITUDE, LOCAL, GLOBAL = (m.MAVLINK_MSG_ID_ATTITUDE, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                           m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
HEARTBEAT, FLOAT_ARRAY = m.MAVLINK_MSG_ID_HEARTBEAT, m.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY


def snapshot(obs: Observation | None = OBS, *, armed: bool = False, dt_us: int = DT_US,
             mission: bool = True) -> VehicleStatus:
    # with a mission: item 1 of 3 current, running
    return VehicleStatus(mode=19, armed=armed, origin=ORIGIN, qv=QV, dt_us=dt_us, obs=obs,
                         mission_items=3 if mission else 0, mission_seq=1,
                         mission_running=mission)


def command(cmd: int, *params: float, link: int | None = 0) -> CommandParams:
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    return CommandParams(cmd, *p, frame=None, source_system=255, source_component=190,
                         confirmation=0, link=link)


def set_interval(streams: Streams, msg_id: float, interval_us: float, link: int = 0) -> int:
    return streams.set_message_interval(
        command(m.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us, link=link))


def interval_of(streams: Streams, msg_id: int, link: int = 0, dt_us: int = DT_US) -> int:
    outcome = streams.get_message_interval(command(m.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id,
                                                   link=link), dt_us)
    assert outcome.result == m.MAV_RESULT_ACCEPTED
    (msg,) = outcome.messages
    assert msg.get_type() == "MESSAGE_INTERVAL" and msg.message_id == msg_id
    return msg.interval_us


def run(streams: Streams, seconds: float, snap: VehicleStatus | None = None) -> list[Outbox]:
    snap = snapshot() if snap is None else snap
    return [streams.tick(k * TICK_S, lambda: snap) for k in range(round(seconds / TICK_S) + 1)]


def counts(outs: list[Outbox], link: int) -> Counter:
    return Counter(msg.get_type() for out in outs for msg in received(out, link))


# --- rates -------------------------------------------------------------------------------------


def test_default_rates_over_ten_seconds_on_every_link() -> None:
    outs = run(Streams(), 10.0)
    got = counts(outs, 0)
    # ticks at 0 and at the end both count: 1 Hz -> 11, 4 Hz -> 41, every 5 s -> 3;
    # NAMED_VALUE_INT: DT_US, RX_BAD, RX_DROP, RX_SIGN
    assert got == Counter({
        "HEARTBEAT": 11, "SYS_STATUS": 11, "NAMED_VALUE_FLOAT": 5 * 11, "NAMED_VALUE_INT": 4 * 11,
        "ATTITUDE": 41, "LOCAL_POSITION_NED": 41, "GLOBAL_POSITION_INT": 41,
        "MISSION_CURRENT": 41, "GPS_GLOBAL_ORIGIN": 3, "HOME_POSITION": 3,
    })
    assert all(out.to_link == [] and out.broadcast_except == [] for out in outs)  # broadcasts
    assert counts(outs, 7) == got


def test_nothing_to_say_is_skipped_but_stays_scheduled() -> None:
    streams = Streams()
    got = counts(run(streams, 1.0, snapshot(None, mission=False)), 0)
    # NAMED_VALUE_INT: the receive counters RX_BAD, RX_DROP, RX_SIGN (DT_US is not known yet)
    assert got == Counter({"HEARTBEAT": 2, "SYS_STATUS": 2, "NAMED_VALUE_FLOAT": 10,
                           "NAMED_VALUE_INT": 6, "GPS_GLOBAL_ORIGIN": 1, "HOME_POSITION": 1})
    assert streams.next_deadline() == 1.25  # the 4 Hz streams' next slot, though none was sent


def test_an_interval_applies_to_the_asking_link_only() -> None:
    streams = Streams()
    assert set_interval(streams, ATTITUDE, 125_000, link=2) == m.MAV_RESULT_ACCEPTED
    outs = run(streams, 1.0)
    assert counts(outs, 2)["ATTITUDE"] == 9  # 8 Hz: 0, 0.125, ..., 1
    assert counts(outs, 0)["ATTITUDE"] == 5  # the default 4 Hz: 0, 0.25, ..., 1
    assert counts(outs, 2)["LOCAL_POSITION_NED"] == 5  # the others unchanged on link 2
    assert all(msg.get_type() != "ATTITUDE" for out in outs for msg in out.broadcast)


def test_minus_one_stops_a_message_on_that_link_and_zero_restores_the_default() -> None:
    streams = Streams()
    set_interval(streams, HEARTBEAT, -1, link=1)
    assert interval_of(streams, HEARTBEAT, link=1) == -1
    outs = run(streams, 2.0)
    assert counts(outs, 1)["HEARTBEAT"] == 0
    assert counts(outs, 0)["HEARTBEAT"] == 3
    set_interval(streams, HEARTBEAT, 0, link=1)
    assert interval_of(streams, HEARTBEAT, link=1) == 1_000_000
    outs = [streams.tick(2.0 + k * TICK_S, snapshot) for k in range(1, 64 * 2 + 1)]
    assert counts(outs, 1)["HEARTBEAT"] == 2  # at 3 and 4 s, with every other link
    assert all(out.broadcast_except == [] for out in outs)


def test_message_interval_reports_what_is_in_force() -> None:
    streams = Streams()
    assert interval_of(streams, ATTITUDE) == 250_000
    assert interval_of(streams, HEARTBEAT) == 1_000_000
    assert interval_of(streams, m.MAVLINK_MSG_ID_HOME_POSITION) == 5_000_000
    set_interval(streams, ATTITUDE, 200_000, link=3)
    assert interval_of(streams, ATTITUDE, link=3) == 200_000
    assert interval_of(streams, ATTITUDE, link=0) == 250_000
    # MESSAGE_INTERVAL: 0 = not available (this autopilot never streams BATTERY_STATUS)
    assert interval_of(streams, m.MAVLINK_MSG_ID_BATTERY_STATUS) == 0


def test_the_per_step_record_interval_is_in_whole_steps_of_the_step_in_force() -> None:
    streams = Streams(telemetry_links=[1])
    assert interval_of(streams, FLOAT_ARRAY, link=0) == -1  # not asked for on link 0
    assert interval_of(streams, FLOAT_ARRAY, link=1) == 30_000  # an API link: every step
    set_interval(streams, FLOAT_ARRAY, 100_000, link=0)
    assert interval_of(streams, FLOAT_ARRAY, link=0) == 90_000  # round(3.33) = 3 steps of 30 ms
    assert interval_of(streams, FLOAT_ARRAY, link=0, dt_us=60_000) == 120_000  # round(1.67) = 2
    assert streams.telemetry_targets(6, 30_000) == [0, 1]
    assert streams.telemetry_targets(7, 30_000) == [1]
    set_interval(streams, FLOAT_ARRAY, -1, link=1)
    assert streams.telemetry_links == {0}


def test_message_interval_cannot_name_a_message_beyond_its_uint16_field() -> None:
    with pytest.raises(CommandRejected) as info:
        Streams().get_message_interval(command(m.MAV_CMD_GET_MESSAGE_INTERVAL, 70_000), DT_US)
    assert info.value.result == m.MAV_RESULT_DENIED


def test_request_message_244_answers_message_interval_of_param2() -> None:
    outcome = Streams().request_message(
        command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_MESSAGE_INTERVAL, LOCAL), snapshot())
    (msg,) = outcome.messages
    assert (msg.get_type(), msg.message_id, msg.interval_us) == ("MESSAGE_INTERVAL", 32, 250_000)


@pytest.mark.parametrize(("msg_id", "interval_us", "result"), [
    (m.MAVLINK_MSG_ID_BATTERY_STATUS, 100_000, m.MAV_RESULT_UNSUPPORTED),  # not streamed
    (ATTITUDE, -5, m.MAV_RESULT_DENIED),  # -1 is the only negative interval
    (ATTITUDE, math.nan, m.MAV_RESULT_DENIED),
    (FLOAT_ARRAY, -2, m.MAV_RESULT_DENIED),
    (math.nan, 100_000, m.MAV_RESULT_DENIED),  # not a message id
    (30.5, 100_000, m.MAV_RESULT_DENIED),
])
def test_refused_intervals_say_why(msg_id: float, interval_us: float, result: int) -> None:
    streams = Streams()
    with pytest.raises(CommandRejected) as info:
        set_interval(streams, msg_id, interval_us)
    assert info.value.result == result
    assert interval_of(streams, ATTITUDE) == 250_000


def test_a_tiny_interval_is_held_to_100_hz() -> None:
    streams = Streams()
    set_interval(streams, ATTITUDE, 1, link=0)
    assert interval_of(streams, ATTITUDE) == 10_000
    streams.tick(3.0, snapshot)
    assert streams.next_deadline() == pytest.approx(3.01)


@pytest.mark.parametrize("asked", [None, 10_000, -1])
def test_after_any_tick_the_next_deadline_is_in_the_future(asked: int | None) -> None:
    streams = Streams()
    if asked is not None:
        for msg_id in (HEARTBEAT, ATTITUDE, m.MAVLINK_MSG_ID_HOME_POSITION):
            set_interval(streams, msg_id, asked, link=0)
    for now in (0.0, 0.3, 1.7, 5.2, 1e6):
        streams.tick(now, snapshot)
        assert streams.next_deadline() > now


def test_send_soon_brings_the_sitl_ready_messages_forward() -> None:
    streams = Streams()
    streams.tick(0.0, snapshot)
    assert counts([streams.tick(0.1, snapshot)], 0) == Counter()
    streams.send_soon(SITL_READY)
    got = counts([streams.tick(0.1, snapshot)], 0)
    assert got == Counter({"HEARTBEAT": 1, "SYS_STATUS": 1, "NAMED_VALUE_FLOAT": 5,
                           "NAMED_VALUE_INT": 4})


# --- through the node --------------------------------------------------------------------------


def test_the_node_streams_local_position_at_the_rate_a_link_asked_for() -> None:
    h = Harness()
    h.observe(0)
    ack, _ = h.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, LOCAL, 500_000, link=2)
    assert ack.result == m.MAV_RESULT_ACCEPTED  # it used to be UNSUPPORTED
    outs = [h.node.tick(k * TICK_S) for k in range(65)]
    assert counts(outs, 2)["LOCAL_POSITION_NED"] == 3  # 2 Hz over [0, 1]
    assert counts(outs, 0)["LOCAL_POSITION_NED"] == 5  # 4 Hz


def test_get_message_interval_is_acked_then_answered_on_the_asking_link() -> None:
    h = Harness()
    h.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, FLOAT_ARRAY, 100_000, link=1)
    h.node.set_dt_us(50_000)  # the SITL's step: 100 ms is 2 of its steps
    ack, replies = h.command(m.MAV_CMD_GET_MESSAGE_INTERVAL, FLOAT_ARRAY, link=1)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    assert [r.get_type() for r in replies] == ["COMMAND_ACK", "MESSAGE_INTERVAL"]
    assert (replies[1].message_id, replies[1].interval_us) == (350, 100_000)
    _, replies = h.command(m.MAV_CMD_GET_MESSAGE_INTERVAL, FLOAT_ARRAY, link=0)
    assert replies[1].interval_us == -1


# --- builders ----------------------------------------------------------------------------------


def build(msg_id: int, snap: VehicleStatus | None = None) -> list:
    """The messages as a ground station decodes them (float32 fields)."""
    tx, rx = Codec(*VEHICLE_IDS), Codec(255, 190)
    snap = snapshot() if snap is None else snap
    return [rx.decode(tx.encode(msg))[0] for msg in BUILDERS[msg_id](snap)]


def test_position_messages_from_hand_computed_numbers() -> None:
    # psi = 135 deg, (u, v) = (1, 0.5): north = cos 135 - 0.5 sin 135 = -1.0606602,
    # east = sin 135 + 0.5 cos 135 = 0.3535534
    (local,) = build(LOCAL)
    assert local.time_boot_ms == 12_345  # 12_345_678 us
    assert (local.x, local.y, local.z) == (100.0, 50.0, 0.0)
    assert (local.vx, local.vy, local.vz) == pytest.approx((-1.0606602, 0.3535534, 0.0), abs=1e-6)
    (glob,) = build(GLOBAL)
    north_per_deg, east_per_deg = metres_per_degree(ORIGIN.lat_deg)
    assert glob.lat == pytest.approx(368_000_000 + 100 / north_per_deg * 1e7, abs=1)  # +9011
    assert glob.lon == pytest.approx(-1_219_000_000 + 50 / east_per_deg * 1e7, abs=1)  # +5603
    assert (glob.vx, glob.vy, glob.vz) == (-106, 35, 0)  # cm/s
    assert glob.hdg == 13_500 and glob.alt == 0 and glob.relative_alt == 0
    (att,) = build(ATTITUDE)
    assert att.yaw == pytest.approx(3 * math.pi / 4) and att.yawspeed == pytest.approx(0.1)
    assert (att.roll, att.pitch) == (0.0, 0.0)


@pytest.mark.parametrize(("psi", "hdg"), [(-math.pi / 2, 27_000), (-1e-4, 35_999), (-1e-9, 0),
                                          (math.pi, 18_000)])
def test_heading_is_in_centidegrees_0_to_35999(psi: float, hdg: int) -> None:
    obs = Observation(0, 0, np.array([0.0, 0.0, psi]), np.zeros(3))
    (glob,) = build(GLOBAL, snapshot(obs))
    assert glob.hdg == hdg


def test_sys_status_and_heartbeat_follow_the_sitl_and_arming() -> None:
    # common.xml MAV_SYS_STATUS_SENSOR: 3D_MAG 4, GPS 32, MOTOR_OUTPUTS 32768
    (before,) = build(m.MAVLINK_MSG_ID_SYS_STATUS, snapshot(None))
    (after,) = build(m.MAVLINK_MSG_ID_SYS_STATUS)
    assert before.onboard_control_sensors_present == 32_804 == after.onboard_control_sensors_enabled
    assert (before.onboard_control_sensors_health, after.onboard_control_sensors_health) == (
        0, 32_804)
    assert (after.current_battery, after.battery_remaining) == (-1, -1)
    states = [build(HEARTBEAT, s)[0].system_status
              for s in (snapshot(None), snapshot(), snapshot(armed=True))]
    assert states == [m.MAV_STATE_BOOT, m.MAV_STATE_STANDBY, m.MAV_STATE_ACTIVE]


def test_model_constants_follow_from_the_masses() -> None:
    v = VEHICLE
    y23 = -v.m23 / v.m22
    expected = {"QV_N1": v.m11, "QV_N2": v.m22, "QV_N3": v.m33 - v.m23 ** 2 / v.m22,
                "QV_Y23": y23,
                # the largest singular value of [[1, -Y23], [0, 1]]
                "QV_YINV": (abs(y23) + math.sqrt(y23 ** 2 + 4)) / 2}
    got = {decode_char_field(x.name): x.value for x in build(m.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT)}
    assert got == pytest.approx(expected, rel=1e-6)
    dt, *_ = build(m.MAVLINK_MSG_ID_NAMED_VALUE_INT, snapshot(dt_us=45_000))
    assert (decode_char_field(dt.name), dt.value, dt.time_boot_ms) == ("DT_US", 45_000, 12_345)
    assert [decode_char_field(x.name) for x in build(m.MAVLINK_MSG_ID_NAMED_VALUE_INT,
                                                     snapshot(None))] == [
        "RX_BAD", "RX_DROP", "RX_SIGN"]


def test_the_receive_counters_are_in_sys_status_and_named_values() -> None:
    """SYS_STATUS (MAVLink common.xml): errors_comm all thrown away, errors_count1 bad
    datagrams, errors_count2 strangers' datagrams, errors_count3 refused by signing,
    drop_rate_comm bad frames in c%, saturating at uint16; NAMED_VALUE_INT RX_* as int32."""
    rx = RxCounters(frames=300, bad_frames=100, bad_datagrams=70, dropped_datagrams=70_000,
                    signing_refused=9)
    (status,) = build(m.MAVLINK_MSG_ID_SYS_STATUS, replace(snapshot(), rx=rx))
    assert (status.errors_comm, status.errors_count1, status.errors_count2,
            status.errors_count3) == (65535, 70, 65535, 9)
    assert status.drop_rate_comm == 2500  # 100 of 400 frames
    named = {decode_char_field(x.name): x.value
             for x in build(m.MAVLINK_MSG_ID_NAMED_VALUE_INT, replace(snapshot(), rx=rx))}
    assert (named["RX_BAD"], named["RX_DROP"], named["RX_SIGN"]) == (70, 70_000, 9)


def test_the_per_step_record_carries_the_controller_only_when_one_ran() -> None:
    diag = type("Diag", (), {"K_J": [1.0, 2.0, 3.0], "K_total_J": 6.0, "delta_zeta2_m_s": 0.25,
                             "K_ned_J": [4.0, 5.0], "zeta": [0.5, 0.75, 0.125]})()
    status = {"mission_time_s": 1.5, "mission_seq": 4, "mission_state": 3, "law": 1,
              "mode": 3, "armed": 1.0}
    hand = np.array([101.0, 51.0])
    args = dict(psi_unwrapped_rad=8.5, hand_m=hand, f=np.array([200.0, -40.0]), s_f=0.5,
                diag=diag, status=status)
    idle = TELEMETRY.decode(telemetry_message(OBS, control=None, **args))
    assert (idle["hand_d_x_m"], idle["hand_d_y_m"]) == (101.0, 51.0)
    assert idle["dxi1_m"] == idle["current_est_x_m_s"] == idle["saturated"] == 0.0
    result = ControlOutput(f=np.array([200.0, -40.0]), f_unsat=np.zeros(2), saturated=True,
                           xi=np.zeros(4), errors=np.array([0.25, -0.5, 0.125, 2.0]),
                           current_estimate=np.array([0.0625, -0.03125]), mu=np.zeros(2))
    ref = Reference(p=np.array([99.5, 50.5]), v=np.zeros(2), a=np.zeros(2))
    run_ = TELEMETRY.decode(telemetry_message(OBS, control=(ref, result), **args))
    assert (run_["hand_d_x_m"], run_["hand_d_y_m"]) == (99.5, 50.5)
    assert [run_[f"dxi{i}_{u}"] for i, u in ((1, "m"), (2, "m"), (3, "m_s"), (4, "m_s"))] == [
        0.25, -0.5, 0.125, 2.0]
    assert (run_["current_est_x_m_s"], run_["current_est_y_m_s"], run_["saturated"]) == (
        0.0625, -0.03125, 1.0)
    for rec in (idle, run_):
        assert (rec["step"], rec["time_usec"], rec["psi_rad"]) == (411, 12_345_678, 8.5)
        assert (rec["tau_u_sf"], rec["tau_r_sf"]) == (100.0, -20.0)  # s_f * f
        assert (rec["K1_ned_J"], rec["K2_ned_J"], rec["mission_seq"], rec["mode"]) == (
            4.0, 5.0, 4, 3)
