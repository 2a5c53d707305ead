"""The SITL-loss failsafe of the node, sans-IO: a silence longer than FS_SITL_TMO (longer in
proportion for a SITL slower than real time) disarms, makes the vehicle CRITICAL and says so; the
SITL's return makes it STANDBY again, and it waits for an arm before it moves."""

from __future__ import annotations

import pytest

from tests.mavlink_helpers import ARDUSUB_MANUAL, Harness, beat, m, statustexts

FS_DEFAULT_S = 0.5  # the "within 0.5 s of missing state"


def armed_in_manual() -> Harness:
    h = Harness()
    h.observe(0)
    assert h.set_mode(ARDUSUB_MANUAL).result == m.MAV_RESULT_ACCEPTED
    assert h.arm().result == m.MAV_RESULT_ACCEPTED
    h.observe(1)
    return h


def test_a_silent_sitl_trips_after_the_timeout_not_before() -> None:
    h = armed_in_manual()
    last = h.now
    assert h.node.next_deadline() <= last + FS_DEFAULT_S  # the I/O loop wakes up for it
    quiet = h.tick(last + FS_DEFAULT_S - 0.01)
    assert not [t for t in statustexts(quiet) if "SITL lost" in t] and h.node.commander.armed
    out = h.tick(last + FS_DEFAULT_S)
    assert [t for t in statustexts(out) if "SITL lost" in t] == [
        "SITL lost: no state for 0.50 s: disarmed"]
    hb = beat(out)  # at once, not at the next second
    assert hb.system_status == m.MAV_STATE_CRITICAL
    assert not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    severities = {x.severity for x in out if x.get_type() == "STATUSTEXT"}
    assert severities and max(severities) <= m.MAV_SEVERITY_WARNING  # WARNING or worse
    # said once, and no deadline left in the past (the loop must not spin)
    later = h.tick(last + 3.0)
    assert not [t for t in statustexts(later) if "SITL lost" in t]
    assert h.node.next_deadline() > last + 3.0


def test_while_lost_arming_is_refused_and_the_return_waits_for_an_arm() -> None:
    h = armed_in_manual()
    h.tick(h.now + 1.0)
    ack, replies = h.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("SITL lost" in t for t in statustexts(replies))
    h.now += 1.0
    back = h.observe(2)
    # the command for the returning SITL carries no thrust and no armed flag: its clock stays
    (actuator,) = back.to_sitl
    assert actuator.controls[:2] == [0.0, 0.0]
    assert not actuator.mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    said = h._to_gcs(back.broadcast)
    assert "SITL back at step 2: arm to move" in statustexts(said)
    assert beat(h.tick(h.now)).system_status == m.MAV_STATE_STANDBY
    assert h.arm().result == m.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize(("speed", "timeout_s"), [
    (0.1, FS_DEFAULT_S / 0.1),  # ten times slower than real time: ten times longer
    (0.5, FS_DEFAULT_S / 0.5),
    (1.0, FS_DEFAULT_S),
    (4.0, FS_DEFAULT_S),  # faster than real time: never shorter than FS_SITL_TMO
    (0.0, FS_DEFAULT_S),  # as fast as possible
])
def test_the_timeout_follows_the_sitls_pace(speed: float, timeout_s: float) -> None:
    h = armed_in_manual()
    h.node.sitl.set_speed(speed)  # as the SITL's SIM_SPEED announces it
    assert h.node.sitl.timeout_s(FS_DEFAULT_S) == pytest.approx(timeout_s)
    last = h.now
    h.tick(last + timeout_s - 0.01)
    assert h.node.commander.armed
    h.tick(last + timeout_s)
    assert not h.node.commander.armed and h.node.sitl.lost


def test_the_timeout_is_a_parameter_and_a_disarmed_loss_is_reported_too() -> None:
    h = Harness()
    h.observe(0)
    assert h.param_set("FS_SITL_TMO", 2.0)
    last = h.now
    assert not h.node.sitl.lost and not [
        t for t in statustexts(h.tick(last + 1.9)) if "SITL lost" in t]
    out = h.tick(last + 2.0)
    assert "SITL lost: no state for 2.00 s" in statustexts(out)
    assert beat(out).system_status == m.MAV_STATE_CRITICAL
    with pytest.raises(ValueError, match="SITL speed must be >= 0"):
        h.node.sitl.set_speed(float("nan"))
