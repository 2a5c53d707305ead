"""The SITL's SIM_* parameters, declared once: what a ground station may change in the simulated
world while it runs (ArduPilot's SIM_* idea), served by the SITL (component 191) and listed by
the autopilot, which relays them (docs/thrusters.md, "Setting SIM_* parameters").

One table, `sim_param_specs(vehicle, sensors)`, built from groups: each group is a function of a
`SimContext` (the vehicle, and the sensor profile when the SITL simulates sensors) returning its
specs; a new group is one more function in `GROUPS`. The thrusters' defaults come from the vehicle
file (its optional `[thrusters]` table), the sensors' from the profile
(`wire.sensor_sim_params`, imported only when there is one: a SITL without sensors has exactly
the thrusters' table, and imports nothing of the sensors). Names are at most 16 characters
(MAVLink's param_id), with the SIM_ prefix the autopilot routes on.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from wire.codec import mavlink
from wire.params import ParamSpec
from wire.vehicle import THRUSTER_RATE_MAX, THRUSTER_TAU_MAX_S, Vehicle

if TYPE_CHECKING:  # a SITL without sensors imports nothing of them
    from wire.sensor_profile import SensorProfile

SITL_COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
"""191: the SITL's MAVLink component (the autopilot is 1 of the same system), which serves the
SIM_* parameters."""
SIM_PREFIX = "SIM_"
CHANNELS = ("U", "R")
"""The actuator channels' name suffixes: surge force T_u (N), yaw moment T_r (N m)."""
_UNITS = {"U": ("N", "surge force"), "R": ("N m", "yaw moment")}


@dataclass(frozen=True)
class SimContext:
    """What the SIM_* groups are built from: the vehicle, and the sensor profile the SITL
    simulates (None: no sensors, no sensor group)."""

    vehicle: Vehicle
    sensors: SensorProfile | None = None


def thruster_specs(context: SimContext) -> tuple[ParamSpec, ...]:
    """SIM_THR_*: lag, rate limit, deadband and efficiency per channel, and the stuck mask."""
    vehicle = context.vehicle
    t = vehicle.thrusters
    specs: list[ParamSpec] = []
    for index, (ch, limit) in enumerate(zip(CHANNELS, vehicle.limits.tolist(), strict=True)):
        unit, what = _UNITS[ch]
        tau_s, rate, deadband = t.channel(index)
        specs += [
            ParamSpec(f"SIM_THR_TAU_{ch}", tau_s, 0.0, THRUSTER_TAU_MAX_S,
                      "s", f"{what} thruster lag time constant (0 = none)"),
            ParamSpec(f"SIM_THR_RATE_{ch}", rate, 0.0, THRUSTER_RATE_MAX,
                      f"{unit}/s", f"{what} thruster rate limit (0 = none)"),
            ParamSpec(f"SIM_THR_DB_{ch}", deadband, 0.0, limit,
                      unit, f"{what} thruster deadband: |command| <= this gives no thrust"),
            ParamSpec(f"SIM_THR_EFF_{ch}", 1.0, 0.0, 1.0, "",
                      f"{what} thruster efficiency, the share of its thrust delivered (fault)"),
        ]
    specs.append(ParamSpec("SIM_THR_STUCK", 0.0, 0, 2 ** len(CHANNELS) - 1, "",
                           "stuck thrusters (fault), a bitmask: 1 = surge, 2 = yaw; each "
                           "holds the output it had", whole=True))
    return tuple(specs)


def sensor_specs(context: SimContext) -> tuple[ParamSpec, ...]:
    """SIM_SNS_*, SIM_AHRS_*, SIM_DVL_*, SIM_FIX_*, SIM_*_BIAS: the sensors' faults and noise
    (`wire.sensor_sim_params`); none without a sensor profile."""
    if context.sensors is None:
        return ()
    from wire.sensor_sim_params import sensor_param_specs
    return sensor_param_specs(context.sensors)


GROUPS: tuple[Callable[[SimContext], tuple[ParamSpec, ...]], ...] = (thruster_specs,
                                                                      sensor_specs)


def sim_param_specs(vehicle: Vehicle,
                    sensors: SensorProfile | None = None) -> tuple[ParamSpec, ...]:
    """Every SIM_* parameter of the SITL running `vehicle` with the sensor profile `sensors`
    (None: none simulated), in table order."""
    context = SimContext(vehicle, sensors)
    specs = tuple(spec for group in GROUPS for spec in group(context))
    wrong = [s.name for s in specs if not s.name.startswith(SIM_PREFIX)]
    if wrong:
        raise ValueError(f"SIM_* parameters must start with {SIM_PREFIX}: {', '.join(wrong)}")
    return specs


def is_sim_param(name: str) -> bool:
    return name.startswith(SIM_PREFIX)


_CHANGE = re.compile(r"SITL: (SIM_\w+) = \S+ from step (\d+)")


def change_text(name: str, value: float, step: int) -> str:
    """The SITL's STATUSTEXT for a change in force from lockstep step `step` (its time step dt):
    relayed by the autopilot, an event in a ground station's recording (`change_step`)."""
    return f"SITL: {name} = {value:g} from step {step}"


def change_step(text: str) -> int | None:
    """The step a SITL's change text names, None for any other text."""
    match = _CHANGE.fullmatch(text)
    return None if match is None else int(match.group(2))
