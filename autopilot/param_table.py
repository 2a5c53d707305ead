"""The autopilot's tunable parameters, declared once, and how they become a controller.

Served over the MAVLink parameter protocol from this one table (names at most 16 characters, as
MAVLink's param_id allows, with a module prefix as PX4 does). Defaults come from the law chosen
on the command line (the seed's gains for it) and from the vehicle file: its `[control]` section
(l, s_f, whose ranges are the file's own, `wire.vehicle.CONTROL_KEYS`) and its actuator limits.
Every check of a value is here: a range, a whole number, or a validator (l + Y23 > 0 for
CTRL_HAND_L). The in-process path builds its controller through this same table
(`controller_for`), so it can hold no value the autopilot would refuse.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from autopilot.controller import TrackingController, make_controller
from autopilot.gcs_watch import GcsAction
from autopilot.guided_motion import GUIDED_TIMEOUT_S
from autopilot.laws import LAWS, law_named, law_of_code
from autopilot.laws.settings import Gains
from autopilot.mavlink.params import ParamRejected, ParamSpec, ParamStore, ValueCheck
from autopilot.mission_acceptance import plan_for, speed_problem
from autopilot.navigation.params import NAV_PARAMS
from wire.errors import MissionRejected
from wire.geo import GeoOrigin
from wire.mission_items import MissionItem
from wire.planner import MissionPlan
from wire.vehicle import (
    HAND_POINT_L,
    SCALING_S_F,
    ControlKey,
    Vehicle,
    VehicleFile,
    hand_point_problem,
)

_GAIN_MAX = 1.0e4
GAIN_PARAMS = {"kv_x": "CTRL_KV_X", "kp_x": "CTRL_KP_X", "ki_x": "CTRL_KI_X",
               "kv_y": "CTRL_KV_Y", "kp_y": "CTRL_KP_Y", "ki_y": "CTRL_KI_Y"}


def _control_spec(key: ControlKey, default: float, check: ValueCheck | None = None) -> ParamSpec:
    return ParamSpec(key.param, default, key.min, key.max, key.unit, key.description,
                     check=check)


def param_specs(
    law: str, file: VehicleFile, *, model: Vehicle | None = None, eq42_factor: bool = True,
    anti_windup: bool = True,
) -> tuple[ParamSpec, ...]:
    """The table for `law` on the vehicle of `file`; `model` is the controller's own model when
    it is not the file's (a model-mismatch study), which CTRL_HAND_L is checked against."""
    model = file.model if model is None else model
    g = law_named(law).paper_gains

    def hand_point_ok(l_m: float) -> str | None:
        return hand_point_problem(l_m, model.m22, model.m23)

    return (
        ParamSpec("CTRL_TYPE", float(LAWS[law].code), 0, len(LAWS) - 1, "",
                  "tracking law: " + ", ".join(f"{e.code} = {e.name.upper()} ({e.title})"
                                               for e in LAWS.values()), whole=True),
        ParamSpec("CTRL_KV_X", g.kv_x, 1e-6, _GAIN_MAX, "1/s", "velocity gain k_vx"),
        ParamSpec("CTRL_KP_X", g.kp_x, 1e-6, _GAIN_MAX, "1/s^2", "position gain k_px"),
        ParamSpec("CTRL_KI_X", g.ki_x, 1e-6, _GAIN_MAX, "1/s^3", "integral gain k_Ix"),
        ParamSpec("CTRL_KV_Y", g.kv_y, 1e-6, _GAIN_MAX, "1/s", "velocity gain k_vy"),
        ParamSpec("CTRL_KP_Y", g.kp_y, 1e-6, _GAIN_MAX, "1/s^2", "position gain k_py"),
        ParamSpec("CTRL_KI_Y", g.ki_y, 1e-6, _GAIN_MAX, "1/s^3", "integral gain k_Iy"),
        _control_spec(HAND_POINT_L, file.control.hand_point_l_m, check=hand_point_ok),
        _control_spec(SCALING_S_F, file.control.s_f),
        ParamSpec("CTRL_EQ42", 1.0 if eq42_factor else 0.0, 0, 1, "",
                  "QV: 1 = eq. (42) as printed, k_vy (l + Y23); 0 = drop the factor", whole=True),
        ParamSpec("CTRL_AW", 1.0 if anti_windup else 0.0, 0, 1, "",
                  "anti-windup: 1 = no integration while an actuator saturates (not in the "
                  "seed), 0 = integrate always", whole=True),
        ParamSpec("LIM_SURGE_N", model.max_surge_force_N, 1e-6, model.max_surge_force_N, "N",
                  "surge force limit, at most the model file's full-scale actuator output"),
        ParamSpec("LIM_YAW_NM", model.max_yaw_moment_Nm, 1e-6, model.max_yaw_moment_Nm, "N m",
                  "yaw moment limit, at most the model file's full-scale actuator output"),
        ParamSpec("WP_SPEED", 0.5, 1e-3, 20.0, "m/s",
                  "mission speed until a DO_CHANGE_SPEED sets one"),
        ParamSpec("FS_SITL_TMO", 0.5, 0.05, 60.0, "s",
                  "SITL-loss failsafe: no state for this long (wall clock, longer in proportion "
                  "for a SITL slower than real time) disarms, system_status CRITICAL"),
        ParamSpec("FS_GCS_ENABLE", float(GcsAction.HOLD), 0, max(GcsAction), "",
                  "ground-station loss while armed: 0 = continue (warn), 1 = hold position "
                  "(POSHOLD), 2 = stop (disarm, zero thrust)", whole=True),
        ParamSpec("FS_GCS_TMO", 5.0, 0.5, 120.0, "s",
                  "ground-station-loss failsafe: no ground-station HEARTBEAT for this long "
                  "(wall clock), once one has been heard"),
        ParamSpec("SYSID_MYGCS", 255.0, 1, 255, "",
                  "the ground station this vehicle serves (ArduPilot's SYSID_MYGCS): only its "
                  "HEARTBEATs (MAV_TYPE_GCS from this system id) keep the ground-station-loss "
                  "failsafe quiet", whole=True),
        ParamSpec("MIS_DIST_1WP", 1000.0, 0.0, 1e6, "m",
                  "a mission whose first waypoint is farther than this from the vehicle is "
                  "refused; 0 = no limit"),
        ParamSpec("GUID_TIMEOUT", GUIDED_TIMEOUT_S, 0.1, 3600.0, "s",
                  "a GUIDED velocity, position-and-velocity or acceleration target lapses this "
                  "long after it was taken (the SITL's simulated time) unless a new one comes: "
                  "the hand point then holds where the reference was (ArduSub's 3 s)"),
        *NAV_PARAMS,
    )


