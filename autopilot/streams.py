"""What the autopilot sends unasked: the streamed messages, their builders, their rates on each
ground-station link, and where every outgoing message goes (`Outbox`).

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
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from autopilot.controller import Diagnostics
from autopilot.laws.qv import QVModel
from autopilot.mavlink.commands import (
    CommandCallback,
    CommandOutcome,
    CommandParams,
    CommandRejected,
    heartbeat_message,
)
from autopilot.tracking import ControlOutput
from wire.codec import MavlinkMessage, mavlink
from wire.geo import GeoOrigin, body_to_ned, to_dege7
from wire.links import RxCounters
from wire.messages import Observation, dt_message
from wire.planner import Reference
from wire.records import (
    FLOAT_ARRAY_MSG_ID,
    MODEL_CONSTANT_NAMES,
    RX_BAD,
    RX_DROP,
    RX_SIGN,
    TELEMETRY,
)

_M = mavlink
DEFAULT_INTERVAL_US: dict[int, int] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: 1_000_000, _M.MAVLINK_MSG_ID_SYS_STATUS: 1_000_000,
    _M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1_000_000, _M.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1_000_000,
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 5_000_000, _M.MAVLINK_MSG_ID_HOME_POSITION: 5_000_000,
    _M.MAVLINK_MSG_ID_ATTITUDE: 250_000, _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 250_000,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 250_000, _M.MAVLINK_MSG_ID_MISSION_CURRENT: 250_000,
}
"""The wall-clock streams, in the order a tick sends them."""
SITL_READY = (_M.MAVLINK_MSG_ID_HEARTBEAT, _M.MAVLINK_MSG_ID_SYS_STATUS,
              _M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, _M.MAVLINK_MSG_ID_NAMED_VALUE_INT)
"""Sent at once when the SITL first speaks: BOOT becomes STANDBY, the sensors healthy, DT_US
known (a ground station waits for STANDBY before arming)."""
MIN_INTERVAL_US = 10_000  # a wall-clock stream at most at 100 Hz
INT32_MAX = 2**31 - 1
UINT16_MAX = 2**16 - 1
NO_COUNTS = RxCounters()
OFF = -1.0
REQUESTABLE = (_M.MAVLINK_MSG_ID_HOME_POSITION, _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
               _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, _M.MAVLINK_MSG_ID_HEARTBEAT)
"""What MAV_CMD_REQUEST_MESSAGE sends (and MESSAGE_INTERVAL, 244, with param2 the message id)."""


@dataclass
class Outbox:
    """Messages to send: to the SITL, to every GCS link, to every link but some, to one link,
    and the per-step telemetry (to the links `Streams.telemetry_targets` names)."""

    to_sitl: list = field(default_factory=list)
    broadcast: list = field(default_factory=list)
    broadcast_except: list[tuple[frozenset[int], object]] = field(default_factory=list)
    to_link: list[tuple[int, object]] = field(default_factory=list)
    telemetry: list = field(default_factory=list)

    def extend(self, other: Outbox) -> None:
        self.to_sitl += other.to_sitl
        self.broadcast += other.broadcast
        self.broadcast_except += other.broadcast_except
        self.to_link += other.to_link
        self.telemetry += other.telemetry


@dataclass(frozen=True)
class Snapshot:
    """The vehicle as the streamed messages show it."""

    obs: Observation | None  # the last SITL observation; None until the SITL has spoken
    mode: int
    armed: bool
    origin: GeoOrigin
    qv: QVModel  # the controller's model
    dt_us: int
    mission_current: Callable[[], MavlinkMessage] | None  # while a mission is stored
    sitl_lost: bool = False  # the SITL-loss failsafe has tripped and the SITL not come back
    rx: RxCounters = NO_COUNTS  # what every link received and threw away
    fault: str | None = None  # numerical trouble that disarmed the vehicle, until re-armed


# --- builders ----------------------------------------------------------------------------------


def time_boot_ms(obs: Observation | None) -> int:
    """The simulated time of the last step in ms (uint32), 0 before the SITL has spoken."""
    return 0 if obs is None else (obs.time_usec // 1000) & 0xFFFFFFFF


def heartbeat(s: Snapshot) -> MavlinkMessage:
    """system_status is BOOT until the SITL has spoken (arming would be refused), then STANDBY
    disarmed and ACTIVE armed; CRITICAL while the SITL is lost or after a numerical fault."""
    if s.obs is None:
        status = mavlink.MAV_STATE_BOOT
    elif s.sitl_lost or s.fault is not None:
        status = mavlink.MAV_STATE_CRITICAL
    else:
        status = mavlink.MAV_STATE_ACTIVE if s.armed else mavlink.MAV_STATE_STANDBY
    return heartbeat_message(s.mode, s.armed, status)


def _uint16(count: int) -> int:
    return min(count, UINT16_MAX)


def sys_status_message(sitl_ready: bool, rx: RxCounters = NO_COUNTS) -> MavlinkMessage:
    """The receive counters of every link: errors_comm all that was thrown away, errors_count1
    datagrams with bad bytes, errors_count2 datagrams from strangers, errors_count3 frames
    refused by signing (each saturating at 65535), drop_rate_comm the bad frames' share of all
    frames in c%."""
    sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_GPS
               | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
    seen = rx.frames + rx.bad_frames
    drop_rate = 0 if seen == 0 else round(10_000 * rx.bad_frames / seen)
    return mavlink.MAVLink_sys_status_message(
        sensors, sensors, sensors if sitl_ready else 0, 0, 0, -1, -1, drop_rate,
        _uint16(rx.bad_datagrams + rx.dropped_datagrams + rx.signing_refused),
        _uint16(rx.bad_datagrams), _uint16(rx.dropped_datagrams), _uint16(rx.signing_refused), 0)


def rx_counter_messages(rx: RxCounters, t_ms: int) -> list[MavlinkMessage]:
    """RX_BAD, RX_DROP and RX_SIGN as NAMED_VALUE_INT (int32, saturating)."""
    return [mavlink.MAVLink_named_value_int_message(t_ms, name.encode(), min(value, INT32_MAX))
            for name, value in ((RX_BAD, rx.bad_datagrams), (RX_DROP, rx.dropped_datagrams),
                                (RX_SIGN, rx.signing_refused))]


def model_constant_messages(qv: QVModel, t_ms: int) -> list[MavlinkMessage]:
    """The controller model's QV constants as NAMED_VALUE_FLOAT (MODEL_CONSTANT_NAMES)."""
    values = zip(MODEL_CONSTANT_NAMES, (*qv.N, qv.Y23, qv.coupling_index), strict=True)
    return [mavlink.MAVLink_named_value_float_message(t_ms, name.encode(), float(v))
            for name, v in values]


