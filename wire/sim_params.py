"""The SITL's SIM_* parameters, declared once: what a ground station may change in the simulated
world while it runs (ArduPilot's SIM_* idea), served by the SITL (component 191) and listed by
the autopilot, which relays them (docs/thrusters.md, "Setting SIM_* parameters").

One table, `sim_param_specs(vehicle)`, built from groups: each group is a function of the
vehicle returning its specs; a new group (e.g. the sensors') is one more function in `GROUPS`.
Defaults come from the vehicle file (its optional `[thrusters]` table); names are at most 16
characters (MAVLink's param_id), with the SIM_ prefix the autopilot routes on.
"""

from __future__ import annotations

from collections.abc import Callable

from wire.codec import mavlink
from wire.params import ParamSpec
from wire.vehicle import THRUSTER_RATE_MAX, THRUSTER_TAU_MAX_S, Vehicle

SITL_COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
"""191: the SITL's MAVLink component (the autopilot is 1 of the same system), which serves the
SIM_* parameters."""
SIM_PREFIX = "SIM_"
CHANNELS = ("U", "R")
"""The actuator channels' name suffixes: surge force T_u (N), yaw moment T_r (N m)."""
_UNITS = {"U": ("N", "surge force"), "R": ("N m", "yaw moment")}


def thruster_specs(vehicle: Vehicle) -> tuple[ParamSpec, ...]:
    """SIM_THR_*: lag, rate limit, deadband and efficiency per channel, and the stuck mask."""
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


GROUPS: tuple[Callable[[Vehicle], tuple[ParamSpec, ...]], ...] = (thruster_specs,)


def sim_param_specs(vehicle: Vehicle) -> tuple[ParamSpec, ...]:
    """Every SIM_* parameter of the SITL running `vehicle`, in table order."""
    specs = tuple(spec for group in GROUPS for spec in group(vehicle))
    wrong = [s.name for s in specs if not s.name.startswith(SIM_PREFIX)]
    if wrong:
        raise ValueError(f"SIM_* parameters must start with {SIM_PREFIX}: {', '.join(wrong)}")
    return specs


def is_sim_param(name: str) -> bool:
    return name.startswith(SIM_PREFIX)
