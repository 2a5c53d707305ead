"""The parameters a sweep may set: each one's type, default, check, unit and meaning, declared once
(`PARAMS`); the spec loader (`studies.sweep_spec`) and the docs' table read them from here."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from analysis.trajectories import PAPER_TRAJECTORIES
from studies.missions import file_problem
from studies.scenarios import MODELS, vehicle_file
from wire.errors import VehicleFileError
from wire.modes import LAW_NAMES


@dataclass(frozen=True)
class Param:
    kind: type  # str, float or bool
    default: object
    check: Callable[[Any], str | None] | None = None
    unit: str = ""
    description: str = ""


def _positive(v: float) -> str | None:
    return None if v > 0.0 else "must be > 0"


def _non_negative(v: float) -> str | None:
    return None if v >= 0.0 else "must be >= 0"


def _one_of(options: tuple[str, ...]) -> Callable[[str], str | None]:
    def check(v: str) -> str | None:
        return None if v in options else f"must be one of {', '.join(options)}"
    return check


def _vehicle_ok(v: str) -> str | None:
    try:
        vehicle_file(v)
    except (VehicleFileError, OSError) as exc:
        return str(exc)
    return None


MISSION_KEYS = ("mission", "wp_speed_m_s")
GAIN_KEYS = ("kv", "kp", "ki", "kv_x", "kp_x", "ki_x", "kv_y", "kp_y", "ki_y")
PARAMS: dict[str, Param] = {
    "vehicle": Param(str, "ropos", _vehicle_ok, "", "bundled vehicle name or vehicle file"),
    "controller": Param(str, "qv", _one_of(LAW_NAMES), "", "tracking law"),
    "trajectory": Param(str, "sine", _one_of(tuple(PAPER_TRAJECTORIES)), "",
                        "the seed's trajectory"),
    "mission": Param(str, None, file_problem, "",
                     "a QGC WPL or .plan file flown instead of the trajectory"),
    "wp_speed_m_s": Param(float, None, _positive, "m/s",
                          "WP_SPEED: a mission's speed until its first DO_CHANGE_SPEED"),
    "speed_scale": Param(float, 1.0, _positive, "", "reference run s times faster: p_d(s t)"),
    **{k: Param(float, None, _positive, "", "gain (default: the law's paper gain); kv, kp, ki "
                "set both axes, kv_x ... ki_y one") for k in GAIN_KEYS},
    "gain_scale": Param(float, 1.0, _positive, "", "k_v, k_p, k_I all times c"),
    "bandwidth_scale": Param(float, 1.0, _positive, "",
                             "k_v w, k_p w^2, k_I w^3: the closed-loop poles times w"),
    "hand_point_l_m": Param(float, None, _positive, "m", "hand point l (default: the file's)"),
    "current_speed_m_s": Param(float, 0.0, _non_negative, "m/s", "mean current speed"),
    "current_direction_deg": Param(float, 0.0, None, "deg",
                                   "direction the current flows towards, from north clockwise"),
    "gm_sigma_m_s": Param(float, 0.0, _non_negative, "m/s",
                          "Gauss-Markov standard deviation per NED axis (0: none)"),
    "gm_tau_s": Param(float, 60.0, _positive, "s", "Gauss-Markov time constant"),
    "start_dx_m": Param(float, 0.0, None, "m", "start north of the vehicle file's start"),
    "start_dy_m": Param(float, 0.0, None, "m", "start east of the vehicle file's start"),
    "start_dpsi_rad": Param(float, 0.0, None, "rad", "start yaw plus the file's"),
    "model": Param(str, "plant", _one_of(MODELS), "",
                   "the controller's model: the plant's, or diagonal (m23 dropped)"),
    "eq42_factor": Param(bool, True, None, "", "QV: eq. (42)'s (l + Y23) factor on k_vy"),
    "anti_windup": Param(bool, True, None, "", "conditional integration while saturated"),
}