def attitude_message(obs: Observation) -> MavlinkMessage:
    return mavlink.MAVLink_attitude_message(time_boot_ms(obs), 0.0, 0.0, float(obs.eta[2]),
                                            0.0, 0.0, float(obs.nu_r[2]))


def _velocity_ned(obs: Observation) -> tuple[float, float]:
    """The water-relative velocity of O turned into NED (the current is not in it)."""
    vn, ve = body_to_ned(obs.eta[2], obs.nu_r)
    return float(vn), float(ve)


def local_position_message(obs: Observation) -> MavlinkMessage:
    vn, ve = _velocity_ned(obs)
    return mavlink.MAVLink_local_position_ned_message(
        time_boot_ms(obs), float(obs.eta[0]), float(obs.eta[1]), 0.0, vn, ve, 0.0)


def global_position_message(obs: Observation, origin: GeoOrigin) -> MavlinkMessage:
    """lat/lon of O on the flat earth about the origin (degE7), velocity in cm/s, hdg in cdeg."""
    vn, ve = _velocity_ned(obs)
    lat, lon = origin.to_global(float(obs.eta[0]), float(obs.eta[1]))
    hdg = round(math.degrees(obs.eta[2]) % 360.0 * 100) % 36000
    return mavlink.MAVLink_global_position_int_message(
        time_boot_ms(obs), to_dege7(lat), to_dege7(lon), 0, 0, round(vn * 100), round(ve * 100),
        0, hdg)


def gps_global_origin_message(origin: GeoOrigin) -> MavlinkMessage:
    return mavlink.MAVLink_gps_global_origin_message(
        to_dege7(origin.lat_deg), to_dege7(origin.lon_deg), round(origin.alt_m * 1000))


def home_position_message(origin: GeoOrigin) -> MavlinkMessage:
    """Home is the local NED origin."""
    return mavlink.MAVLink_home_position_message(
        to_dege7(origin.lat_deg), to_dege7(origin.lon_deg), round(origin.alt_m * 1000),
        0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)


def autopilot_version_message() -> MavlinkMessage:
    caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
    return mavlink.MAVLink_autopilot_version_message(
        caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)


def _with_obs(build: Callable[[Observation], MavlinkMessage]) -> Callable[[Snapshot], list]:
    return lambda s: [] if s.obs is None else [build(s.obs)]


BUILDERS: dict[int, Callable[[Snapshot], list[MavlinkMessage]]] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: lambda s: [heartbeat(s)],
    _M.MAVLINK_MSG_ID_SYS_STATUS: lambda s: [
        sys_status_message(s.obs is not None and not s.sitl_lost, s.rx)],
    _M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: lambda s: model_constant_messages(
        s.qv, time_boot_ms(s.obs)),
    # DT_US: the step is the SITL's, known once it has spoken
    _M.MAVLINK_MSG_ID_NAMED_VALUE_INT: lambda s: ([] if s.obs is None else [
        dt_message(s.dt_us, time_boot_ms(s.obs))]) + rx_counter_messages(s.rx, time_boot_ms(s.obs)),
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: lambda s: [gps_global_origin_message(s.origin)],
    _M.MAVLINK_MSG_ID_HOME_POSITION: lambda s: [home_position_message(s.origin)],
    _M.MAVLINK_MSG_ID_ATTITUDE: _with_obs(attitude_message),
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _with_obs(local_position_message),
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: lambda s: [] if s.obs is None else [
        global_position_message(s.obs, s.origin)],
    _M.MAVLINK_MSG_ID_MISSION_CURRENT: lambda s: (
        [] if s.mission_current is None else [s.mission_current()]),
    _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda s: [autopilot_version_message()],
}


