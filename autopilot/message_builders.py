"""Builders of the messages the autopilot sends: HEARTBEAT and STATUSTEXT (said by every part of
the autopilot), the streamed status and position messages read off a `VehicleStatus`, and
MISSION_CURRENT / MISSION_ITEM_REACHED. `BUILDERS` names the builder of each streamed or
requestable message id. Pure functions: no clock, no socket, no state but STATUSTEXT's chunk ids.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from autopilot.laws.qv import QVModel
from autopilot.vehicle_status import NO_COUNTS, VehicleStatus
from autopilot.version import installed_flight_sw_version
from wire.codec import MavlinkMessage, mavlink, saturated_float32
from wire.errors import WireError
from wire.geo import GeoOrigin, body_to_ned, to_dege7
from wire.links import RxCounters
from wire.messages import Observation, dt_message
from wire.mission_items import UINT16_MAX
from wire.modes import MODE_AUTO
from wire.records import MODEL_CONSTANT_NAMES, fault_counter_messages, rx_counter_messages
from wire.statustext import statustext_message  # noqa: F401 (said by every part; the SITL too)

_M = mavlink
INT16_MAX = 2**15 - 1

_VALID_STATES = frozenset(v for v in mavlink.enums["MAV_STATE"] if v != mavlink.MAV_STATE_ENUM_END)


# --- said by every part of the autopilot -------------------------------------------------------


def heartbeat_message(custom_mode: int, armed: bool, system_status: int) -> MavlinkMessage:
    """HEARTBEAT of this vehicle: MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_ARDUPILOTMEGA.

    ArduPilot's autopilot id makes QGroundControl and MAVProxy decode ``custom_mode`` as an
    ArduSub mode number. base_mode always has MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, plus
    MAV_MODE_FLAG_SAFETY_ARMED when armed. ``system_status`` is a MAV_STATE.
    """
    if not isinstance(custom_mode, int) or not 0 <= custom_mode <= 0xFFFFFFFF:
        raise WireError(f"HEARTBEAT.custom_mode must be a uint32, got {custom_mode!r}")
    if system_status not in _VALID_STATES:
        raise WireError(
            f"HEARTBEAT.system_status must be a MAV_STATE, got {system_status!r}"
        )
    base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base_mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE,
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode,
        custom_mode,
        system_status,
        3,  # mavlink_version: fixed by the protocol (common.xml: "not writable by user")
    )


# --- the streamed status and position --------------------------------------------------------


def time_boot_ms(obs: Observation | None) -> int:
    """The simulated time of the last step in ms (uint32), 0 before the SITL has spoken."""
    return 0 if obs is None else (obs.time_usec // 1000) & 0xFFFFFFFF


def heartbeat(s: VehicleStatus) -> MavlinkMessage:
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


def sys_status_message(sitl_ready: bool, rx: RxCounters = NO_COUNTS,
                       faults: int = 0) -> MavlinkMessage:
    """The receive counters of every link: errors_comm all that was thrown away, errors_count1
    datagrams with bad bytes, errors_count2 datagrams from strangers, errors_count3 frames
    refused by signing, errors_count4 the faults contained (`wire.faults`, every kind; each
    saturating at 65535), drop_rate_comm the bad frames' share of all frames in c%."""
    sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_GPS
               | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
    seen = rx.frames + rx.bad_frames
    drop_rate = 0 if seen == 0 else round(10_000 * rx.bad_frames / seen)
    return mavlink.MAVLink_sys_status_message(
        sensors, sensors, sensors if sitl_ready else 0, 0, 0, -1, -1, drop_rate,
        _uint16(rx.bad_datagrams + rx.dropped_datagrams + rx.signing_refused),
        _uint16(rx.bad_datagrams), _uint16(rx.dropped_datagrams), _uint16(rx.signing_refused),
        _uint16(faults))


def model_constant_messages(qv: QVModel, t_ms: int) -> list[MavlinkMessage]:
    """The controller model's QV constants as NAMED_VALUE_FLOAT (MODEL_CONSTANT_NAMES)."""
    values = zip(MODEL_CONSTANT_NAMES, (*qv.N, qv.Y23, qv.coupling_index), strict=True)
    return [mavlink.MAVLink_named_value_float_message(t_ms, name.encode(), float(v))
            for name, v in values]


def attitude_message(obs: Observation) -> MavlinkMessage:
    return mavlink.MAVLink_attitude_message(time_boot_ms(obs), 0.0, 0.0, float(obs.eta[2]),
                                            0.0, 0.0, float(obs.nu_r[2]))


def _velocity_ned(obs: Observation) -> tuple[float, float]:
    """The water-relative velocity of O turned into NED (the current is not in it); float32's
    range holds any one speed the SITL can send, not always their rotation."""
    vn, ve = body_to_ned(obs.eta[2], obs.nu_r)
    return saturated_float32(vn), saturated_float32(ve)


def local_position_message(obs: Observation) -> MavlinkMessage:
    vn, ve = _velocity_ned(obs)
    return mavlink.MAVLink_local_position_ned_message(
        time_boot_ms(obs), float(obs.eta[0]), float(obs.eta[1]), 0.0, vn, ve, 0.0)


def _clamped(value: float, limit: int) -> int:
    """A finite value as a whole number within +-limit (an integer field's range); NaN is 0."""
    return 0 if math.isnan(value) else round(min(max(value, -limit), limit))


