"""GUIDED targets: where SET_POSITION_TARGET_LOCAL_NED, SET_POSITION_TARGET_GLOBAL_INT or
MAV_CMD_DO_REPOSITION puts the hand point, as pure functions of the message's values and the
vehicle's pose. Whether the point may be flown to (finite, within float32, within MIS_DIST_1WP)
is the acceptance policy's (`autopilot.mission_acceptance.target_problem`), for every frame.

Frames of SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME), x and y in m:

- LOCAL_NED: (x north, y east) from the NED origin;
- LOCAL_OFFSET_NED: (x north, y east) from the current hand point;
- BODY_NED, BODY_OFFSET_NED: (x forward, y right) from the current hand point, turned into NED
  by the current yaw psi (R(psi), seed eq. 3), as ArduPilot reads them.

SET_POSITION_TARGET_GLOBAL_INT (lat_int, lon_int in degE7; frames GLOBAL, GLOBAL_INT,
GLOBAL_RELATIVE_ALT(_INT), GLOBAL_TERRAIN_ALT(_INT), which differ only in altitude, not read) and
DO_REPOSITION's latitude and longitude are taken to NED on the flat earth about the origin, as
global waypoints are (`wire.geo.GeoOrigin.to_ned`). Only the horizontal position is read:
altitude, velocities, yaw and type_mask are not.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.mavlink.commands import CommandParams
from autopilot.tracking import hand_point
from wire.codec import MavlinkMessage, mavlink
from wire.errors import WireError
from wire.geo import DEGE7, GeoOrigin, body_to_ned

OFFSET_FRAMES = (mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_NED,
                 mavlink.MAV_FRAME_BODY_OFFSET_NED)
GLOBAL_FRAMES = (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT,
                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                 mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
TARGET_MESSAGES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT")


class TargetError(WireError, ValueError):
    """A target that cannot be flown; the message says why."""


def position_target_ned(
    frame: int, x_m: float, y_m: float, eta: np.ndarray | None, hand_point_l_m: float
) -> np.ndarray:
    """The hand-point target [north, east] m of a position target given in `frame`; `eta` =
    [x, y, psi] is the current pose (None before the first observation: offsets are refused).
    A NaN or huge value comes out as it goes in: the policy refuses the point."""
    xy = np.array([x_m, y_m], dtype=float)
    if frame == mavlink.MAV_FRAME_LOCAL_NED:
        return xy
    if frame not in OFFSET_FRAMES:
        raise TargetError(f"frame {frame} not supported")
    if eta is None:
        raise TargetError(f"frame {frame} not supported before the first position "
                          "(no SITL data yet)")
    if frame != mavlink.MAV_FRAME_LOCAL_OFFSET_NED:
        xy = body_to_ned(float(eta[2]), xy)
    return hand_point(eta, hand_point_l_m) + xy


def global_target_ned(frame: int, lat_int: int, lon_int: int, origin: GeoOrigin) -> np.ndarray:
    """The hand-point target [north, east] m of SET_POSITION_TARGET_GLOBAL_INT (degE7)."""
    if frame not in GLOBAL_FRAMES:
        raise TargetError(f"frame {frame} not supported")
    return _on_the_globe(lat_int / DEGE7, lon_int / DEGE7, origin, "SET_POSITION_TARGET")


def target_of_message(msg: MavlinkMessage, eta: np.ndarray | None, hand_point_l_m: float,
                      origin: GeoOrigin) -> np.ndarray:
    """The hand-point target of one of TARGET_MESSAGES (see the module's docstring)."""
    if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
        return global_target_ned(msg.coordinate_frame, msg.lat_int, msg.lon_int, origin)
    return position_target_ned(msg.coordinate_frame, msg.x, msg.y, eta, hand_point_l_m)


def reposition_target_ned(p: CommandParams, origin: GeoOrigin) -> np.ndarray:
    """The hand-point target [north, east] m of MAV_CMD_DO_REPOSITION: COMMAND_INT's x, y are
    lat, lon in degE7 (its frame is not checked), COMMAND_LONG's param5, param6 in degrees."""
    if p.frame is not None and p.x is not None and p.y is not None:
        lat, lon = p.x / DEGE7, p.y / DEGE7
    else:
        lat, lon = p.param5, p.param6
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise TargetError("DO_REPOSITION needs lat and lon")
    return _on_the_globe(lat, lon, origin, "DO_REPOSITION")


def _on_the_globe(lat: float, lon: float, origin: GeoOrigin, what: str) -> np.ndarray:
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):  # e.g. COMMAND_INT's INT32_MAX
        raise TargetError(f"{what} lat {lat:g}, lon {lon:g} off the globe")
    return np.array(origin.to_ned(lat, lon))
