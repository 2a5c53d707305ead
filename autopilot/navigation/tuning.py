"""The filter's tuning as one frozen record: process noise, measurement noise, the gate, the
start and the history kept for delayed fixes. Each value checked where it is defined.

Process noise is white in continuous time, as spectral densities q (units per second of the
variance it adds): accelerations on u_r, v_r, r (what the model gets wrong: force errors,
unmodelled drag), and the random walks of the current and the gyro bias. Over a step dt the
discrete covariance added is Q = diag(q) dt on those states (`process_noise`).
Measurement noise: the AHRS's and the DVL's 1-sigma figures (the sensor profile's, when one is
given: `tuning_for_profile`); a position fix carries its own sigma.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from autopilot.navigation.model import BIAS, PSI, STATE_SIZE, VX, VY, R, U, V, X, Y
from wire.sensor_profile import SensorProfile


@dataclass(frozen=True)
class NavTuning:
    q_surge_m2_s3: float = 1e-4
    q_sway_m2_s3: float = 1e-4
    q_yaw_rate_rad2_s3: float = 1e-5
    q_current_m2_s3: float = 1e-6
    q_gyro_bias_rad2_s3: float = 1e-9
    sigma_yaw_rad: float = math.radians(1.0)
    sigma_yaw_rate_rad_s: float = math.radians(0.2)
    sigma_dvl_m_s: float = 0.01
    gate_probability: float = 0.999  # a good sample rejected one time in 1000
    start_position_sd_m: float = 10.0
    start_yaw_sd_rad: float = math.radians(10.0)
    start_velocity_sd_m_s: float = 0.1
    start_yaw_rate_sd_rad_s: float = 0.05
    start_current_sd_m_s: float = 0.5
    start_gyro_bias_sd_rad_s: float = math.radians(0.5)
    history_s: float = 3.0  # how old a sample may be and still be fused at its time

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"NavTuning.{f.name} must be finite and >= 0, got {value}")
        for name in ("sigma_yaw_rad", "sigma_yaw_rate_rad_s", "sigma_dvl_m_s", "history_s"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"NavTuning.{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 < self.gate_probability < 1.0:
            raise ValueError(
                f"NavTuning.gate_probability must be in (0, 1), got {self.gate_probability}")


def process_noise(tuning: NavTuning, dt_s: float) -> np.ndarray:
    """Q over one step dt_s (9 x 9, diagonal)."""
    q = np.zeros(STATE_SIZE)
    q[U], q[V], q[R] = tuning.q_surge_m2_s3, tuning.q_sway_m2_s3, tuning.q_yaw_rate_rad2_s3
    q[VX] = q[VY] = tuning.q_current_m2_s3
    q[BIAS] = tuning.q_gyro_bias_rad2_s3
    return np.diag(q * dt_s)


def start_covariance(tuning: NavTuning) -> np.ndarray:
    """P at the start: independent, the tuning's start sigmas."""
    sd = np.zeros(STATE_SIZE)
    sd[X] = sd[Y] = tuning.start_position_sd_m
    sd[PSI] = tuning.start_yaw_sd_rad
    sd[U] = sd[V] = tuning.start_velocity_sd_m_s
    sd[R] = tuning.start_yaw_rate_sd_rad_s
    sd[VX] = sd[VY] = tuning.start_current_sd_m_s
    sd[BIAS] = tuning.start_gyro_bias_sd_rad_s
    return np.diag(np.square(sd))


def start_state(eta: np.ndarray) -> np.ndarray:
    """The mean at the start: the pose eta = [x, y, psi], at rest in still water, no bias."""
    s = np.zeros(STATE_SIZE)
    s[X], s[Y], s[PSI] = eta[0], eta[1], eta[2]
    return s


_SIGMA_FLOOR = 1e-9  # a profile may say a sigma is 0 (a perfect sensor); the filter needs R > 0


def tuning_for_profile(profile: SensorProfile, base: NavTuning | None = None) -> NavTuning:
    """`base` (the defaults) with the measurement noise of the profile's sensors, each sigma
    times its noise_scale as the SITL draws it: the AHRS's heading (its constant bias, which the
    filter does not estimate, added in quadrature) and yaw rate, the DVL's larger axis; the gyro
    bias's random walk q as its density q^2 and its start value within the start sigma; the
    history long enough for the fixes' and the DVL's latency, with a second to spare."""
    base = NavTuning() if base is None else base
    scale, changes = profile.noise_scale, {}
    if profile.ahrs is not None:
        a = profile.ahrs
        changes.update(
            sigma_yaw_rad=max(math.hypot(scale * a.heading_sigma_rad, a.heading_bias_rad),
                              _SIGMA_FLOOR),
            sigma_yaw_rate_rad_s=max(scale * a.yaw_rate_sigma_rad_s, _SIGMA_FLOOR),
            q_gyro_bias_rad2_s3=a.gyro_bias_walk_rad_s_sqrt_s ** 2,
            start_gyro_bias_sd_rad_s=max(base.start_gyro_bias_sd_rad_s,
                                         abs(a.gyro_bias_rad_s)))
    latencies = [0.0]
    if profile.dvl is not None:
        changes["sigma_dvl_m_s"] = scale * max(profile.dvl.sigma_u_m_s, profile.dvl.sigma_v_m_s)
        latencies.append(profile.dvl.latency_s)
    if profile.fix is not None:
        latencies.append(profile.fix.latency_s)
    changes["history_s"] = max(base.history_s, max(latencies) + 1.0)
    return replace(base, **changes)
