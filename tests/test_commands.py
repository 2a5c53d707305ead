"""Command protocol, vehicle side (mavlink.io command service): every COMMAND_LONG/COMMAND_INT
gets one COMMAND_ACK echoing the command id, targeted at the sender; plus HEARTBEAT and chunked
STATUSTEXT (common.xml: id 0 = single chunk; a NUL in text marks the last chunk)."""

from __future__ import annotations

import pytest

from autopilot.mavlink.commands import (
    CommandHandler,
    CommandOutcome,
    CommandParams,
    CommandRejected,
    set_mission_current_callback,
)
from autopilot.mavlink.mission_server import MissionServer
from autopilot.message_builders import heartbeat_message, statustext_message
from tests.mavlink_helpers import GCS_IDS as GCS
from tests.mavlink_helpers import VEHICLE_IDS as VEHICLE
from tests.mavlink_helpers import from_gcs, m
from wire.codec import Codec, MavlinkMessage
from wire.errors import WireError
from wire.mission_items import MissionItem


def command_long(command: int, *params: float, confirmation: int = 0) -> MavlinkMessage:
    values = [*params, *([0.0] * (7 - len(params)))]
    return from_gcs(m.MAVLink_command_long_message(1, 1, command, confirmation, *values))


class Calls:
    def __init__(self) -> None:
        self.received: list[CommandParams] = []

    def accept(self, p: CommandParams) -> int:
        self.received.append(p)
        return m.MAV_RESULT_ACCEPTED

    def refuse_arming(self, p: CommandParams) -> int:
        self.received.append(p)
        raise CommandRejected(m.MAV_RESULT_TEMPORARILY_REJECTED, "depth sensor not ready")


def test_registered_command_is_acked_to_the_sender() -> None:
    calls = Calls()
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_COMPONENT_ARM_DISARM: calls.accept})
    out = handler.handle(command_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 0.0)
    assert [o.get_type() for o in out] == ["COMMAND_ACK"]
    ack = out[0]
    assert (ack.command, ack.result) == (m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_RESULT_ACCEPTED)
    assert (ack.target_system, ack.target_component) == GCS
    (p,) = calls.received
    assert p.param1 == 1.0 and p.frame is None and p.message_type == "COMMAND_LONG"
    assert (p.source_system, p.source_component) == GCS


def test_command_from_another_gcs_is_acked_to_that_gcs() -> None:
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_COMPONENT_ARM_DISARM: Calls().accept})
    msg = m.MAVLink_command_long_message(
        1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    (ack,) = handler.handle(from_gcs(msg, (42, 7)), 0.0)
    assert (ack.target_system, ack.target_component) == (42, 7)


def test_unknown_command_is_unsupported() -> None:
    handler = CommandHandler(*VEHICLE, {})
    out = handler.handle(command_long(m.MAV_CMD_DO_SET_SERVO, 1.0, 1500.0), 0.0)
    assert [(o.get_type(), o.command, o.result) for o in out] == [
        ("COMMAND_ACK", m.MAV_CMD_DO_SET_SERVO, m.MAV_RESULT_UNSUPPORTED)
    ]


def test_rejected_command_acks_with_its_result_and_explains_in_statustext() -> None:
    calls = Calls()
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_COMPONENT_ARM_DISARM: calls.refuse_arming})
    out = handler.handle(command_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 0.0)
    assert [o.get_type() for o in out[:2]] == ["COMMAND_ACK", "STATUSTEXT"]
    assert out[0].result == m.MAV_RESULT_TEMPORARILY_REJECTED
    assert out[0].command == m.MAV_CMD_COMPONENT_ARM_DISARM
    text = "".join(o.text for o in out[1:])
    assert "depth sensor not ready" in text
    assert out[1].severity == m.MAV_SEVERITY_WARNING


