"""The sensors' SIM_* parameters: faults and noise a ground station sets while the SITL runs,
each one knob of the sensor profile (`wire.sensor_profile.with_value`), declared once here with
the profile key it sets (`SENSOR_KNOBS`), and the profile a set makes (`profile_after_set`).

The group is the same ten parameters whatever the profile holds, as ArduPilot lists its SIM_*
whether or not that sensor is simulated: a knob of a section the profile lacks (SIM_DVL_FAIL
with no [dvl]) lists 0 and refuses a set, saying so. Its defaults are the profile's values.
SIM_FIX_OUT_S is an action, not a knob: a value V > 0 starts a fix outage of V seconds at the
simulated time it is set (appends [t, t + V) to fix.outages_s); 0 starts none.
Ranges are the profile's own (`wire.sensor_profile`'s constants); the open ends a range cannot
say (noise_scale > 0, a probability < 1) are the spec's `check`, so the autopilot refuses what
the SITL would.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from wire.errors import SensorProfileError
from wire.params import ParamRejected, ParamSpec, ValueCheck
from wire.sensor_profile import (
    MAX_GYRO_BIAS_RAD_S,
    MAX_NOISE_SCALE,
    MAX_OUTAGE_END_S,
    SensorProfile,
    with_value,
)

FIX_OUTAGE = "SIM_FIX_OUT_S"
MAX_OUTAGE_S = 86_400.0  # a day: far beyond any mission here


def _positive(value: float) -> str | None:
    return None if value > 0.0 else "must be > 0"


def _below_one(value: float) -> str | None:
    return None if value < 1.0 else "1 means the sensor never works: set its SIM_*_FAIL"


class SensorKnob(NamedTuple):
    """One parameter: its name, the profile key it sets, range, unit, description."""

    name: str
    key: str
    min: float
    max: float
    unit: str
    description: str
    whole: bool = False
    check: ValueCheck | None = None


SENSOR_KNOBS = (
    SensorKnob("SIM_SNS_NOISE", "noise_scale", 0.0, MAX_NOISE_SCALE, "",
               "multiplies every sensor noise sigma (1 = the profile's)", check=_positive),
    SensorKnob("SIM_AHRS_FAIL", "ahrs.failed", 0, 1, "", "AHRS/compass failed: no heading "
               "or yaw rate (1)", whole=True),
    SensorKnob("SIM_DVL_FAIL", "dvl.failed", 0, 1, "", "DVL failed: no velocity (1)",
               whole=True),
    SensorKnob("SIM_FIX_FAIL", "fix.failed", 0, 1, "", "position fixes failed: none (1)",
               whole=True),
    SensorKnob(FIX_OUTAGE, "fix.outages_s", 0.0, MAX_OUTAGE_S, "s",
               "a fix outage of this many seconds from now (0 = none started)"),
    SensorKnob("SIM_GYR_BIAS", "ahrs.gyro_bias_rad_s", -MAX_GYRO_BIAS_RAD_S,
               MAX_GYRO_BIAS_RAD_S, "rad/s", "gyro yaw-rate bias: a change steps the drifting "
               "bias by the difference"),
    SensorKnob("SIM_HDG_BIAS", "ahrs.heading_bias_rad", -math.pi, math.pi, "rad",
               "heading bias (misalignment, declination error)"),
    SensorKnob("SIM_DVL_DROP", "dvl.dropout_probability", 0.0, 1.0, "",
               "probability a DVL sample is lost", check=_below_one),
    SensorKnob("SIM_FIX_DROP", "fix.dropout_probability", 0.0, 1.0, "",
               "probability a position fix is lost", check=_below_one),
    SensorKnob("SIM_FIX_OUTL", "fix.outlier_probability", 0.0, 1.0, "",
               "probability a position fix is an outlier", check=_below_one),
)
KNOB_OF = {knob.name: knob for knob in SENSOR_KNOBS}


def _current(profile: SensorProfile, knob: SensorKnob) -> float:
    """The profile's value of the knob, as the parameter holds it (0 for a section it lacks,
    and for the outage action)."""
    if knob.name == FIX_OUTAGE:
        return 0.0
    section, _, field = knob.key.partition(".")
    if not field:
        return float(getattr(profile, section))
    table = getattr(profile, section)
    return 0.0 if table is None else float(getattr(table, field))


def sensor_param_specs(profile: SensorProfile) -> tuple[ParamSpec, ...]:
    """The group's specs, with `profile`'s values as defaults."""
    return tuple(ParamSpec(k.name, _current(profile, k), k.min, k.max, k.unit, k.description,
                           whole=k.whole, check=k.check) for k in SENSOR_KNOBS)


def profile_after_set(profile: SensorProfile, name: str, value: float,
                      t_s: float) -> SensorProfile:
    """The profile once sensor parameter `name` is set to `value` at simulated time `t_s`;
    raises ParamRejected naming the parameter and the key if the profile cannot take it."""
    knob = KNOB_OF[name]
    new: object = bool(value) if knob.whole else float(value)
    if name == FIX_OUTAGE:
        if value == 0.0:
            return profile
        fix = profile.fix
        end_s = min(t_s + value, MAX_OUTAGE_END_S)
        new = (*(() if fix is None else fix.outages_s), (t_s, end_s))
    try:
        return with_value(profile, knob.key, new)
    except SensorProfileError as exc:
        raise ParamRejected(f"{name} ({knob.key}): {exc}") from None
