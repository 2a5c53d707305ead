"""wire.sensor_messages: each sample through real MAVLink 2 bytes and back, and the refusals.

The round trips go through `wire.codec.Codec` (encode to bytes, decode the datagram), so what is
checked is what crosses the socket. Tolerances: float32 keeps 24 significant bits (relative
2**-24 per field); lat/lon are whole degE7, so a position comes back within half of 1e-7 degree
(`tests.mavlink_helpers.metres_per_degree`, an independent WGS-84 formula) per axis.
"""

from __future__ import annotations

import math

import pytest

from tests.mavlink_helpers import metres_per_degree
from wire.codec import Codec, mavlink
from wire.errors import MessageError
from wire.geo import GeoOrigin
from wire.messages import odometry_message
from wire.sensor_messages import (
    AHRS_FIELDS,
    decode_dvl,
    decode_fix,
    decode_sensor_tick,
    dvl_message,
    fix_message,
    is_dvl_odometry,
    sensor_tick_message,
)
from wire.sensor_samples import DvlSample, HeadingSample, PositionFix

F32 = 2.0**-24
ORIGIN = GeoOrigin()


def wire_trip(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    """`msg` as the peer gets it: framed by one codec, parsed from the bytes by another."""
    (back,) = Codec(2, 1).decode_datagram(Codec(1, 191).encode(msg))
    return back


@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.9, math.pi, 3.0 * math.pi / 2.0 - 2 * math.pi])
def test_heading_round_trip(yaw: float) -> None:
    k, dt_us = 1234, 30000
    sample = HeadingSample(k * dt_us * 1e-6, yaw, -0.0123)
    tick = decode_sensor_tick(wire_trip(sensor_tick_message(k * dt_us, sample)))
    assert tick.time_usec == k * dt_us
    assert tick.heading is not None
    assert tick.heading.t_s == sample.t_s  # the same float as k dt_us * 1e-6
    # the heading is the direction of a float32 vector: 2**-24 relative per component
    wrapped = math.remainder(tick.heading.yaw_rad - yaw, 2.0 * math.pi)
    assert abs(wrapped) <= 4 * F32
    assert -math.pi < tick.heading.yaw_rad <= math.pi
    assert tick.heading.yaw_rate_rad_s == pytest.approx(-0.0123, rel=F32)


def test_tick_without_ahrs_has_no_heading_and_no_updated_field() -> None:
    msg = wire_trip(sensor_tick_message(90000, None))
    assert msg.fields_updated == 0
    assert decode_sensor_tick(msg) == (90000, None)


def test_the_tick_carries_only_a_sample_of_its_own_step() -> None:
    with pytest.raises(MessageError, match="no latency"):
        sensor_tick_message(60000, HeadingSample(0.03, 0.0, 0.0))


def test_dvl_round_trip_and_it_is_told_from_the_plant_state() -> None:
    sample = DvlSample(12.0, 0.4321, -0.0567)
    msg = wire_trip(dvl_message(sample, 0.01, 0.02))
    assert is_dvl_odometry(msg)
    assert not is_dvl_odometry(wire_trip(odometry_message(0, [1.0, 2.0, 0.0, 0.0, 0.0, 0.0])))
    reading = decode_dvl(msg)
    assert reading.sample.t_s == 12.0
    assert reading.sample.u_ground_m_s == pytest.approx(0.4321, rel=F32)
    assert reading.sample.v_ground_m_s == pytest.approx(-0.0567, rel=F32)
    assert (reading.sigma_u_m_s, reading.sigma_v_m_s) == pytest.approx((0.01, 0.02), rel=F32)
    assert msg.child_frame_id == mavlink.MAV_FRAME_BODY_FRD
    assert msg.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_UNKNOWN
    assert math.isnan(msg.q[0]) and math.isnan(msg.pose_covariance[0])