def test_command_int_passes_frame_and_integer_coordinates() -> None:
    calls = Calls()
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_DO_REPOSITION: calls.accept})
    msg = m.MAVLink_command_int_message(
        1, 1, m.MAV_FRAME_LOCAL_NED, m.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0, 125000, -5000, 3.5
    )
    (ack,) = handler.handle(from_gcs(msg), 0.0)
    assert (ack.command, ack.result) == (m.MAV_CMD_DO_REPOSITION, m.MAV_RESULT_ACCEPTED)
    (p,) = calls.received
    assert (p.frame, p.x, p.y, p.param5, p.param6, p.param7) == (
        m.MAV_FRAME_LOCAL_NED,
        125000,
        -5000,
        125000.0,
        -5000.0,
        3.5,
    )
    assert p.message_type == "COMMAND_INT"


def test_the_callback_learns_the_link_the_command_came_in_on() -> None:
    calls = Calls()
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_SET_MESSAGE_INTERVAL: calls.accept})
    handler.handle(command_long(m.MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 1e5), 0.0, link=3)
    handler.handle(command_long(m.MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 1e5), 1.0)
    assert [p.link for p in calls.received] == [3, None]


def test_a_retransmission_on_another_link_is_a_new_command() -> None:
    calls = Calls()
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_SET_MESSAGE_INTERVAL: calls.accept})
    handler.handle(command_long(m.MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 1e5), 0.0, link=0)
    again = command_long(m.MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 1e5, confirmation=1)
    handler.handle(again, 0.5, link=1)  # the interval is per link: it must run for link 1
    assert [p.link for p in calls.received] == [0, 1]


def test_command_for_another_vehicle_is_not_answered() -> None:
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_COMPONENT_ARM_DISARM: Calls().accept})
    msg = m.MAVLink_command_long_message(
        2, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    assert handler.handle(from_gcs(msg), 0.0) == []


def test_retransmission_with_confirmation_is_acked_without_running_twice() -> None:
    calls = Calls()
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_COMPONENT_ARM_DISARM: calls.accept})
    handler.handle(command_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 0.0)
    (ack,) = handler.handle(command_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, confirmation=1), 0.5)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    assert len(calls.received) == 1
    # a new command (confirmation 0) always runs
    handler.handle(command_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 1.0)
    assert len(calls.received) == 2


def test_callback_returning_a_non_mav_result_is_a_programming_error() -> None:
    handler = CommandHandler(*VEHICLE, {m.MAV_CMD_COMPONENT_ARM_DISARM: lambda p: 42})
    with pytest.raises(WireError, match="COMPONENT_ARM_DISARM"):
        handler.handle(command_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 0.0)


def test_command_rejected_needs_a_refusing_result() -> None:
    with pytest.raises(WireError, match="result"):
        CommandRejected(m.MAV_RESULT_ACCEPTED, "not a refusal")


def test_outcome_messages_follow_the_ack() -> None:
    extra = heartbeat_message(0, False, m.MAV_STATE_STANDBY)
    handler = CommandHandler(
        *VEHICLE, {m.MAV_CMD_REQUEST_MESSAGE: lambda p: CommandOutcome(0, (extra,))}
    )
    out = handler.handle(command_long(m.MAV_CMD_REQUEST_MESSAGE, 0.0), 0.0)
    assert [o.get_type() for o in out] == ["COMMAND_ACK", "HEARTBEAT"]


# --- MAV_CMD_DO_SET_MISSION_CURRENT ----------------------------------------------------------


def _server(n: int) -> MissionServer:
    items = [
        MissionItem(i, m.MAV_FRAME_LOCAL_NED, m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, i, i, 1.0)
        for i in range(n)
    ]
    return MissionServer(
        *VEHICLE, validate=lambda items: 0, on_mission_changed=lambda items: None, items=items
    )


