"""The loop never dies, sans-IO: the node driven with encoded frames. Whatever raises while one
message, one record or one tick is handled is contained (counted per kind, streamed as
NAMED_VALUE_INT ERR_<kind> and SYS_STATUS errors_count4, said once per cause), and an exception
in the control step trips the numerical failsafe; every frame the node asks to send encodes.
Numbers are from the spec: float32's largest finite value is (2 - 2^-23) 2^127, MAVLink's enums
come from pymavlink's dialect."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from autopilot.outbox import Outbox
from autopilot.sitl_intake import SitlIntake
from sitl.lockstep import LockstepSimulator
from tests.mavlink_helpers import (
    ARDUSUB_GUIDED,
    ARDUSUB_POSHOLD,
    DT_US,
    GCS_IDS,
    VEHICLE_IDS,
    Harness,
    beat,
    joined_statustexts,
    m,
)
from wire.codec import Codec, decode_char_field
from wire.messages import actuator_message, dt_message, odometry_message

FLOAT32_MAX = (2 - 2**-23) * 2.0**127  # IEEE 754 binary32's largest finite value
ARMED = m.MAV_MODE_FLAG_SAFETY_ARMED


def float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def every_frame(out: Outbox) -> list:
    """Every message of an Outbox through a real encode and decode (raises if one cannot)."""
    msgs = [*out.to_sitl, *out.broadcast, *(msg for _, msg in out.to_link),
            *(msg for _, msg in out.broadcast_except), *out.telemetry]
    tx, rx = Codec(*VEHICLE_IDS), Codec(*GCS_IDS)
    decoded = [d for msg in msgs for d in rx.decode(tx.encode(msg))]
    assert len(decoded) == len(msgs)
    return decoded


def named_ints(h: Harness, now_s: float) -> dict[str, int]:
    """The NAMED_VALUE_INTs of a tick (its 1 Hz stream made due)."""
    h.node.streams.send_soon([m.MAVLINK_MSG_ID_NAMED_VALUE_INT, m.MAVLINK_MSG_ID_SYS_STATUS])
    got = h.tick(now_s)
    values = {decode_char_field(x.name): x.value for x in got
              if x.get_type() == "NAMED_VALUE_INT"}
    (status,) = [x for x in got if x.get_type() == "SYS_STATUS"]
    values["errors_count4"] = status.errors_count4
    return values


class Broken:
    """The node's controller with one method replaced by one that raises `exc`."""

    def __init__(self, controller: object, method: str, exc: Exception) -> None:
        self._controller, self._method, self._exc = controller, method, exc

    def __getattr__(self, name: str) -> object:
        if name == self._method:
            def raising(*args: object, **kwargs: object) -> None:
                raise self._exc
            return raising
        return getattr(self._controller, name)


def guided_armed() -> Harness:
    h = Harness()
    h.observe(0)
    assert h.param_set("FS_SITL_TMO", 60.0)  # the SITL's silence in these tests is not lost
    assert h.set_mode(ARDUSUB_GUIDED).result == m.MAV_RESULT_ACCEPTED
    assert h.arm().result == m.MAV_RESULT_ACCEPTED
    h.observe(1)
    return h


def body_target(x: float, y: float) -> object:
    return m.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, m.MAV_FRAME_BODY_NED, 0b110111111000, x, y, 0, 0, 0, 0, 0, 0, 0, 0, 0)


# --- the known crash -------------------------------------------------------------------------


def test_the_float32_max_body_target_is_refused_and_every_frame_encodes() -> None:
    h = guided_armed()
    held = h.node.commander.hold_point.copy()
    replies = h.gcs(body_target(3.4e38, 3.4e38))
    # 3.4e38 m forward and right: sqrt(2) 3.4e38 m away, over MIS_DIST_1WP's default 1000 m
    (text,) = [t for t in joined_statustexts(replies) if t.startswith("position target")]
    assert text.startswith("position target refused: target ") and "over MIS_DIST_1WP" in text
    np.testing.assert_array_equal(h.node.commander.hold_point, held)
    for k in range(2, 50):
        every_frame(h.observe(k))  # the per-step records still pack
    assert h.node.commander.armed


def test_with_mis_dist_1wp_off_a_target_beyond_float32_is_refused_still() -> None:
    """Facing north-east (psi = 45 deg), 3.4e38 m forward and 3.4e38 m left point due east,
    sqrt(2) 3.4e38 = 4.8e38 m: beyond float32, whatever MIS_DIST_1WP says."""
    h = guided_armed()
    assert h.param_set("MIS_DIST_1WP", 0.0)
    h.observe(2, eta=(-2.0, 6.0, math.pi / 4))
    replies = h.gcs(body_target(3.4e38, -3.4e38))
    (text,) = [t for t in joined_statustexts(replies) if t.startswith("position target")]
    assert "beyond float32" in text