def global_position_message(obs: Observation, origin: GeoOrigin) -> MavlinkMessage:
    """lat/lon of O on the flat earth about the origin (degE7), velocity in cm/s, hdg in cdeg;
    a position off the globe is reported at its edge (lat +-90, lon wrapped), a speed beyond
    int16's cm/s at its bound: a diverging state must not stop the stream."""
    vn, ve = _velocity_ned(obs)
    lat, lon = origin.to_global(float(obs.eta[0]), float(obs.eta[1]))
    lat = min(max(lat, -90.0), 90.0) if not math.isnan(lat) else 0.0
    lon = (lon + 180.0) % 360.0 - 180.0 if math.isfinite(lon) else 0.0
    hdg = round(math.degrees(obs.eta[2]) % 360.0 * 100) % 36000
    return mavlink.MAVLink_global_position_int_message(
        time_boot_ms(obs), to_dege7(lat), to_dege7(lon), 0, 0, _clamped(vn * 100, INT16_MAX),
        _clamped(ve * 100, INT16_MAX), 0, hdg)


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
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
    return mavlink.MAVLink_autopilot_version_message(
        caps, installed_flight_sw_version(), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)


def _with_obs(build: Callable[[Observation], MavlinkMessage]) -> Callable[[VehicleStatus], list]:
    return lambda s: [] if s.obs is None else [build(s.obs)]

# --- the mission's state -----------------------------------------------------------------------


def mission_state(items: int, status: VehicleStatus | None) -> int:
    """MISSION_STATE of a stored mission of `items` items: NO_MISSION without items, else that of
    the mission engine `status` tells of (NOT_STARTED if none runs; UNKNOWN without a status)."""
    if items == 0:
        return mavlink.MISSION_STATE_NO_MISSION
    if status is None:
        return mavlink.MISSION_STATE_UNKNOWN
    if not status.mission_running:
        return mavlink.MISSION_STATE_NOT_STARTED
    if status.mission_complete:
        return mavlink.MISSION_STATE_COMPLETE
    return mavlink.MISSION_STATE_ACTIVE


def mission_mode(status: VehicleStatus | None) -> int:
    """MISSION_CURRENT.mission_mode: 1 in mission mode (AUTO), 0 otherwise or unknown."""
    return 0 if status is None else int(status.mode == MODE_AUTO)


def mission_current_message(
    seq: int, total: int, mission_state: int, mission_mode: int = 0
) -> MavlinkMessage:
    """MISSION_CURRENT: current item ``seq`` of a mission of ``total`` items (0 -> "no mission",
    sent as UINT16_MAX per the message definition), ``mission_state`` a MISSION_STATE, and
    ``mission_mode`` 0 unknown / 1 in mission mode / 2 suspended."""
    if mission_state not in mavlink.enums["MISSION_STATE"] or (
        mission_state == mavlink.MISSION_STATE_ENUM_END
    ):
        raise WireError(
            f"MISSION_CURRENT.mission_state must be a MISSION_STATE, got {mission_state!r}"
        )
    if not 0 <= total < UINT16_MAX:
        raise WireError(f"MISSION_CURRENT.total must be in 0..{UINT16_MAX - 1}, got {total}")
    return mavlink.MAVLink_mission_current_message(
        seq, total if total > 0 else UINT16_MAX, mission_state, mission_mode
    )


def mission_item_reached_message(seq: int) -> MavlinkMessage:
    """MISSION_ITEM_REACHED for item ``seq`` (broadcast whenever a new item is reached)."""
    if not 0 <= seq <= UINT16_MAX:
        raise WireError(f"MISSION_ITEM_REACHED.seq must be in 0..{UINT16_MAX}, got {seq}")
    return mavlink.MAVLink_mission_item_reached_message(seq)


def mission_current_of(s: VehicleStatus) -> list[MavlinkMessage]:
    """The streamed MISSION_CURRENT: none while no mission is stored."""
    if s.mission_items == 0:
        return []
    return [mission_current_message(s.mission_seq, s.mission_items,
                                    mission_state(s.mission_items, s), mission_mode(s))]


BUILDERS: dict[int, Callable[[VehicleStatus], list[MavlinkMessage]]] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: lambda s: [heartbeat(s)],
    _M.MAVLINK_MSG_ID_SYS_STATUS: lambda s: [
        sys_status_message(s.obs is not None and not s.sitl_lost, s.rx,
                           sum(n for _, n in s.faults))],
    _M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: lambda s: model_constant_messages(
        s.qv, time_boot_ms(s.obs)),
    # DT_US: the step is the SITL's, known once it has spoken
    _M.MAVLINK_MSG_ID_NAMED_VALUE_INT: lambda s: ([] if s.obs is None else [
        dt_message(s.dt_us, time_boot_ms(s.obs))]) + rx_counter_messages(s.rx, time_boot_ms(s.obs))
    + fault_counter_messages(s.faults, time_boot_ms(s.obs)),
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: lambda s: [gps_global_origin_message(s.origin)],
    _M.MAVLINK_MSG_ID_HOME_POSITION: lambda s: [home_position_message(s.origin)],
    _M.MAVLINK_MSG_ID_ATTITUDE: _with_obs(attitude_message),
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _with_obs(local_position_message),
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: lambda s: [] if s.obs is None else [
        global_position_message(s.obs, s.origin)],
    _M.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current_of,
    _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda s: [autopilot_version_message()],
}
"""The builder of each streamed or requestable message, from one status record."""
