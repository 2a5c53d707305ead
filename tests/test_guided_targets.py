"""GUIDED targets get the checks a mission's first waypoint gets, sans-IO, for every
SET_POSITION_TARGET_* message and every frame it is taken in: finite, within float32, within
MIS_DIST_1WP of the hand point; a refusal is a STATUSTEXT naming why (these messages have no
ACK) and the target in force stays. Distances from the geometry (the hand point is l = 1.3 m
ahead of O, ropos's start is (-2, 6) facing north; a 3-4-5 triangle), degrees from the WGS-84
series (`metres_per_degree`), frame numbers from pymavlink's dialect."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from tests.mavlink_helpers import (
    ARDUSUB_GUIDED,
    ORIGIN,
    Harness,
    joined_statustexts,
    m,
    metres_per_degree,
)

HAND = np.array([-2.0 + 1.3, 6.0])  # ropos's start pose (-2, 6, 0), l = 1.3 m
LOCAL_FRAMES = (m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_LOCAL_OFFSET_NED, m.MAV_FRAME_BODY_NED,
                m.MAV_FRAME_BODY_OFFSET_NED)
GLOBAL_FRAMES = (m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                 m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
MASK = 0b110111111000  # position only


def local(frame: int, x: float, y: float) -> object:
    return m.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, MASK, x, y, 0, 0, 0, 0, 0, 0, 0, 0, 0)


def global_int(frame: int, lat_deg: float, lon_deg: float) -> object:
    return m.MAVLink_set_position_target_global_int_message(
        0, 1, 1, frame, MASK, round(lat_deg * 1e7), round(lon_deg * 1e7), 0, 0, 0, 0, 0, 0,
        0, 0, 0)


def in_guided(observed: bool = True) -> Harness:
    h = Harness()
    if observed:
        h.observe(0)
    assert h.set_mode(ARDUSUB_GUIDED).result == m.MAV_RESULT_ACCEPTED
    return h


def refusal(replies: list) -> str | None:
    texts = [t for t in joined_statustexts(replies) if t.startswith("position target")]
    assert len(texts) <= 1, texts
    return texts[0] if texts else None


def target_offset(frame: int, north: float, east: float) -> tuple[float, float]:
    """(x, y) of a message in `frame` for a point `north`, `east` m from the hand point, facing
    north (forward = north, right = east)."""
    if frame == m.MAV_FRAME_LOCAL_NED:
        return HAND[0] + north, HAND[1] + east
    return north, east


@pytest.mark.parametrize("frame", LOCAL_FRAMES)
def test_a_local_target_within_mis_dist_1wp_is_taken(frame: int) -> None:
    h = in_guided()
    assert h.param_set("MIS_DIST_1WP", 50.0)
    assert refusal(h.gcs(local(frame, *target_offset(frame, 30.0, 40.0)))) is None  # 50 m
    np.testing.assert_allclose(h.node.commander.hold_point, HAND + np.array([30.0, 40.0]),
                               atol=1e-4)


@pytest.mark.parametrize("frame", LOCAL_FRAMES)
def test_a_local_target_beyond_mis_dist_1wp_is_refused_and_the_old_one_stays(frame: int) -> None:
    h = in_guided()
    assert h.param_set("MIS_DIST_1WP", 49.0)
    h.observe(1)  # the hold point is where the hand point is
    before = h.node.commander.hold_point.copy()
    text = refusal(h.gcs(local(frame, *target_offset(frame, 30.0, 40.0))))
    assert text == "position target refused: target 50 m away, over MIS_DIST_1WP 49 m"
    np.testing.assert_array_equal(h.node.commander.hold_point, before)


@pytest.mark.parametrize("frame", LOCAL_FRAMES)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_local_target_that_is_not_finite_is_refused(frame: int, bad: float) -> None:
    h = in_guided()
    assert h.param_set("MIS_DIST_1WP", 0.0)  # no distance check: the point check alone
    text = refusal(h.gcs(local(frame, bad, 1.0)))
    assert text is not None and text.endswith("north and east must be finite")
    assert h.node.commander.hold_point is None or np.all(np.isfinite(
        h.node.commander.hold_point))


@pytest.mark.parametrize("frame", GLOBAL_FRAMES)
def test_a_global_target_is_taken_on_the_flat_earth_about_the_origin(frame: int) -> None:
    north_per_deg, east_per_deg = metres_per_degree(ORIGIN.lat_deg)
    h = in_guided()
    # 0.0001 deg north and east of the origin: 11.1 m and 8.9 m
    assert refusal(h.gcs(global_int(frame, ORIGIN.lat_deg + 1e-4, ORIGIN.lon_deg + 1e-4))) is None
    np.testing.assert_allclose(h.node.commander.hold_point,
                               [1e-4 * north_per_deg, 1e-4 * east_per_deg], rtol=1e-5)


@pytest.mark.parametrize("frame", GLOBAL_FRAMES)
def test_a_global_target_beyond_mis_dist_1wp_is_refused(frame: int) -> None:
    north_per_deg, _ = metres_per_degree(ORIGIN.lat_deg)
    h = in_guided()
    text = refusal(h.gcs(global_int(frame, ORIGIN.lat_deg + 0.1, ORIGIN.lon_deg)))
    # 0.1 deg north of the origin, which is 6 m from the hand point: 11.1 km
    distance = float(np.hypot(0.1 * north_per_deg - HAND[0], HAND[1]))
    assert text is not None and "over MIS_DIST_1WP 1000 m" in text
    said = re.search(r"refused: target (\d+) m away", text)
    assert said is not None and abs(float(said.group(1)) - distance) <= 1.0  # whole metres


def test_a_global_target_off_the_globe_or_in_a_local_frame_is_refused() -> None:
    h = in_guided()
    assert "off the globe" in refusal(h.gcs(global_int(m.MAV_FRAME_GLOBAL_INT, 95.0, 0.0)))
    text = refusal(h.gcs(global_int(m.MAV_FRAME_LOCAL_NED, ORIGIN.lat_deg, ORIGIN.lon_deg)))
    assert text == f"position target refused: frame {m.MAV_FRAME_LOCAL_NED} not supported"


def test_before_the_first_state_a_target_is_measured_from_the_start_pose() -> None:
    """As a mission's first waypoint is: no position yet is no licence to go anywhere."""
    h = in_guided(observed=False)
    text = refusal(h.gcs(local(m.MAV_FRAME_LOCAL_NED, HAND[0] + 3000.0, HAND[1] + 4000.0)))
    assert text == "position target refused: target 5000 m away, over MIS_DIST_1WP 1000 m"
    assert h.node.commander.hold_point is None


def test_a_reposition_is_held_to_the_same_rules_before_the_first_state() -> None:
    h = Harness()
    ack, replies = h.command(m.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan,
                             ORIGIN.lat_deg + 0.1, ORIGIN.lon_deg, 0)
    assert ack.result == m.MAV_RESULT_DENIED
    assert any("over MIS_DIST_1WP 1000 m" in t for t in joined_statustexts(replies))


def test_a_target_outside_guided_is_ignored_and_said() -> None:
    h = Harness()
    h.observe(0)
    for msg in (local(m.MAV_FRAME_LOCAL_NED, 0.0, 0.0),
                global_int(m.MAV_FRAME_GLOBAL_INT, ORIGIN.lat_deg, ORIGIN.lon_deg)):
        assert refusal(h.gcs(msg)) == "position target ignored: not in GUIDED"
