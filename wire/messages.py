"""The MAVLink cut between plant and autopilot: what one lockstep step sends and takes.

Per step k the SITL sends ODOMETRY stamped time_usec = k dt (frame_id LOCAL_NED, child_frame_id
BODY_FRD): position of the body origin O in NED, yaw as a quaternion, and the water-relative body
velocities and yaw rate, i.e. what a DVL (water track), a compass and a USBL give, never the true
current. The autopilot answers with HIL_ACTUATOR_CONTROLS stamped with the same time_usec:
controls[0] = T_u / max surge force, controls[1] = T_r / max yaw moment (normalised to [-1, 1] as
PX4 and ArduPilot do), mode carries MAV_MODE_FLAG_SAFETY_ARMED, flags LOCKSTEP.
Ground truth goes out as the DEBUG_FLOAT_ARRAY record "TRUTH" (`wire.records`), only to the truth
link. The step itself is announced as NAMED_VALUE_INT "DT_US" (in microseconds), and the pace as
NAMED_VALUE_FLOAT "SIM_SPEED" (its --speed: 1 wall-clock pace, 0 as fast as possible), with the
first state and with every resend, and so is the full scale of the actuator command:
NAMED_VALUE_FLOAT "SIM_FS_U" [N] and "SIM_FS_R" [N m], the force and moment a command of 1 means
in the SITL (its vehicle file's limits). The autopilot normalises with its own file's limits and
refuses to drive a SITL whose full scale differs (`full_scale_mismatch`). A step the SITL cannot
integrate (the state would not be finite) is not taken: it sends NAMED_VALUE_INT "SIM_FAULT" with
the step and the state it has, never NaN. All values are float32 on the wire. Step numbers come
from time_usec: dt is a whole number of microseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wire.codec import decode_char_field, mavlink
from wire.errors import MessageError

DT_NAME = "DT_US"
SPEED_NAME = "SIM_SPEED"
FULL_SCALE_NAMES = ("SIM_FS_U", "SIM_FS_R")  # surge force [N], yaw moment [N m] at command 1
FAULT_NAME = "SIM_FAULT"
FULL_SCALE_RTOL = 1e-6  # float32 carries ~7 significant digits
_NAN_COVARIANCE = [math.nan] + [0.0] * 20  # MAVLink: first element NaN = covariance unknown


DT_US_MAX = 2**31 - 1  # DT_US travels in NAMED_VALUE_INT.value, an int32


def dt_to_usec(dt_s: float) -> int:
    """A step in seconds as whole microseconds, 1 .. DT_US_MAX (what DT_US can carry)."""
    if not math.isfinite(dt_s):
        raise MessageError(f"dt must be a positive whole number of microseconds, got {dt_s}")
    dt_us = round(dt_s * 1e6)
    if dt_us <= 0 or abs(dt_us - dt_s * 1e6) > 1e-6:
        raise MessageError(f"dt must be a positive whole number of microseconds, got {dt_s}")
    if dt_us > DT_US_MAX:
        raise MessageError(f"dt must be at most {DT_US_MAX} us (DT_US is an int32), got {dt_s}")
    return dt_us


@dataclass(frozen=True)
class Observation:
    """What the autopilot learns of the plant at one step."""

    step: int
    time_usec: int
    eta: np.ndarray  # [x m, y m, psi rad in (-pi, pi]]
    nu_r: np.ndarray  # [u_r m/s, v_r m/s, r rad/s]


@dataclass(frozen=True)
class ActuatorCommand:
    time_usec: int
    normalized: np.ndarray  # [T_u / limit, T_r / limit], clipped to [-1, 1] by the plant
    armed: bool


def dt_message(dt_us: int, time_boot_ms: int = 0) -> mavlink.MAVLink_named_value_int_message:
    """NAMED_VALUE_INT "DT_US": the SITL's step, sent with the first state to a new autopilot and
    with every resend, so the autopilot learns the step from the plant instead of assuming it
    (and passed on by the autopilot to its ground stations)."""
    return mavlink.MAVLink_named_value_int_message(time_boot_ms, DT_NAME.encode(), dt_us)


def odometry_message(time_usec: int, x: np.ndarray) -> mavlink.MAVLink_odometry_message:
    psi = float(x[2])
    q = [math.cos(psi / 2.0), 0.0, 0.0, math.sin(psi / 2.0)]
    return mavlink.MAVLink_odometry_message(
        time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
        float(x[0]), float(x[1]), 0.0, q, float(x[3]), float(x[4]), 0.0,
        0.0, 0.0, float(x[5]), _NAN_COVARIANCE, _NAN_COVARIANCE, 0,
        mavlink.MAV_ESTIMATOR_TYPE_NAIVE,
    )


def decode_odometry(msg: mavlink.MAVLink_odometry_message, dt_us: int) -> Observation:
    frames = (msg.frame_id, msg.child_frame_id)
    if frames != (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD):
        raise MessageError(
            f"ODOMETRY frames must be LOCAL_NED/BODY_FRD, got {msg.frame_id}/{msg.child_frame_id}"
        )
    step, rest = divmod(msg.time_usec, dt_us)
    if rest:
        raise MessageError(f"ODOMETRY time_usec {msg.time_usec} is not a multiple of {dt_us}")
    q0, _, _, q3 = msg.q
    psi = 2.0 * math.atan2(q3, q0)
    psi = math.atan2(math.sin(psi), math.cos(psi))
    return Observation(
        step=step, time_usec=msg.time_usec, eta=np.array([msg.x, msg.y, psi]),
        nu_r=np.array([msg.vx, msg.vy, msg.yawspeed]),
    )


def actuator_message(
    time_usec: int, normalized: np.ndarray, armed: bool
) -> mavlink.MAVLink_hil_actuator_controls_message:
    controls = [0.0] * 16
    controls[0], controls[1] = float(normalized[0]), float(normalized[1])
    mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    return mavlink.MAVLink_hil_actuator_controls_message(
        time_usec, controls, mode, mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
    )


def decode_actuator(msg: mavlink.MAVLink_hil_actuator_controls_message) -> ActuatorCommand:
    values = np.array(msg.controls[:2], dtype=float)
    if not np.all(np.isfinite(values)):
        raise MessageError(f"HIL_ACTUATOR_CONTROLS controls[0:2] not finite: {values}")
    return ActuatorCommand(
        time_usec=msg.time_usec, normalized=values,
        armed=bool(msg.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
    )


def is_dt_message(msg: mavlink.MAVLink_message) -> bool:
    return msg.get_type() == "NAMED_VALUE_INT" and decode_char_field(msg.name) == DT_NAME


def speed_message(speed: float) -> mavlink.MAVLink_named_value_float_message:
    """NAMED_VALUE_FLOAT "SIM_SPEED": how fast the SITL runs, so the autopilot knows how long a
    silence means it is lost."""
    return mavlink.MAVLink_named_value_float_message(0, SPEED_NAME.encode(), float(speed))


def is_speed_message(msg: mavlink.MAVLink_message) -> bool:
    return msg.get_type() == "NAMED_VALUE_FLOAT" and decode_char_field(msg.name) == SPEED_NAME


def full_scale_messages(limits: np.ndarray) -> list[mavlink.MAVLink_named_value_float_message]:
    """The SITL's actuator full scale, SIM_FS_U and SIM_FS_R."""
    return [mavlink.MAVLink_named_value_float_message(0, name.encode(), float(value))
            for name, value in zip(FULL_SCALE_NAMES, limits, strict=True)]