def controller_from_params(values: Mapping[str, float], model: Vehicle) -> TrackingController:
    law = law_of_code(round(values["CTRL_TYPE"])).name
    gains = Gains(**{field: values[name] for field, name in GAIN_PARAMS.items()})
    return make_controller(
        law, model, gains=gains, hand_point_l_m=values["CTRL_HAND_L"],
        eq42_factor=values["CTRL_EQ42"] == 1.0, anti_windup=values["CTRL_AW"] == 1.0,
        limits=np.array([values["LIM_SURGE_N"], values["LIM_YAW_NM"]]),
        s_f=values["CTRL_SF"],
    )


def after_change(name: str, values: Mapping[str, float], model: Vehicle,
                 items: tuple[MissionItem, ...], origin: GeoOrigin,
                 plan: MissionPlan | None) -> tuple[TrackingController, MissionPlan | None]:
    """The controller and the stored mission's plan once parameter `name` has its new value
    (in `values`); ParamRejected if either cannot be built, so nothing is half-applied."""
    try:
        controller = controller_from_params(values, model)
    except ValueError as exc:
        raise ParamRejected(str(exc)) from exc
    if name in ("WP_SPEED", "LIM_SURGE_N"):
        problem = speed_problem(model, values)
        if problem is not None:
            raise ParamRejected(problem)
        if items:
            try:  # the mission stored is flown at the new speed, within the new top speed
                plan = plan_for(items, model, values, origin)
            except MissionRejected as exc:
                raise ParamRejected(f"the mission stored: {exc.reason}") from exc
    return controller, plan


def values_problem(values: Mapping[str, float], model: Vehicle) -> str | None:
    """What keeps a set of values, each in its range, from being used together (a start from
    parameter files): the controller they build, the mission speed within the top speed; the
    checks `after_change` makes of one change, made of the whole set."""
    try:
        controller_from_params(values, model)
    except ValueError as exc:
        return str(exc)
    return speed_problem(model, values)


def gain_values(gains: Gains) -> dict[str, float]:
    """A gain set as the CTRL_K* parameter values that hold it."""
    return {name: getattr(gains, field) for field, name in GAIN_PARAMS.items()}


def controller_for(
    law: str, file: VehicleFile, *, model: Vehicle | None = None, eq42_factor: bool = True,
    anti_windup: bool = True, values: Mapping[str, float] | None = None,
) -> TrackingController:
    """The controller the autopilot would run, for the in-process path: the table's defaults
    for `law` and `file`, then `values` (parameter name -> value), each checked by the table."""
    model = file.model if model is None else model
    specs = param_specs(law, file, model=model, eq42_factor=eq42_factor, anti_windup=anti_windup)
    return controller_from_params(ParamStore(specs, values).values(), model)