def telemetry_message(
    obs: Observation, *, psi_unwrapped_rad: float, hand_m: np.ndarray, f: np.ndarray,
    s_f: float, diag: Diagnostics, control: tuple[Reference, ControlOutput] | None,
    status: Mapping[str, float],
) -> MavlinkMessage:
    """The per-step record QVTLM of one control step: the measurement, the command `f` [N, N m],
    the QV diagnostics, the reference and errors of the tracking controller when one ran
    (`control`; else the desired hand point is the hand point and the errors are 0), and the
    `status` fields (mission_time_s, mission_seq, mission_state, controller, mode, armed)."""
    values = {
        "step": obs.step,
        "x_m": obs.eta[0], "y_m": obs.eta[1], "psi_rad": psi_unwrapped_rad,
        "u_r_m_s": obs.nu_r[0], "v_r_m_s": obs.nu_r[1], "r_rad_s": obs.nu_r[2],
        "hand_x_m": hand_m[0], "hand_y_m": hand_m[1],
        "hand_d_x_m": hand_m[0], "hand_d_y_m": hand_m[1],
        "tau_u_N": f[0], "tau_r_Nm": f[1], "tau_u_sf": s_f * f[0], "tau_r_sf": s_f * f[1],
        "K1_J": diag.K_J[0], "K2_J": diag.K_J[1], "K3_J": diag.K_J[2],
        "K_J": diag.K_total_J, "delta_zeta2_m_s": diag.delta_zeta2_m_s,
        "K1_ned_J": diag.K_ned_J[0], "K2_ned_J": diag.K_ned_J[1],
        "zeta1_m_s": diag.zeta[0], "zeta2_m_s": diag.zeta[1], "zeta3_rad_s": diag.zeta[2],
        **status,
    }
    if control is not None:
        ref, result = control
        values |= {
            "hand_d_x_m": ref.p[0], "hand_d_y_m": ref.p[1],
            "dxi1_m": result.errors[0], "dxi2_m": result.errors[1],
            "dxi3_m_s": result.errors[2], "dxi4_m_s": result.errors[3],
            "current_est_x_m_s": result.current_estimate[0],
            "current_est_y_m_s": result.current_estimate[1],
            "saturated": float(result.saturated),
        }
    return TELEMETRY.message(obs.time_usec, values)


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

    def tick(self, now_s: float, snapshot: Callable[[], Snapshot]) -> Outbox:
        """The stream messages due at `now_s`, each rescheduled one interval later."""
        out = Outbox()
        snap: Snapshot | None = None
        for msg_id in DEFAULT_INTERVAL_US:
            due = [key for (i, key), t in self._due.items() if i == msg_id and t <= now_s]
            if not due:
                continue
            snap = snapshot() if snap is None else snap
            msgs = BUILDERS[msg_id](snap)
            for link in due:
                self._due[(msg_id, link)] = now_s + self._interval_us(msg_id, link) / 1e6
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

    def commands(self, snapshot: Callable[[], Snapshot]) -> dict[int, CommandCallback]:
        """The command callbacks about messages: their intervals, requests for one, and the two
        commands answered with one (AUTOPILOT_VERSION, HOME_POSITION)."""

        def sending(msg_id: int) -> CommandCallback:
            return lambda p: CommandOutcome(mavlink.MAV_RESULT_ACCEPTED,
                                            tuple(BUILDERS[msg_id](snapshot())))

        return {
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: lambda p: self.get_message_interval(
                p, snapshot().dt_us),
            mavlink.MAV_CMD_REQUEST_MESSAGE: lambda p: self.request_message(p, snapshot()),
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

    def request_message(self, p: CommandParams, snapshot: Snapshot) -> CommandOutcome:
        """MAV_CMD_REQUEST_MESSAGE of one of REQUESTABLE, or MESSAGE_INTERVAL (244) of the
        message param2 names."""
        msg_id = _message_id(p.param1)
        if msg_id == mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self.message_interval(p, _message_id(p.param2, "param2"), snapshot.dt_us)
        if msg_id not in REQUESTABLE:
            raise CommandRejected(mavlink.MAV_RESULT_UNSUPPORTED,
                                  f"message {msg_id} cannot be requested")
        return CommandOutcome(mavlink.MAV_RESULT_ACCEPTED, tuple(BUILDERS[msg_id](snapshot)))