def test_with_mis_dist_1wp_off_a_huge_target_is_flown_and_its_records_pack() -> None:
    """Facing north, 3.4e38 m forward and 0 m right is within float32: taken (the operator
    turned the distance check off); the records carry it as float32 does, and every one packs
    (a value beyond float32 would be clipped where the record is made: test_faults)."""
    h = guided_armed()
    assert h.param_set("MIS_DIST_1WP", 0.0)
    assert not [t for t in joined_statustexts(h.gcs(body_target(3.4e38, 0.0)))
                if t.startswith("position target")]
    for k in range(2, 200):
        (record,) = [x for x in every_frame(h.observe(k)) if x.get_type() == "DEBUG_FLOAT_ARRAY"]
        assert all(math.isnan(v) or abs(v) <= FLOAT32_MAX for v in record.data)
    hand_d_x = record.data[10]  # wire.records.TELEMETRY: field 10 is hand_d_x_m
    assert hand_d_x == float32(3.4e38)  # the hand point (-0.7 m) is lost in float32's rounding
    assert h.node.faults.total == 0  # nothing had to be contained


# --- one message fails, the rest goes on ------------------------------------------------------


def test_a_message_whose_handling_raises_is_counted_said_once_and_the_node_goes_on(
        monkeypatch: pytest.MonkeyPatch) -> None:
    h = Harness()
    h.observe(0)

    def broken(*args: object) -> None:
        raise RuntimeError("a bug in SET_MODE")

    monkeypatch.setattr(h.node.commander, "set_mode", broken)
    set_mode = m.MAVLink_set_mode_message(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ARDUSUB_POSHOLD)
    first = joined_statustexts(h.gcs(set_mode))
    assert len(first) == 1 and "SET_MODE" in first[0] and "RuntimeError" in first[0]
    assert joined_statustexts(h.gcs(set_mode)) == []  # the same cause: counted, not said again
    counts = named_ints(h, h.now + 1.0)
    assert counts["ERR_MSG"] == 2 and counts["errors_count4"] == 2
    # everything else still works: a parameter read is answered
    got = h.gcs(m.MAVLink_param_request_read_message(1, 1, b"WP_SPEED", -1))
    assert [x.param_value for x in got if x.get_type() == "PARAM_VALUE"] == [0.5]


def test_a_command_whose_callback_raises_gets_one_ack_failed(
        monkeypatch: pytest.MonkeyPatch) -> None:
    h = Harness()
    h.observe(0)

    def broken(*args: object) -> int:
        raise KeyError("a bug in MISSION_START")

    monkeypatch.setitem(h.node.commands._registry, m.MAV_CMD_MISSION_START, broken)
    ack, _ = h.command(m.MAV_CMD_MISSION_START)
    assert (ack.command, ack.result) == (m.MAV_CMD_MISSION_START, m.MAV_RESULT_FAILED)
    assert named_ints(h, h.now + 1.0)["ERR_MSG"] == 1


def test_a_record_that_cannot_be_built_is_contained_and_the_command_went() -> None:
    h = Harness()
    h.node.defer_records = True
    h.observe(0)
    assert len(h.node.take_records().telemetry) == 1  # step 0's, built as it should be
    h.node.controller = Broken(h.node.controller, "diagnostics",
                               ZeroDivisionError("a bug in the diagnostics"))
    out = h.observe(1)
    assert len(out.to_sitl) == 1  # the command is not the record's hostage
    records = h.node.take_records()
    assert records.telemetry == [] and len(records.said) == 1
    every_frame(records)
    assert named_ints(h, h.now + 1.0)["ERR_TX"] == 1


def test_a_tick_that_raises_is_contained_and_not_retried_at_once(
        monkeypatch: pytest.MonkeyPatch) -> None:
    h = Harness()
    h.observe(0)

    def broken(*args: object) -> None:
        raise ValueError("a bug in a builder")

    monkeypatch.setattr(h.node.mission_server, "tick", broken)
    now = h.now + 1.0
    out = h.node.tick(now)
    assert len(out.said) == 1 and "ValueError" in out.said[0]
    every_frame(out)
    assert h.node.next_deadline() > now  # no loop spinning on the broken tick
    monkeypatch.undo()
    assert named_ints(h, h.node.next_deadline())["ERR_TICK"] == 1


