"""When the autopilot sends what it sends unasked: the streams' rates on each ground-station link,
and the commands that set them (the messages are `autopilot.message_builders`', read off a
`VehicleStatus`; the per-step record is `autopilot.step_record`'s).

Streamed on every link from the start, timed by the wall clock: DEFAULT_INTERVAL_US (status at
1 s, position and attitude at 0.25 s, origin and home at 5 s); and, timed by control steps,
DEBUG_FLOAT_ARRAY 350 (the per-step record QVTLM): only on the links that asked for it (or were
given it, the API links), by default at every step. A message with nothing to say is skipped (the
position messages before the SITL has spoken, MISSION_CURRENT with no mission stored, DT_US before
the step is known) but stays scheduled.

MAV_CMD_SET_MESSAGE_INTERVAL sets one message's interval on the link it came from (MAVLink:
param2 in us, 0 = the default rate, -1 = off); MAV_CMD_GET_MESSAGE_INTERVAL and
MAV_CMD_REQUEST_MESSAGE 244 answer with MESSAGE_INTERVAL (-1 off, 0 not streamed, else the
interval in force). A wall-clock stream is rescheduled each time it falls due, to at least
MIN_INTERVAL_US later, so after any tick its next deadline is in the future. The per-step interval
is kept as asked and turned into whole steps at send time, with the SITL's step then in force.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

from autopilot.mavlink.commands import (
    CommandCallback,
    CommandOutcome,
    CommandParams,
    CommandRejected,
)
from autopilot.message_builders import BUILDERS
from autopilot.outbox import Outbox
from autopilot.vehicle_status import VehicleStatus
from wire.codec import mavlink
from wire.mission_items import INT32_MAX
from wire.records import FLOAT_ARRAY_MSG_ID

_M = mavlink
DEFAULT_INTERVAL_US: dict[int, int] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: 1_000_000, _M.MAVLINK_MSG_ID_SYS_STATUS: 1_000_000,
    _M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1_000_000, _M.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1_000_000,
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 5_000_000, _M.MAVLINK_MSG_ID_HOME_POSITION: 5_000_000,
    _M.MAVLINK_MSG_ID_ATTITUDE: 250_000, _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 250_000,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 250_000, _M.MAVLINK_MSG_ID_MISSION_CURRENT: 250_000,
    _M.MAVLINK_MSG_ID_ODOMETRY: 250_000, _M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1_000_000,
}
"""The wall-clock streams, in the order a tick sends them."""
SITL_READY = (_M.MAVLINK_MSG_ID_HEARTBEAT, _M.MAVLINK_MSG_ID_SYS_STATUS,
              _M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, _M.MAVLINK_MSG_ID_NAMED_VALUE_INT)
"""Sent at once when the SITL first speaks: BOOT becomes STANDBY, the sensors healthy, DT_US
known (a ground station waits for STANDBY before arming)."""
MIN_INTERVAL_US = 10_000  # a wall-clock stream at most at 100 Hz
OFF = -1.0
REQUESTABLE = (_M.MAVLINK_MSG_ID_HOME_POSITION, _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
               _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, _M.MAVLINK_MSG_ID_HEARTBEAT)
"""What MAV_CMD_REQUEST_MESSAGE sends (and MESSAGE_INTERVAL, 244, with param2 the message id)."""


# --- rates -------------------------------------------------------------------------------------


def _message_id(value: float, name: str = "param1") -> int:
    if not (math.isfinite(value) and value == int(value) and 0 <= value <= 0xFFFFFF):
        raise CommandRejected(mavlink.MAV_RESULT_DENIED, f"{name} must be a message id, got "
                                                          f"{value:g}")
    return int(value)


def steps_per_sample(interval_us: float, dt_us: int) -> int:
    """A per-step interval as whole control steps (Python's round, halves to even), at least 1."""
    return max(1, round(interval_us / dt_us))


class Streams:
    """When each streamed message is due, on which links; the interval commands.

    Links are the node's link numbers; a link that never asked anything follows the defaults
    (its messages go out as broadcasts), one that did gets its own schedule for that message.
    """

    def __init__(self, telemetry_links: Iterable[int] = ()) -> None:
        # link -> message id -> interval in us (OFF: not on this link), for the wall-clock streams
        self._asked: dict[int, dict[int, float]] = {}
        # (message id, link or None for the links on the defaults) -> next time it is due
        self._due: dict[tuple[int, int | None], float] = {
            (msg_id, None): -math.inf for msg_id in DEFAULT_INTERVAL_US}
        # link -> the per-step telemetry interval it asked for, in us (0: every control step)
        self._telemetry_us: dict[int, float] = {link: 0.0 for link in telemetry_links}

    # --- wall-clock streams ----------------------------------------------------------------

    def tick(self, now_s: float, status: Callable[[], VehicleStatus]) -> Outbox:
        """The stream messages due at `now_s`, each rescheduled one interval later."""
        out = Outbox()
        snap: VehicleStatus | None = None
        for msg_id in DEFAULT_INTERVAL_US:
            due = [key for (i, key), t in self._due.items() if i == msg_id and t <= now_s]
            if not due:
                continue
            for link in due:  # rescheduled first: a builder that raises is not retried at once
                self._due[(msg_id, link)] = now_s + self._interval_us(msg_id, link) / 1e6
            snap = status() if snap is None else snap
            msgs = BUILDERS[msg_id](snap)
            for link in due:
                if link is not None:
                    out.to_link += [(link, msg) for msg in msgs]
                elif skip := self._own_schedule(msg_id):
                    out.broadcast_except += [(skip, msg) for msg in msgs]
                else:
                    out.broadcast += msgs
        return out

    def next_deadline(self) -> float:
        return min(self._due.values())

    def send_soon(self, msg_ids: Iterable[int]) -> None:
        """Make these messages due at the next tick on every link."""
        ids = set(msg_ids)
        for key in self._due:
            if key[0] in ids:
                self._due[key] = -math.inf

    def _own_schedule(self, msg_id: int) -> frozenset[int]:
        return frozenset(link for link, asked in self._asked.items() if msg_id in asked)

    def _interval_us(self, msg_id: int, link: int | None) -> float:
        if link is None:
            return DEFAULT_INTERVAL_US[msg_id]
        return self._asked[link][msg_id]

    # --- per-step telemetry ----------------------------------------------------------------

    @property
    def telemetry_links(self) -> set[int]:
        return set(self._telemetry_us)

    def telemetry_targets(self, step: int, dt_us: int) -> list[int]:
        """The links that get the per-step record of `step` (each at its interval in steps)."""
        return [link for link, interval_us in sorted(self._telemetry_us.items())
                if step % steps_per_sample(interval_us, dt_us) == 0]

    # --- commands --------------------------------------------------------------------------

    def commands(self, status: Callable[[], VehicleStatus]) -> dict[int, CommandCallback]:
        """The command callbacks about messages: their intervals, requests for one, and the two
        commands answered with one (AUTOPILOT_VERSION, HOME_POSITION)."""

        def sending(msg_id: int) -> CommandCallback:
            return lambda p: CommandOutcome(mavlink.MAV_RESULT_ACCEPTED,
                                            tuple(BUILDERS[msg_id](status())))

        return {
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: lambda p: self.get_message_interval(
                p, status().dt_us),
            mavlink.MAV_CMD_REQUEST_MESSAGE: lambda p: self.request_message(p, status()),
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: sending(
                mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
            mavlink.MAV_CMD_GET_HOME_POSITION: sending(mavlink.MAVLINK_MSG_ID_HOME_POSITION),
        }

    def set_message_interval(self, p: CommandParams) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL on the asking link: param1 message id, param2 interval
        in us (0: the default, -1: off); param3..7 are not read."""
        msg_id = _message_id(p.param1)
        if msg_id != FLOAT_ARRAY_MSG_ID and msg_id not in DEFAULT_INTERVAL_US:
            raise CommandRejected(mavlink.MAV_RESULT_UNSUPPORTED, f"message {msg_id} is not "
                                                                  "streamed")
        if not (p.param2 == OFF or p.param2 >= 0):
            raise CommandRejected(mavlink.MAV_RESULT_DENIED,
                                  f"interval {p.param2:g} us: use >= 0, or -1 to stop")
        link = -1 if p.link is None else p.link
        if msg_id == FLOAT_ARRAY_MSG_ID:
            if p.param2 == OFF:
                self._telemetry_us.pop(link, None)
            else:
                self._telemetry_us[link] = float(p.param2)
            return mavlink.MAV_RESULT_ACCEPTED
        asked = self._asked.setdefault(link, {})
        self._due.pop((msg_id, link), None)
        if p.param2 == 0:
            asked.pop(msg_id, None)
        elif p.param2 == OFF:
            asked[msg_id] = OFF
        else:
            asked[msg_id] = max(float(p.param2), MIN_INTERVAL_US)
            self._due[(msg_id, link)] = -math.inf  # from the next tick on
        return mavlink.MAV_RESULT_ACCEPTED

    def interval_us(self, link: int, msg_id: int, dt_us: int) -> int:
        """MESSAGE_INTERVAL.interval_us of `msg_id` on `link`: -1 off, 0 not streamed, else the
        interval in force (the per-step record's in whole steps of `dt_us`)."""
        if msg_id == FLOAT_ARRAY_MSG_ID:
            asked = self._telemetry_us.get(link)
            return -1 if asked is None else min(
                steps_per_sample(asked, dt_us) * dt_us, INT32_MAX)
        if msg_id not in DEFAULT_INTERVAL_US:
            return 0
        interval = self._asked.get(link, {}).get(msg_id, DEFAULT_INTERVAL_US[msg_id])
        return -1 if interval == OFF else min(round(interval), INT32_MAX)

    def message_interval(self, p: CommandParams, msg_id: int, dt_us: int) -> CommandOutcome:
        if msg_id > 0xFFFF:  # MESSAGE_INTERVAL.message_id is a uint16
            raise CommandRejected(mavlink.MAV_RESULT_DENIED, f"message {msg_id}: above 65535")
        interval = self.interval_us(-1 if p.link is None else p.link, msg_id, dt_us)
        return CommandOutcome(mavlink.MAV_RESULT_ACCEPTED,
                              (mavlink.MAVLink_message_interval_message(msg_id, interval),))

    def get_message_interval(self, p: CommandParams, dt_us: int) -> CommandOutcome:
        """MAV_CMD_GET_MESSAGE_INTERVAL: ACK, then MESSAGE_INTERVAL for param1 on this link."""
        return self.message_interval(p, _message_id(p.param1), dt_us)

    def request_message(self, p: CommandParams, status: VehicleStatus) -> CommandOutcome:
        """MAV_CMD_REQUEST_MESSAGE of one of REQUESTABLE, or MESSAGE_INTERVAL (244) of the
        message param2 names."""
        msg_id = _message_id(p.param1)
        if msg_id == mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self.message_interval(p, _message_id(p.param2, "param2"), status.dt_us)
        if msg_id not in REQUESTABLE:
            raise CommandRejected(mavlink.MAV_RESULT_UNSUPPORTED,
                                  f"message {msg_id} cannot be requested")
        return CommandOutcome(mavlink.MAV_RESULT_ACCEPTED, tuple(BUILDERS[msg_id](status)))