def test_do_set_mission_current_acks_and_emits_mission_current() -> None:
    server = _server(4)
    cmd = m.MAV_CMD_DO_SET_MISSION_CURRENT
    handler = CommandHandler(*VEHICLE, {cmd: set_mission_current_callback(server)})
    out = handler.handle(command_long(cmd, 2.0), 0.0)
    assert [o.get_type() for o in out] == ["COMMAND_ACK", "MISSION_CURRENT"]
    assert out[0].result == m.MAV_RESULT_ACCEPTED and out[1].seq == 2
    assert server.current_seq == 2
    # param1 = -1 keeps the current item (and still emits MISSION_CURRENT)
    out = handler.handle(command_long(cmd, -1.0, 1.0), 1.0)
    assert out[0].result == m.MAV_RESULT_ACCEPTED and out[1].seq == 2


def test_do_set_mission_current_out_of_range_fails() -> None:
    server = _server(2)
    cmd = m.MAV_CMD_DO_SET_MISSION_CURRENT
    handler = CommandHandler(*VEHICLE, {cmd: set_mission_current_callback(server)})
    out = handler.handle(command_long(cmd, 5.0), 0.0)
    assert out[0].result == m.MAV_RESULT_FAILED  # common.xml: FAILED if out of range
    assert out[1].get_type() == "STATUSTEXT" and server.current_seq == 0
    out = handler.handle(command_long(cmd, 1.0, 2.0), 1.0)  # reset must be 0 or 1
    assert out[0].result == m.MAV_RESULT_DENIED


# --- HEARTBEAT and STATUSTEXT ----------------------------------------------------------------


@pytest.mark.parametrize("armed", [False, True])
def test_heartbeat_identifies_an_ardusub_style_submarine(armed: bool) -> None:
    hb = heartbeat_message(19, armed, m.MAV_STATE_ACTIVE)  # 19 = ArduSub MANUAL
    (hb,) = Codec(*GCS).decode(Codec(*VEHICLE).encode(hb))
    assert (hb.type, hb.autopilot) == (m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert bool(hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED) == armed
    assert (hb.custom_mode, hb.system_status, hb.mavlink_version) == (19, m.MAV_STATE_ACTIVE, 3)


def test_heartbeat_arguments_are_checked() -> None:
    with pytest.raises(WireError, match="system_status"):
        heartbeat_message(0, False, 99)
    with pytest.raises(WireError, match="custom_mode"):
        heartbeat_message(-1, False, m.MAV_STATE_STANDBY)


def test_short_statustext_is_one_message_with_id_zero() -> None:
    (msg,) = statustext_message(m.MAV_SEVERITY_INFO, "x" * 50)
    (msg,) = Codec(*GCS).decode(Codec(*VEHICLE).encode(msg))
    assert (msg.severity, msg.text, msg.id, msg.chunk_seq) == (m.MAV_SEVERITY_INFO, "x" * 50, 0, 0)


@pytest.mark.parametrize("length", [51, 120, 150])
def test_long_statustext_is_chunked_and_reassembles(length: int) -> None:
    text = "".join(chr(ord("a") + i % 26) for i in range(length))
    msgs = statustext_message(m.MAV_SEVERITY_WARNING, text)
    tx, rx = Codec(*VEHICLE), Codec(*GCS)
    received = [rx.decode(tx.encode(msg))[0] for msg in msgs]
    assert len({r.id for r in received}) == 1 and received[0].id != 0
    assert [r.chunk_seq for r in received] == list(range(len(received)))
    assert all(len(r.text) <= 50 for r in received)
    assert "".join(r.text for r in received) == text
    # the last chunk holds a NUL (is shorter than 50), so a receiver knows the text is complete
    assert len(received[-1].text) < 50
    assert all(len(r.text) == 50 for r in received[:-1])


def test_consecutive_long_statustexts_get_different_ids() -> None:
    a = statustext_message(m.MAV_SEVERITY_WARNING, "a" * 60)
    b = statustext_message(m.MAV_SEVERITY_WARNING, "b" * 60)
    assert a[0].id != b[0].id
