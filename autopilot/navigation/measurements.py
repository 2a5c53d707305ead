"""What each sensor sample measures of the filter's state: z, h(s), H = dh/ds, the noise R.

Frames as in `wire.sensor_samples` (NED, body FRD, psi from north towards east).
- Heading (AHRS): yaw psi and the gyro's yaw rate r + b_gyro; the yaw innovation is wrapped to
  (-pi, pi], the state's psi is unwrapped.
- DVL bottom track: the body-frame velocity over ground, nu_r + R(psi)^T V_c: forward
  u_r + cos(psi) V_x + sin(psi) V_y, starboard v_r - sin(psi) V_x + cos(psi) V_y. This is what
  makes the current observable: the model says how fast the vehicle moves through the water
  under the commanded force, the DVL how fast over ground; the difference is the current.
- Position fix: x, y of O with the sigma the fix reports.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from autopilot.navigation.model import BIAS, PSI, STATE_SIZE, VX, VY, R, U, V, X, Y
from autopilot.navigation.tuning import NavTuning
from wire.sensor_samples import DvlSample, HeadingSample, PositionFix, SensorSample


class Measurement(NamedTuple):
    """One sample as the update takes it: innovation z - h(s) (angles wrapped), H, R."""

    kind: str
    innovation: np.ndarray
    H: np.ndarray
    R: np.ndarray


KINDS = ("heading", "dvl", "fix")  # also the order samples of one step are fused in


def kind_of(sample: SensorSample) -> str:
    if isinstance(sample, HeadingSample):
        return "heading"
    if isinstance(sample, DvlSample):
        return "dvl"
    if isinstance(sample, PositionFix):
        return "fix"
    raise TypeError(f"not a sensor sample: {sample!r}")


def wrap_pi(angle_rad: float) -> float:
    """The angle in (-pi, pi]."""
    wrapped = math.atan2(math.sin(angle_rad), math.cos(angle_rad))
    return math.pi if wrapped == -math.pi else wrapped


def predicted(kind: str, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(h(s), H) for a sample of `kind`."""
    if kind == "heading":
        H = np.zeros((2, STATE_SIZE))
        H[0, PSI], H[1, R], H[1, BIAS] = 1.0, 1.0, 1.0
        return np.array([s[PSI], s[R] + s[BIAS]]), H
    if kind == "dvl":
        c, sn = math.cos(s[PSI]), math.sin(s[PSI])
        H = np.zeros((2, STATE_SIZE))
        H[0, U], H[0, VX], H[0, VY] = 1.0, c, sn
        H[1, V], H[1, VX], H[1, VY] = 1.0, -sn, c
        H[0, PSI] = -sn * s[VX] + c * s[VY]
        H[1, PSI] = -c * s[VX] - sn * s[VY]
        return np.array([s[U] + c * s[VX] + sn * s[VY], s[V] - sn * s[VX] + c * s[VY]]), H
    if kind == "fix":
        H = np.zeros((2, STATE_SIZE))
        H[0, X], H[1, Y] = 1.0, 1.0
        return np.array([s[X], s[Y]]), H
    raise ValueError(f"unknown measurement kind {kind!r}")


def measurement(sample: SensorSample, s: np.ndarray, tuning: NavTuning) -> Measurement:
    """The sample against state s."""
    kind = kind_of(sample)
    h, H = predicted(kind, s)
    if isinstance(sample, HeadingSample):
        z = np.array([sample.yaw_rad, sample.yaw_rate_rad_s])
        sd = (tuning.sigma_yaw_rad, tuning.sigma_yaw_rate_rad_s)
    elif isinstance(sample, DvlSample):
        z = np.array([sample.u_ground_m_s, sample.v_ground_m_s])
        sd = (tuning.sigma_dvl_m_s, tuning.sigma_dvl_m_s)
    else:
        z = np.array([sample.north_m, sample.east_m])
        sd = (sample.sigma_m, sample.sigma_m)
    innovation = z - h
    if kind == "heading":
        innovation[0] = wrap_pi(float(innovation[0]))
    return Measurement(kind, innovation, H, np.array([[sd[0] * sd[0], 0.0],
                                                      [0.0, sd[1] * sd[1]]]))
