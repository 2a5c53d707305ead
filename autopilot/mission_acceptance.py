"""What the vehicle may be asked to fly, decided once: the acceptance policy of missions and of
GUIDED targets (DO_REPOSITION, SET_POSITION_TARGET_LOCAL_NED and _GLOBAL_INT in every frame they
are taken in), as pure functions of the parameters in force and where the vehicle is.

Three rules, each written once:
- a point to fly to (a first waypoint, a target) is finite and within float32's range, the
  range of every field it is reported in (`point_problem`): a target made from float32 inputs
  can leave it (a body-frame offset of 3.4e38 m turned by the yaw), and a NaN would make every
  command NaN;
- top speed: no mission may ask for more than the steady surge speed at the surge force limit,
  LIM_SURGE_N / d11 (`Vehicle.top_speed_m_s`); WP_SPEED beyond it refuses the mission (and the
  parameter change that would make it so);
- MIS_DIST_1WP: the reference starts at the first waypoint (or the GUIDED target), so one far
  away would have the vehicle drive at full thrust for as long as it takes, with no word; a
  target farther than MIS_DIST_1WP from the hand point (flat NED distance, m) is refused, and 0
  turns the check off.
The caller says what a refusal becomes (MISSION_ACK's MAV_MISSION_RESULT or COMMAND_ACK's).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from wire.codec import FLOAT32_MAX, mavlink
from wire.errors import MissionRejected
from wire.geo import GeoOrigin
from wire.mission_items import MissionItem
from wire.planner import MissionPlan, plan_mission
from wire.vehicle import Vehicle


def top_speed_m_s(model: Vehicle, params: Mapping[str, float]) -> float:
    """The steady surge speed at the surge force limit, LIM_SURGE_N / d11 (m/s)."""
    return model.top_speed_m_s(params["LIM_SURGE_N"])


def speed_problem(model: Vehicle, params: Mapping[str, float]) -> str | None:
    """Why WP_SPEED cannot be flown (beyond the top speed), or None."""
    top_speed = top_speed_m_s(model, params)
    if params["WP_SPEED"] <= top_speed:
        return None
    return (f"WP_SPEED {params['WP_SPEED']:g} m/s is beyond the vehicle's top speed "
            f"{top_speed:.3g} m/s (LIM_SURGE_N / d11)")


def distance_over_limit_m(target_ned_m: np.ndarray, here_ned_m: np.ndarray,
                         params: Mapping[str, float]) -> float | None:
    """The flat NED distance (m) from the hand point `here` to a first target, if it is over
    MIS_DIST_1WP; None if within it, or if MIS_DIST_1WP is 0 (off)."""
    limit_m = params["MIS_DIST_1WP"]
    distance_m = float(np.hypot(*(np.asarray(target_ned_m) - np.asarray(here_ned_m))))
    return distance_m if limit_m > 0 and distance_m > limit_m else None


def point_problem(point_ned_m: np.ndarray) -> str | None:
    """Why a point [north, east] m cannot be flown to: not finite, or beyond float32; None."""
    north, east = float(point_ned_m[0]), float(point_ned_m[1])
    if not (math.isfinite(north) and math.isfinite(east)):
        return f"({north:g}, {east:g}) m: north and east must be finite"
    if max(abs(north), abs(east)) > FLOAT32_MAX:
        return (f"({north:.3g}, {east:.3g}) m: beyond float32's range "
                f"(+-{FLOAT32_MAX:.4g})")
    return None


def target_problem(target_ned_m: np.ndarray, here_ned_m: np.ndarray | None,
                   params: Mapping[str, float]) -> str | None:
    """Why a GUIDED target is refused, as a mission's first waypoint would be, or None: the
    point's problem, or its distance over MIS_DIST_1WP (not checked while the vehicle's
    position is unknown, `here` None)."""
    problem = point_problem(target_ned_m)
    if problem is not None:
        return f"target {problem}"
    if here_ned_m is None:
        return None
    distance_m = distance_over_limit_m(target_ned_m, here_ned_m, params)
    if distance_m is None:
        return None
    return (f"target {_metres(distance_m)} m away, over MIS_DIST_1WP "
            f"{params['MIS_DIST_1WP']:.0f} m")


def _metres(distance_m: float) -> str:
    """A distance as a text: whole metres, or three digits and an exponent when it is huge."""
    return f"{distance_m:.0f}" if distance_m < 1e9 else f"{distance_m:.3g}"


def plan_for(items: tuple[MissionItem, ...], model: Vehicle, params: Mapping[str, float],
             origin: GeoOrigin) -> MissionPlan | None:
    """The plan of `items` at WP_SPEED within the top speed (None for no items); raises
    MissionRejected with its MAV_MISSION_RESULT."""
    problem = speed_problem(model, params)
    if problem is not None:
        raise MissionRejected(mavlink.MAV_MISSION_DENIED, problem)
    return plan_mission(items, origin, params["WP_SPEED"], top_speed_m_s(model, params))


def accept_mission(items: tuple[MissionItem, ...], model: Vehicle, params: Mapping[str, float],
                   origin: GeoOrigin, here_ned_m: np.ndarray) -> MissionPlan | None:
    """The plan of a mission the vehicle may fly from the hand point `here`, or MissionRejected
    naming the item: every rule above, once."""
    plan = plan_for(items, model, params, origin)
    if plan is None:
        return None
    problem = point_problem(plan.points_ned_m[0])
    if problem is not None:
        raise MissionRejected(mavlink.MAV_MISSION_DENIED,
                              f"item {plan.seqs[0]}: first waypoint {problem}")
    distance_m = distance_over_limit_m(plan.points_ned_m[0], here_ned_m, params)
    if distance_m is not None:
        top_speed = top_speed_m_s(model, params)
        raise MissionRejected(
            mavlink.MAV_MISSION_DENIED,
            f"item {plan.seqs[0]}: first waypoint {_metres(distance_m)} m away, over MIS_DIST_1WP "
            f"{params['MIS_DIST_1WP']:.0f} m (at least {distance_m / top_speed:.0f} s at the "
            f"top speed {top_speed:.2f} m/s)")
    return plan