def full_scale_index(msg: mavlink.MAVLink_message) -> int | None:
    """0 for SIM_FS_U, 1 for SIM_FS_R, else None."""
    if msg.get_type() != "NAMED_VALUE_FLOAT":
        return None
    name = decode_char_field(msg.name)
    return FULL_SCALE_NAMES.index(name) if name in FULL_SCALE_NAMES else None


def full_scale_mismatch(announced: np.ndarray, own: np.ndarray) -> str | None:
    """Why a SITL announcing `announced` must not be driven by commands scaled with `own`."""
    announced, own = np.asarray(announced, dtype=float), np.asarray(own, dtype=float)
    if np.allclose(announced, own, rtol=FULL_SCALE_RTOL, atol=0.0):
        return None
    return (f"the SITL's actuator full scale is {announced[0]:g} N, {announced[1]:g} N m; this "
            f"vehicle file's is {own[0]:g} N, {own[1]:g} N m: are both started with the same "
            "vehicle?")


def fault_message(step: int) -> mavlink.MAVLink_named_value_int_message:
    """NAMED_VALUE_INT "SIM_FAULT": step `step` could not be integrated (not finite)."""
    return mavlink.MAVLink_named_value_int_message(0, FAULT_NAME.encode(), step)


def is_fault_message(msg: mavlink.MAVLink_message) -> bool:
    return msg.get_type() == "NAMED_VALUE_INT" and decode_char_field(msg.name) == FAULT_NAME
