"""What the simulated sensors measure, as the navigation filter takes it: one record per sample.

These are the contract between the SITL's sensor models (which produce them from the truth and
encode them as MAVLink, `wire.sensor_messages`) and the autopilot's navigation filter (which
decodes and fuses them); neither side knows the other's code. Frames: NED (x north, y east),
body FRD, yaw psi from north towards east, as in `wire.geo`. Every `t_s` is the simulated time at
which the sample is *valid* (the instant the sensor measured), not the time it arrived: a
position fix arrives a latency later than its `t_s`, and the filter fuses it as that old.
"""

from __future__ import annotations

from typing import NamedTuple


class HeadingSample(NamedTuple):
    """AHRS/compass: heading and body yaw rate (gyro), each with its own noise; the rate carries
    the gyro's slowly drifting bias."""

    t_s: float
    yaw_rad: float
    yaw_rate_rad_s: float


class DvlSample(NamedTuple):
    """DVL bottom track: the body-frame velocity over ground (water-relative velocity plus the
    current seen in the body frame), forward and starboard."""

    t_s: float
    u_ground_m_s: float
    v_ground_m_s: float


class PositionFix(NamedTuple):
    """A USBL or surface-GNSS fix of the body origin O in local NED, with the 1-sigma horizontal
    accuracy the sensor reports (an outlier reports the same sigma as a good fix)."""

    t_s: float
    north_m: float
    east_m: float
    sigma_m: float


SensorSample = HeadingSample | DvlSample | PositionFix