def test_an_exception_in_the_control_step_trips_the_numerical_failsafe() -> None:
    h = guided_armed()
    h.node.controller = Broken(h.node.controller, "step_result", OverflowError("a bug"))
    out = h.observe(2)
    (actuator,) = out.to_sitl
    assert actuator.controls[:2] == [0.0, 0.0] and not actuator.mode & ARMED
    texts = joined_statustexts(every_frame(out))
    assert any(t.startswith("Numerical fault: control step failed at step 2") for t in texts)
    assert [x.severity for x in every_frame(out) if x.get_type() == "STATUSTEXT"
            and "Numerical fault" in decode_char_field(x.text)] == [m.MAV_SEVERITY_CRITICAL]
    assert not h.node.commander.armed
    h.node.streams.send_soon([m.MAVLINK_MSG_ID_HEARTBEAT])
    assert beat(h.tick(h.now + 0.01)).system_status == m.MAV_STATE_CRITICAL
    assert named_ints(h, h.now + 1.0)["ERR_STEP"] == 1
    (again,) = h.observe(3).to_sitl  # the lockstep goes on, disarmed
    assert again.time_usec == 3 * DT_US and not again.mode & ARMED


# --- what the SITL says ----------------------------------------------------------------------


def intake_harness() -> tuple[Harness, SitlIntake]:
    h = Harness()
    return h, SitlIntake(h.node)


@pytest.mark.parametrize("dt_us", [0, -30_000])
def test_a_dt_us_that_is_no_step_is_refused_with_a_text(dt_us: int) -> None:
    h, intake = intake_harness()
    fed = intake.feed(Codec(*GCS_IDS).decode(Codec(1, 191).encode(dt_message(dt_us)))[0])
    assert intake.dt_us is None and h.node.dt_us == DT_US  # nothing taken
    (text,) = joined_statustexts(every_frame(fed.out))
    assert f"step {dt_us} us refused" in text and fed.out.said == [text]
    assert named_ints(h, 1.0)["ERR_MSG"] == 1


def test_a_repeated_odometry_is_the_sitl_heard() -> None:
    """Armed, our answers lost one way: the SITL resends step 2 (every 0.05 s, as it does);
    the vehicle must not read that as silence: the same command goes again, nothing is lost."""
    h = guided_armed()
    assert h.param_set("FS_SITL_TMO", 0.5)
    first = h.observe(2).to_sitl
    start = h.now
    for i in range(1, 41):  # 2 s of resends, four times FS_SITL_TMO
        now = start + 0.05 * i
        h.now = now - 0.001  # observe() adds its millisecond
        assert h.observe(2).to_sitl == first
        assert not [t for t in joined_statustexts(h.tick(now)) if "SITL lost" in t]
    assert h.node.commander.armed and not h.node.sitl.lost


def test_a_plant_step_that_overflows_is_a_fault_not_an_exception() -> None:
    def overflowing(k: int, x: object, f: object, v: object) -> tuple[float, ...]:
        raise OverflowError("math range error")

    sim = LockstepSimulator(np.zeros(6), DT_US, overflowing, lambda k: np.zeros(2),
                            np.array([1.0, 1.0]), speed=0.0)
    sim.start(0.0)
    out = sim.on_message(actuator_message(0, np.array([0.5, 0.0]), True), 0.001)
    names = [decode_char_field(x.name) for x in out.to_autopilot
             if x.get_type() == "NAMED_VALUE_INT"]
    assert names == ["SIM_FAULT"] and sim.k == 0 and sim.stats.faults == 1


def test_a_plant_step_beyond_float32_is_not_taken() -> None:
    sim = LockstepSimulator(np.zeros(6), DT_US, lambda k, x, f, v: (1e39, 0, 0, 0, 0, 0),
                            lambda k: np.zeros(2), np.array([1.0, 1.0]), speed=0.0)
    sim.start(0.0)
    out = sim.on_message(actuator_message(0, np.array([0.5, 0.0]), True), 0.001)
    (state,) = [x for x in out.to_autopilot if x.get_type() == "ODOMETRY"]
    assert sim.k == 0 and state.x == 0.0 and sim.stats.faults == 1
    Codec(*VEHICLE_IDS).encode(state)  # the state sent packs
    with pytest.raises(ValueError, match="float32"):
        LockstepSimulator(np.array([4e38, 0, 0, 0, 0, 0]), DT_US, lambda *a: a[1],
                          lambda k: np.zeros(2), np.array([1.0, 1.0]))


def test_a_command_the_sitl_cannot_decode_is_said_once_and_counted() -> None:
    sim = LockstepSimulator(np.zeros(6), DT_US, lambda k, x, f, v: x, lambda k: np.zeros(2),
                            np.array([1.0, 1.0]), speed=0.0)
    sim.start(0.0)
    bad = actuator_message(0, np.array([math.nan, 0.0]), True)
    said = [line for _ in range(5) for line in sim.on_message(bad, 0.001).said]
    assert len(said) == 1 and sim.stats.ignored_commands == 5


def test_odometry_of_a_state_at_float32s_edge_packs() -> None:
    x = np.array([FLOAT32_MAX, -FLOAT32_MAX, 0.0, FLOAT32_MAX, 0.0, 0.0])
    Codec(*VEHICLE_IDS).encode(odometry_message(0, x))
