"""The navigation filter in the autopilot, sans-IO (tests/navigation_loop.py): with the SITL's
sensors the laws fly on the estimate, which stays within its own sigmas of the truth and finds
the current and the gyro bias; ODOMETRY and ESTIMATOR_STATUS carry the estimate and its
covariance; the navigation failsafe trips when the position sigma passes NAV_POS_SD_MAX; with
the SITL's exact state none of this goes out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.navigation.model import BIAS, PSI, VX, VY
from tests.mavlink_helpers import ARDUSUB_AUTO, MISSION, Harness, joined_statustexts, m
from tests.navigation_loop import CURRENT_NED_M_S, GYRO_BIAS_RAD_S, Loop
from wire.codec import float32


def _armed_in_auto(loop: Loop) -> None:
    h = loop.h
    loop.step()  # the SITL's first tick: the node knows the vehicle is there
    assert h.param_set("FS_SITL_TMO", 60.0)
    assert h.upload(MISSION) == m.MAV_MISSION_ACCEPTED
    assert h.set_mode(ARDUSUB_AUTO).result == m.MAV_RESULT_ACCEPTED
    assert h.arm().result == m.MAV_RESULT_ACCEPTED


def test_the_laws_fly_on_an_estimate_within_its_sigmas() -> None:
    loop = Loop()
    _armed_in_auto(loop)
    for _ in range(1000):  # 30 s
        loop.step()
    report = loop.h.node.navigation.report()
    truth = loop.truth[-1]  # the state the last tick measured (loop.x is the step after)
    sd = np.sqrt(np.diag(report.P))
    err = report.s[:6] - truth
    err[PSI] = math.remainder(err[PSI], 2 * math.pi)
    assert np.all(np.abs(err) < 4 * sd[:6]), (err, sd[:6])
    assert np.all(np.abs(report.s[[VX, VY]] - CURRENT_NED_M_S) < 4 * sd[[VX, VY]])
    assert abs(report.s[BIAS] - GYRO_BIAS_RAD_S) < 4 * sd[BIAS]
    assert sd[VX] < 0.02  # the current found, not just its prior sigma (0.5 m/s)
    assert report.good and report.rejected.get("fix", 0) == 0
    # the mission's last item, 0.5, 6.6 for the hand point, reached on the estimate
    assert loop.h.node.commander.mission.complete


def test_odometry_and_estimator_status_carry_the_estimate() -> None:
    loop = Loop()
    _armed_in_auto(loop)
    for _ in range(100):
        loop.step()
    report = loop.h.node.navigation.report()
    got = {x.get_type(): x for x in loop.h.tick(loop.h.now + 10.0)}
    odo, est = got["ODOMETRY"], got["ESTIMATOR_STATUS"]
    assert odo.estimator_type == m.MAV_ESTIMATOR_TYPE_AUTOPILOT
    assert (odo.x, odo.y) == (float32(report.s[0]), float32(report.s[1]))
    assert odo.pose_covariance[0] == float32(report.P[0, 0])  # x, x
    assert odo.pose_covariance[1] == float32(report.P[0, 1])  # x, y
    assert odo.pose_covariance[5] == float32(report.P[0, 2])  # x, yaw
    assert odo.pose_covariance[20] == float32(report.P[2, 2])  # yaw, yaw
    assert math.isnan(odo.pose_covariance[11])  # z: not estimated
    assert odo.velocity_covariance[20] == float32(report.P[5, 5])  # yaw rate
    assert est.pos_horiz_accuracy == pytest.approx(report.position_sd_m, rel=1e-6)
    assert est.flags & m.ESTIMATOR_POS_HORIZ_ABS
    values = [x for x in loop.h.tick(loop.h.now + 20.0) if x.get_type() == "NAMED_VALUE_FLOAT"]
    nav_values = {x.name: x.value for x in values if x.name.startswith("NAV_")}
    assert nav_values == {"NAV_CUR_N": float32(report.s[VX]), "NAV_CUR_E": float32(report.s[VY]),
                          "NAV_GYRO_B": float32(report.s[BIAS])}


def test_with_the_exact_state_no_estimate_goes_out() -> None:
    h = Harness()
    h.observe(0)
    kinds = {x.get_type() for x in h.tick(h.now + 10.0)}
    assert "LOCAL_POSITION_NED" in kinds
    assert not kinds & {"ODOMETRY", "ESTIMATOR_STATUS"}


@pytest.mark.parametrize("action", [0, 1])
def test_the_failsafe_trips_when_the_position_sigma_passes_its_bound(action: int) -> None:
    loop = Loop()
    _armed_in_auto(loop)
    for _ in range(300):
        loop.step()
    nav = loop.h.node.navigation
    bound = 2.0 * nav.report().position_sd_m
    assert loop.h.param_set("NAV_POS_SD_MAX", bound)
    assert loop.h.param_set("NAV_FS_ACTION", action)
    loop.sensors.fixes = loop.sensors.dvl = False  # the filter coasts on the model and the AHRS
    loop.sensors.late_fixes.clear()
    texts: list[str] = []
    for _ in range(3000):
        before = nav.report().position_sd_m
        texts = [t for t in joined_statustexts(loop.step()) if t.startswith("Navigation")]
        if texts:
            break
    after, bound = nav.report().position_sd_m, loop.h.node.params["NAV_POS_SD_MAX"]
    assert before <= bound < after  # at the first step over the bound
    word = "disarmed" if action == 1 else "coasting on"
    assert texts == [f"Navigation: position sd {after:.2f} m over NAV_POS_SD_MAX {bound:g} m: "
                     f"{word}"]
    assert loop.h.node.commander.armed is (action == 0)
    assert not nav.report().good