@pytest.mark.parametrize("north,east", [(0.0, 0.0), (123.456, -78.9), (-5000.0, 2500.0)])
def test_fix_round_trip_within_a_degE7(north: float, east: float) -> None:
    fix = PositionFix(3.51, north, east, 1.5)
    msg = wire_trip(fix_message(fix, ORIGIN))
    assert msg.time_usec == 3510000  # the time it is valid, not the time sent
    back = decode_fix(msg, ORIGIN)
    per_deg_n, per_deg_e = metres_per_degree(ORIGIN.lat_deg)
    assert abs(back.north_m - north) <= 0.5e-7 * per_deg_n * (1 + 1e-3)
    assert abs(back.east_m - east) <= 0.5e-7 * per_deg_e * (1 + 1e-3)
    assert back.t_s == 3.51 and back.sigma_m == 1.5
    assert not msg.ignore_flags & mavlink.GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY


def bad(msg: mavlink.MAVLink_message, **fields: object) -> mavlink.MAVLink_message:
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def heading_tick() -> mavlink.MAVLink_message:
    return sensor_tick_message(0, HeadingSample(0.0, 1.0, 0.1))


@pytest.mark.parametrize("msg,match", [
    (bad(heading_tick(), zgyro=math.nan), "zgyro must be finite"),
    (bad(heading_tick(), xmag=math.inf), "xmag must be finite"),
    (bad(heading_tick(), xmag=0.0, ymag=0.0), "no heading"),
    (bad(heading_tick(), fields_updated=AHRS_FIELDS & ~mavlink.HIL_SENSOR_UPDATED_YMAG),
     "all or none"),
])
def test_bad_tick_is_refused(msg: mavlink.MAVLink_message, match: str) -> None:
    with pytest.raises(MessageError, match=match):
        decode_sensor_tick(msg)


def dvl() -> mavlink.MAVLink_message:
    return dvl_message(DvlSample(1.0, 0.1, 0.2), 0.01, 0.01)


@pytest.mark.parametrize("msg,match", [
    (bad(dvl(), vx=math.nan), "vx must be finite"),
    (bad(dvl(), vy=-math.inf), "vy must be finite"),
    (bad(dvl(), x=1.0), "not a DVL"),
    (bad(dvl(), child_frame_id=mavlink.MAV_FRAME_LOCAL_NED), "BODY_FRD"),
    (bad(dvl(), velocity_covariance=[0.0] * 21), r"velocity_covariance\[0\] must be > 0"),
    (bad(dvl(), velocity_covariance=[1e-4] * 6 + [math.nan] * 15),
     r"velocity_covariance\[6\] must be finite"),
    (heading_tick(), "expected ODOMETRY"),
])
def test_bad_dvl_is_refused(msg: mavlink.MAVLink_message, match: str) -> None:
    with pytest.raises(MessageError, match=match):
        decode_dvl(msg)


def fix() -> mavlink.MAVLink_message:
    return fix_message(PositionFix(1.0, 10.0, 20.0, 2.0), ORIGIN)


@pytest.mark.parametrize("msg,match", [
    (bad(fix(), horiz_accuracy=math.nan), "horiz_accuracy must be finite"),
    (bad(fix(), horiz_accuracy=0.0), "horiz_accuracy must be > 0"),
    (bad(fix(), fix_type=mavlink.GPS_FIX_TYPE_NO_FIX), "no position"),
    (bad(fix(), lat=91 * 10**7), "off the globe"),
    (bad(fix(), ignore_flags=0xFF), "accuracy ignored"),
])
def test_bad_fix_is_refused(msg: mavlink.MAVLink_message, match: str) -> None:
    with pytest.raises(MessageError, match=match):
        decode_fix(msg, ORIGIN)


@pytest.mark.parametrize("make,match", [
    (lambda: dvl_message(DvlSample(0.0, math.nan, 0.0), 0.01, 0.01), "u_ground_m_s"),
    (lambda: dvl_message(DvlSample(0.0, 0.0, 0.0), 0.0, 0.01), "sigma_u_m_s"),
    (lambda: fix_message(PositionFix(0.0, 0.0, 0.0, -1.0), ORIGIN), "sigma_m"),
    (lambda: fix_message(PositionFix(-1.0, 0.0, 0.0, 1.0), ORIGIN), "t_s"),
    (lambda: fix_message(PositionFix(0.0, 1e8, 0.0, 1.0), ORIGIN), "off the globe"),
    (lambda: sensor_tick_message(0, HeadingSample(0.0, math.inf, 0.0)), "yaw_rad"),
])
def test_bad_sample_is_refused_before_it_is_sent(make, match: str) -> None:
    with pytest.raises(MessageError, match=match):
        make()
