"""The simulated sensors on the wire: `wire.sensor_samples` records <-> standard MAVLink messages.

Sans-IO encode and decode, no socket, as real drivers of these sensors send them (docs/sensors.md
says why each message):

- HIL_SENSOR, once per lockstep step k, time_usec = k dt, is the step's tick (as PX4's SITL
  lockstep sends it every step). When the AHRS measured at step k, `fields_updated` carries
  ZGYRO|XMAG|YMAG|ZMAG: zgyro is the yaw rate (rad/s, body z, with the gyro's bias) and the
  magnetometer field points at the measured heading: the horizontal field of strength
  MAG_HORIZONTAL_GAUSS along magnetic north, which is taken to be true north (no declination),
  seen in body FRD: xmag = B cos(psi), ymag = -B sin(psi), zmag = MAG_DOWN_GAUSS; so
  psi = atan2(-ymag, xmag). Otherwise `fields_updated` is 0 and every field is 0.
- ODOMETRY with NaN position and attitude (`pose_covariance[0]` NaN) is the DVL's bottom track:
  child_frame_id BODY_FRD, vx and vy the velocity over ground in the body frame, vz and the
  angular rates NaN (not measured here), `velocity_covariance` [0] and [6] the variances of vx
  and vy, estimator_type UNKNOWN (a raw sensor, not an estimator; PX4 takes UNKNOWN as external
  odometry). time_usec is the instant the DVL measured. The plant's own exact-state ODOMETRY
  (`wire.messages`) always has a finite position, so `is_dvl_odometry` tells the two apart.
- GPS_INPUT is a position fix (USBL or surface GNSS): lat/lon of the local NED position by
  `wire.geo.GeoOrigin`'s flat earth (degE7: 1e-7 deg, 1.1 cm of latitude), horiz_accuracy the
  fix's 1-sigma in m, time_usec the instant the fix is *valid*, not when it was sent, so a late
  fix is known to be late. Altitude, DOP, velocities and the other accuracies are flagged
  ignored; fix_type 3D, satellites 0, GPS time unknown (week 0).

Every float field is float32 on the wire (a value decodes as its float32 rounding). Decoding
refuses a message that is not of this form, or holds a non-finite value where a number must be,
with a `MessageError` naming the message and the field.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from wire.codec import FLOAT32_MAX, MavlinkMessage, float32, mavlink
from wire.errors import MessageError
from wire.geo import DEGE7, GeoOrigin, to_dege7
from wire.sensor_samples import DvlSample, HeadingSample, PositionFix

MAG_HORIZONTAL_GAUSS = 0.23  # an assumption, of the order of the field's horizontal part at
MAG_DOWN_GAUSS = 0.42  # mid latitudes (total about 0.48 gauss); only the direction is used
MAG_MIN_GAUSS = 1e-3  # a horizontal field weaker than this holds no heading
AHRS_FIELDS = (mavlink.HIL_SENSOR_UPDATED_ZGYRO | mavlink.HIL_SENSOR_UPDATED_XMAG
               | mavlink.HIL_SENSOR_UPDATED_YMAG | mavlink.HIL_SENSOR_UPDATED_ZMAG)
GPS_INPUT_IGNORED = (mavlink.GPS_INPUT_IGNORE_FLAG_ALT | mavlink.GPS_INPUT_IGNORE_FLAG_HDOP
                     | mavlink.GPS_INPUT_IGNORE_FLAG_VDOP
                     | mavlink.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
                     | mavlink.GPS_INPUT_IGNORE_FLAG_VEL_VERT
                     | mavlink.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
                     | mavlink.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY)
_COV_SIZE = 21  # upper triangle of a 6x6 matrix, row-major
_VAR_VX, _VAR_VY = 0, 6  # the diagonal entries of vx and vy in that triangle
_UNMEASURED_VAR = (11, 15, 18, 20)  # vz, roll, pitch, yaw rate: NaN, not measured
_NAN = math.nan


def time_usec_of(t_s: float) -> int:
    """A sample's valid time as MAVLink's whole microseconds (a step's t_s = k dt_us * 1e-6)."""
    if not (math.isfinite(t_s) and t_s >= 0.0):
        raise MessageError(f"a sample's t_s must be a finite time >= 0 s, got {t_s}")
    return round(t_s * 1e6)


def t_s_of(time_usec: int) -> float:
    """The inverse of `time_usec_of`: the same float a step's time k dt_us * 1e-6 is."""
    return time_usec * 1e-6


class SensorTick(NamedTuple):
    """One decoded HIL_SENSOR: the step's time, and the AHRS sample if one was measured."""

    time_usec: int
    heading: HeadingSample | None


def sensor_tick_message(time_usec: int, heading: HeadingSample | None
                        ) -> mavlink.MAVLink_hil_sensor_message:
    """HIL_SENSOR of step time `time_usec`, with `heading` (valid at that time) or without."""
    if heading is None:
        return mavlink.MAVLink_hil_sensor_message(time_usec, *[0.0] * 13, 0)
    if time_usec_of(heading.t_s) != time_usec:
        raise MessageError(f"HIL_SENSOR at time_usec {time_usec} cannot carry an AHRS sample "
                           f"valid at t_s {heading.t_s} (the AHRS has no latency)")
    yaw, rate = _finite(heading.yaw_rad, "yaw_rad"), _finite(heading.yaw_rate_rad_s,
                                                               "yaw_rate_rad_s")
    return mavlink.MAVLink_hil_sensor_message(
        time_usec, 0.0, 0.0, 0.0, 0.0, 0.0, rate,
        MAG_HORIZONTAL_GAUSS * math.cos(yaw), -MAG_HORIZONTAL_GAUSS * math.sin(yaw),
        MAG_DOWN_GAUSS, 0.0, 0.0, 0.0, 0.0, AHRS_FIELDS)


def decode_sensor_tick(msg: MavlinkMessage) -> SensorTick:
    """The step's time and its AHRS sample (yaw in (-pi, pi]) from a HIL_SENSOR."""
    _expect(msg, "HIL_SENSOR")
    updated = msg.fields_updated & AHRS_FIELDS
    if updated == 0:
        return SensorTick(msg.time_usec, None)
    if updated != AHRS_FIELDS:
        raise MessageError(f"HIL_SENSOR fields_updated {msg.fields_updated:#x} has part of the "
                           f"AHRS fields {AHRS_FIELDS:#x}: all or none")
    for name in ("zgyro", "xmag", "ymag"):
        _finite(getattr(msg, name), f"HIL_SENSOR {name}")
    if math.hypot(msg.xmag, msg.ymag) < MAG_MIN_GAUSS:
        raise MessageError(f"HIL_SENSOR horizontal field ({msg.xmag:g}, {msg.ymag:g}) gauss is "
                           f"under {MAG_MIN_GAUSS:g}: no heading in it")
    heading = HeadingSample(t_s_of(msg.time_usec), math.atan2(-msg.ymag, msg.xmag),
                            float(msg.zgyro))
    return SensorTick(msg.time_usec, heading)


def dvl_message(sample: DvlSample, sigma_u_m_s: float, sigma_v_m_s: float
                ) -> mavlink.MAVLink_odometry_message:
    """ODOMETRY of a DVL bottom-track sample, with its 1-sigma per body axis."""
    covariance = [0.0] * _COV_SIZE
    covariance[_VAR_VX] = _positive(sigma_u_m_s, "sigma_u_m_s") ** 2
    covariance[_VAR_VY] = _positive(sigma_v_m_s, "sigma_v_m_s") ** 2
    for i in _UNMEASURED_VAR:
        covariance[i] = _NAN
    return mavlink.MAVLink_odometry_message(
        time_usec_of(sample.t_s), mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
        _NAN, _NAN, _NAN, [_NAN, 0.0, 0.0, 0.0],
        _finite(sample.u_ground_m_s, "u_ground_m_s"), _finite(sample.v_ground_m_s,
                                                               "v_ground_m_s"), _NAN,
        _NAN, _NAN, _NAN, [_NAN] + [0.0] * (_COV_SIZE - 1), covariance, 0,
        mavlink.MAV_ESTIMATOR_TYPE_UNKNOWN)


def is_dvl_odometry(msg: MavlinkMessage) -> bool:
    """An ODOMETRY without a position: a DVL's (the plant's exact state always has one)."""
    return msg.get_type() == "ODOMETRY" and math.isnan(msg.x)


class DvlReading(NamedTuple):
    """A decoded DVL ODOMETRY: the sample and the 1-sigma per axis the sensor sent with it."""

    sample: DvlSample
    sigma_u_m_s: float
    sigma_v_m_s: float


def decode_dvl(msg: MavlinkMessage) -> DvlReading:
    """The DVL sample of an ODOMETRY that `dvl_message` made (or a driver of the same form)."""
    _expect(msg, "ODOMETRY")
    if not is_dvl_odometry(msg):
        raise MessageError(f"ODOMETRY with a position x = {msg.x:g} is not a DVL's (its "
                           "position must be NaN)")
    if msg.child_frame_id != mavlink.MAV_FRAME_BODY_FRD:
        raise MessageError(f"DVL ODOMETRY child_frame_id must be BODY_FRD "
                           f"({mavlink.MAV_FRAME_BODY_FRD}), got {msg.child_frame_id}")
    u = _finite(msg.vx, "DVL ODOMETRY vx")
    v = _finite(msg.vy, "DVL ODOMETRY vy")
    var_u = _positive(msg.velocity_covariance[_VAR_VX], "DVL ODOMETRY velocity_covariance[0]")
    var_v = _positive(msg.velocity_covariance[_VAR_VY], "DVL ODOMETRY velocity_covariance[6]")
    return DvlReading(DvlSample(t_s_of(msg.time_usec), u, v), math.sqrt(var_u),
                      math.sqrt(var_v))


def fix_message(fix: PositionFix, origin: GeoOrigin) -> mavlink.MAVLink_gps_input_message:
    """GPS_INPUT of a position fix, stamped with the time it is valid."""
    lat, lon = origin.to_global(_finite(fix.north_m, "north_m"), _finite(fix.east_m, "east_m"))
    if not (-90.0 <= lat <= 90.0):
        raise MessageError(f"fix at {fix.north_m:g} m north is off the globe (lat {lat:g})")
    lon = (lon + 180.0) % 360.0 - 180.0
    return mavlink.MAVLink_gps_input_message(
        time_usec_of(fix.t_s), 0, GPS_INPUT_IGNORED, 0, 0, mavlink.GPS_FIX_TYPE_3D_FIX,
        to_dege7(lat), to_dege7(lon), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        _positive(fix.sigma_m, "sigma_m"), 0.0, 0)


def decode_fix(msg: MavlinkMessage, origin: GeoOrigin) -> PositionFix:
    """The fix of a GPS_INPUT, in the local NED frame of `origin`."""
    _expect(msg, "GPS_INPUT")
    if msg.fix_type < mavlink.GPS_FIX_TYPE_2D_FIX:
        raise MessageError(f"GPS_INPUT fix_type {msg.fix_type} holds no position (2D or "
                           "better needed)")
    if msg.ignore_flags & mavlink.GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY:
        raise MessageError("GPS_INPUT flags horiz_accuracy ignored: a fix needs its accuracy")
    if not (abs(msg.lat) <= 90 * DEGE7 and abs(msg.lon) <= 180 * DEGE7):
        raise MessageError(f"GPS_INPUT lat {msg.lat}, lon {msg.lon} degE7 is off the globe")
    sigma = _positive(msg.horiz_accuracy, "GPS_INPUT horiz_accuracy")
    north, east = origin.to_ned(msg.lat / DEGE7, msg.lon / DEGE7)
    return PositionFix(t_s_of(msg.time_usec), north, east, sigma)


def _expect(msg: MavlinkMessage, kind: str) -> None:
    if msg.get_type() != kind:
        raise MessageError(f"expected {kind}, got {msg.get_type()}")


def _finite(value: float, name: str) -> float:
    """A number a float32 field can carry: finite and within float32's range."""
    value = float(value)
    if not (math.isfinite(value) and abs(value) <= FLOAT32_MAX):
        raise MessageError(f"{name} must be finite (and within float32), got {value}")
    return value


def _positive(value: float, name: str) -> float:
    """A standard deviation or variance: finite, > 0, and > 0 still as float32."""
    value = _finite(value, name)
    if not (value > 0.0 and float32(value) > 0.0):
        raise MessageError(f"{name} must be > 0 (and not 0 as float32), got {value:g}")
    return value
