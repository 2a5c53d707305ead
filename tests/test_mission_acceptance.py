"""The mission-acceptance policy (autopilot.mission_acceptance) against numbers worked by hand:
the top speed is LIM_SURGE_N / d11 (ropos: 5000 N / 725 N s/m = 6.8966 m/s), and MIS_DIST_1WP
measures the flat NED distance from the hand point to the first target (a 3-4-5 triangle: a
waypoint 300 m north and 400 m east of the hand point is 500 m away)."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.mission_acceptance import (
    accept_mission,
    distance_over_limit_m,
    speed_problem,
    target_problem,
    top_speed_m_s,
)
from tests.mavlink_helpers import ORIGIN, VEHICLE, home, m, wp
from wire.errors import MissionRejected

TOP_SPEED_M_S = 5000.0 / 725.0  # ropos: max_surge_force_N / d11
HERE = np.array([0.0, 0.0])
FAR = (home(), wp(1, 300.0, 400.0), wp(2, 301.0, 400.0))  # first waypoint 500 m from HERE


def params(**changes: float) -> dict[str, float]:
    return {"LIM_SURGE_N": 5000.0, "WP_SPEED": 0.5, "MIS_DIST_1WP": 1000.0} | changes


def test_top_speed_is_the_surge_limit_over_linear_damping() -> None:
    assert (VEHICLE.max_surge_force_N, VEHICLE.d11) == (5000.0, 725.0)
    assert top_speed_m_s(VEHICLE, params()) == pytest.approx(6.896551724, rel=1e-9)
    assert top_speed_m_s(VEHICLE, params(LIM_SURGE_N=1450.0)) == pytest.approx(2.0)


def test_wp_speed_beyond_the_top_speed_is_refused_and_just_below_it_is_not() -> None:
    assert speed_problem(VEHICLE, params(WP_SPEED=6.89)) is None
    problem = speed_problem(VEHICLE, params(WP_SPEED=6.9))
    assert problem == ("WP_SPEED 6.9 m/s is beyond the vehicle's top speed 6.9 m/s "
                       "(LIM_SURGE_N / d11)")
    with pytest.raises(MissionRejected) as refused:
        accept_mission(FAR, VEHICLE, params(WP_SPEED=6.9), ORIGIN, HERE)
    assert refused.value.result == m.MAV_MISSION_DENIED


@pytest.mark.parametrize(("limit_m", "over"), [(499.0, 500.0), (500.0, None), (0.0, None)])
def test_the_first_target_distance_is_the_flat_ned_distance(limit_m: float,
                                                            over: float | None) -> None:
    got = distance_over_limit_m(np.array([300.0, 400.0]), HERE, params(MIS_DIST_1WP=limit_m))
    assert got == (None if over is None else pytest.approx(over, abs=1e-9))


def test_a_mission_whose_first_waypoint_is_too_far_names_the_item_and_the_time() -> None:
    with pytest.raises(MissionRejected) as refused:
        accept_mission(FAR, VEHICLE, params(MIS_DIST_1WP=499.0), ORIGIN, HERE)
    # 500 m at 6.8966 m/s: 72.5 s, said as at least 72 s
    assert refused.value.result == m.MAV_MISSION_DENIED
    assert refused.value.reason == ("item 1: first waypoint 500 m away, over MIS_DIST_1WP 499 m "
                                    "(at least 72 s at the top speed 6.90 m/s)")
    plan = accept_mission(FAR, VEHICLE, params(MIS_DIST_1WP=500.0), ORIGIN, HERE)
    assert plan is not None and plan.seqs[0] == 1
    np.testing.assert_allclose(plan.points_ned_m[0], [300.0, 400.0], atol=1e-4)


def test_no_items_is_no_plan() -> None:
    assert accept_mission((), VEHICLE, params(), ORIGIN, HERE) is None


def test_a_guided_target_is_held_to_the_same_limit_as_a_first_waypoint() -> None:
    target = np.array([30.0, 40.0])  # 50 m from HERE
    assert target_problem(target, HERE, params(MIS_DIST_1WP=50.0)) is None
    assert target_problem(target, HERE, params(MIS_DIST_1WP=49.0)) == (
        "target 50 m away, over MIS_DIST_1WP 49 m")
    assert target_problem(target, None, params(MIS_DIST_1WP=1.0)) is None  # position unknown
