"""The estimate as the ground stations are told it: ODOMETRY with its covariance,
ESTIMATOR_STATUS (the flags and test ratios PX4 and QGroundControl show), and the states no
stock message has (the current, the gyro bias) as NAMED_VALUE_FLOAT. Pure builders of a
`NavReport`; the streams send them only when the filter runs (with the SITL's exact state
there is no estimate, and nothing of this goes out).

ODOMETRY: frame_id LOCAL_NED, child_frame_id BODY_FRD; x, y of O and the yaw (q); vx, vy the
velocity *over ground* in the body frame (MAVLink's meaning: the body's velocity relative to
the local frame, expressed in the child frame), nu_r + R(psi)^T V_c, yawspeed r. Covariances
are the upper triangles of the 6 x 6 matrices (x, y, z, roll, pitch, yaw) and (vx, vy, vz,
rollspeed, pitchspeed, yawspeed), row by row; what the 3-DOF filter does not estimate (z, roll,
pitch and their rates) has NaN variance and zero covariance. The ground velocity's covariance
is J P J^T with J its Jacobian (the DVL's measurement function, which is the same quantity).
estimator_type AUTOPILOT (the autopilot's own estimator), quality 0 (unknown: the
ESTIMATOR_STATUS says how good).
ESTIMATOR_STATUS: ATTITUDE and VELOCITY_HORIZ always; POS_HORIZ_REL, POS_HORIZ_ABS and the
predicted ones while the failsafe's verdict is good; GPS_GLITCH while the last fix was refused.
vel_ratio, pos_horiz_ratio, mag_ratio: the last DVL's, fix's and heading's NIS over its gate
(over 1: refused); pos_horiz_accuracy: the position's 1-sigma along its worst direction, m.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.navigation.intake import NavReport
from autopilot.navigation.measurements import predicted
from autopilot.navigation.model import BIAS, PSI, VX, VY, R, X, Y
from wire.codec import MavlinkMessage, mavlink, saturated_float32

_M = mavlink
_POSE = (X, Y, None, None, None, PSI)  # the filter's state in ODOMETRY's pose order
NAV_VALUE_NAMES = ("NAV_CUR_N", "NAV_CUR_E", "NAV_GYRO_B")
"""NAMED_VALUE_FLOAT names: the current north and east (m/s), the gyro's bias (rad/s)."""


def upper_triangle(C: np.ndarray, known: tuple[bool, ...]) -> list[float]:
    """The 21 entries of a 6 x 6 covariance's upper triangle, row by row; an axis not known has
    NaN variance and zero covariance."""
    out = []
    for i in range(6):
        for j in range(i, 6):
            if not (known[i] and known[j]):
                out.append(math.nan if i == j else 0.0)
            else:
                out.append(saturated_float32(float(C[i, j])))
    return out


def _pose_covariance(P: np.ndarray) -> list[float]:
    C = np.zeros((6, 6))
    for i, a in enumerate(_POSE):
        for j, b in enumerate(_POSE):
            if a is not None and b is not None:
                C[i, j] = P[a, b]
    return upper_triangle(C, tuple(a is not None for a in _POSE))


def _velocity(report: NavReport) -> tuple[np.ndarray, list[float]]:
    """The ground velocity in the body frame and yaw rate, with their covariance."""
    ground, J = predicted("dvl", report.s)
    rows = np.zeros((3, len(report.s)))
    rows[:2], rows[2, R] = J, 1.0
    C3 = rows @ report.P @ rows.T
    C = np.zeros((6, 6))
    index = (0, 1, 5)
    for i, a in enumerate(index):
        for j, b in enumerate(index):
            C[a, b] = C3[i, j]
    return np.array([ground[0], ground[1], report.s[R]]), upper_triangle(
        C, (True, True, False, False, False, True))


def odometry_message(report: NavReport) -> MavlinkMessage:
    psi = float(report.s[PSI])
    velocity, velocity_covariance = _velocity(report)
    return _M.MAVLink_odometry_message(
        report.time_usec, _M.MAV_FRAME_LOCAL_NED, _M.MAV_FRAME_BODY_FRD,
        saturated_float32(float(report.s[X])), saturated_float32(float(report.s[Y])), 0.0,
        [math.cos(psi / 2.0), 0.0, 0.0, math.sin(psi / 2.0)],
        *(saturated_float32(float(v)) for v in velocity[:2]), 0.0, 0.0, 0.0,
        saturated_float32(float(velocity[2])), _pose_covariance(report.P), velocity_covariance,
        0, _M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 0)


def estimator_flags(report: NavReport) -> int:
    flags = _M.ESTIMATOR_ATTITUDE | _M.ESTIMATOR_VELOCITY_HORIZ
    if report.good:
        flags |= (_M.ESTIMATOR_POS_HORIZ_REL | _M.ESTIMATOR_POS_HORIZ_ABS
                  | _M.ESTIMATOR_PRED_POS_HORIZ_REL | _M.ESTIMATOR_PRED_POS_HORIZ_ABS)
    if report.fix_refused:
        flags |= _M.ESTIMATOR_GPS_GLITCH
    return flags


def estimator_status_message(report: NavReport) -> MavlinkMessage:
    ratio = report.ratios.get
    return _M.MAVLink_estimator_status_message(
        report.time_usec, estimator_flags(report), saturated_float32(ratio("dvl", 0.0)),
        saturated_float32(ratio("fix", 0.0)), 0.0, saturated_float32(ratio("heading", 0.0)),
        0.0, 0.0, saturated_float32(report.position_sd_m), 0.0)


def nav_value_messages(report: NavReport, time_boot_ms: int) -> list[MavlinkMessage]:
    values = (report.s[VX], report.s[VY], report.s[BIAS])
    return [_M.MAVLink_named_value_float_message(time_boot_ms, name.encode(),
                                                 saturated_float32(float(v)))
            for name, v in zip(NAV_VALUE_NAMES, values, strict=True)]
