"""A closed loop for the navigation's node tests, sans-IO: the SITL's plant (`sitl.plant`, BS3,
constant current) flown by the autopilot's node through `SitlIntake`, which gets the sensors as
MAVLink bytes (`wire.sensor_messages`): an AHRS sample with every step's HIL_SENSOR tick, a DVL
bottom track every `dvl_every` steps, a fix every second arriving `fix_delay_s` late. The noise
is the test's, seeded."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.sitl_intake import SitlIntake
from sitl.plant import Plant
from tests.mavlink_helpers import DT_US, ORIGIN, VEHICLE, Harness
from wire.codec import Codec, MavlinkMessage
from wire.messages import decode_actuator, dt_message, full_scale_messages
from wire.sensor_messages import dvl_message, fix_message, sensor_tick_message
from wire.sensor_samples import DvlSample, HeadingSample, PositionFix

CURRENT_NED_M_S = np.array([0.1, -0.05])
GYRO_BIAS_RAD_S = 0.002


@dataclass
class Sensors:
    sigma_yaw_rad: float = math.radians(1.0)
    sigma_rate_rad_s: float = math.radians(0.2)
    sigma_dvl_m_s: float = 0.01
    sigma_fix_m: float = 0.3
    dvl_every: int = 3
    fix_every_s: float = 1.0
    fix_delay_s: float = 1.0
    fixes: bool = True
    dvl: bool = True
    late_fixes: list[tuple[float, PositionFix]] = field(default_factory=list)


def _wire(msg: MavlinkMessage) -> MavlinkMessage:
    (rx,) = Codec(1, 1).decode(Codec(1, 1).encode(msg))
    return rx


class Loop:
    def __init__(self, sensors: Sensors | None = None, seed: int = 5) -> None:
        self.h = Harness()
        self.intake = SitlIntake(self.h.node)
        for msg in [dt_message(DT_US), *full_scale_messages(VEHICLE.limits)]:
            self.intake.feed(_wire(msg))
        self.sensors = Sensors() if sensors is None else sensors
        self.rng = np.random.default_rng(seed)
        self.plant = Plant.from_vehicle(VEHICLE)
        self.x = np.concatenate((VEHICLE.start_eta, np.zeros(3)))
        self.k = 0
        self.last_out = None
        self.truth: list[np.ndarray] = []

    def _messages(self) -> list[MavlinkMessage]:
        k, x, s, rng = self.k, self.x, self.sensors, self.rng
        t = k * DT_US * 1e-6
        out = []
        if s.dvl and k % s.dvl_every == 0:
            c, sn = math.cos(x[2]), math.sin(x[2])
            vx, vy = CURRENT_NED_M_S
            u = x[3] + c * vx + sn * vy + s.sigma_dvl_m_s * rng.standard_normal()
            v = x[4] - sn * vx + c * vy + s.sigma_dvl_m_s * rng.standard_normal()
            out.append(dvl_message(DvlSample(t, u, v), s.sigma_dvl_m_s, s.sigma_dvl_m_s))
        if s.fixes and round(t * 1e6) % round(s.fix_every_s * 1e6) < DT_US:
            n, e = x[:2] + s.sigma_fix_m * rng.standard_normal(2)
            s.late_fixes.append((t + s.fix_delay_s, PositionFix(t, n, e, s.sigma_fix_m)))
        while s.late_fixes and s.late_fixes[0][0] <= t + 1e-9:
            out.append(fix_message(s.late_fixes.pop(0)[1], ORIGIN))
        yaw = x[2] + s.sigma_yaw_rad * rng.standard_normal()
        rate = x[5] + GYRO_BIAS_RAD_S + s.sigma_rate_rad_s * rng.standard_normal()
        heading = HeadingSample(t, math.atan2(math.sin(yaw), math.cos(yaw)), rate)
        out.append(sensor_tick_message(k * DT_US, heading))
        return out

    def step(self) -> list:
        """One lockstep step: the sensors to the node, its command to the plant. What the
        ground station on link 0 receives of it."""
        self.h.now += 0.001
        received = []
        for msg in self._messages():
            fed = self.intake.feed(_wire(msg))
            received += self.h._to_gcs([*fed.out.broadcast])
            if fed.obs is not None:
                out = self.h.node.on_sitl(fed.obs, self.h.now)
                received += self.h._to_gcs(list(out.broadcast) + list(out.telemetry))
                self.last_out = out
        (actuator,) = self.last_out.to_sitl
        cmd = decode_actuator(_wire(actuator))
        self.truth.append(self.x.copy())
        if cmd.armed:  # the SITL steps only on an armed command
            f = np.clip(cmd.normalized, -1.0, 1.0) * VEHICLE.limits
            self.x = self.plant.step(self.k * DT_US * 1e-6, self.x, f, CURRENT_NED_M_S,
                                     DT_US * 1e-6)
            self.k += 1
        return received
