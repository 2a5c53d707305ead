"""The navigation's intake and tuning, sans-IO: the tuning from a sensor profile's figures, a
repeated HIL_SENSOR tick answered with the same observation and no new filter step, a restarted
SITL starting the filter again, a tick off the step grid refused with a text."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.navigation.intake import Navigation
from autopilot.navigation.tuning import NavTuning, tuning_for_profile
from autopilot.sitl_intake import SitlIntake
from tests.mavlink_helpers import DT_US, ORIGIN, VEHICLE, Harness
from wire.codec import Codec
from wire.messages import dt_message, full_scale_messages
from wire.sensor_messages import fix_message, sensor_tick_message
from wire.sensor_profile import profile_from_dict
from wire.sensor_samples import HeadingSample, PositionFix


def _wire(msg):
    (rx,) = Codec(1, 1).decode(Codec(1, 1).encode(msg))
    return rx


def _tick(k: int, yaw: float = 0.1):
    return _wire(sensor_tick_message(k * DT_US, HeadingSample(k * DT_US * 1e-6, yaw, 0.0)))


def test_the_tuning_takes_the_profiles_figures() -> None:
    profile = profile_from_dict({
        "name": "p", "description": "d", "noise_scale": 2.0,
        "ahrs": {"rate_hz": 20.0, "heading_sigma_rad": 0.003, "yaw_rate_sigma_rad_s": 0.001,
                 "heading_bias_rad": 0.004, "gyro_bias_walk_rad_s_sqrt_s": 1e-4},
        "dvl": {"rate_hz": 5.0, "sigma_u_m_s": 0.01, "sigma_v_m_s": 0.02},
        "fix": {"rate_hz": 1.0, "sigma_m": 1.0, "latency_s": 4.0}})
    tuning = tuning_for_profile(profile)
    assert tuning.sigma_yaw_rad == pytest.approx(math.hypot(2 * 0.003, 0.004))  # 0.0072
    assert tuning.sigma_yaw_rate_rad_s == pytest.approx(0.002)
    assert tuning.sigma_dvl_m_s == pytest.approx(0.04)
    assert tuning.q_gyro_bias_rad2_s3 == pytest.approx(1e-8)
    assert tuning.history_s == pytest.approx(5.0)  # the 4 s latency and a second
    assert tuning.q_surge_m2_s3 == NavTuning().q_surge_m2_s3  # the rest as it was


def test_a_repeated_tick_is_the_same_observation_and_no_new_step() -> None:
    nav = Navigation(VEHICLE, ORIGIN)
    first = nav.take(_tick(0), DT_US)
    second = nav.take(_tick(1), DT_US)
    slots = len(nav.filter._slots)
    again = nav.take(_tick(1), DT_US)
    assert again.step == second.step == 1 and first.step == 0
    assert len(nav.filter._slots) == slots
    # a fix that came with the repeated tick is still fused, at its own time
    assert nav.take(_wire(fix_message(PositionFix(0.0, VEHICLE.start_x_m + 1.0,
                                                  VEHICLE.start_y_m, 0.5), ORIGIN)),
                    DT_US) is None
    moved = nav.take(_tick(1), DT_US)
    assert nav.filter.taken["fix"] == 1 and moved.eta[0] > again.eta[0]


def test_a_restarted_sitl_starts_the_filter_again() -> None:
    nav = Navigation(VEHICLE, ORIGIN)
    for k in range(5):
        nav.take(_tick(k), DT_US)
    obs = nav.take(_tick(0, yaw=-0.5), DT_US)
    assert obs.step == 0 and len(nav.filter._slots) == 1
    assert obs.eta[2] == pytest.approx(-0.5, abs=0.05)  # the new first heading
    np.testing.assert_allclose(obs.eta[:2], VEHICLE.start_eta[:2])


def test_a_tick_off_the_step_grid_is_refused_with_a_text() -> None:
    h = Harness()
    intake = SitlIntake(h.node)
    for msg in [dt_message(DT_US), *full_scale_messages(VEHICLE.limits)]:
        intake.feed(_wire(msg))
    fed = intake.feed(_wire(sensor_tick_message(DT_US + 7, None)))
    assert fed.obs is None
    assert list(h.node.faults.nonzero()) == [("MSG", 1)]
    assert fed.out.said == ["SITL HIL_SENSOR: HIL_SENSOR time_usec 30007 is not a multiple of "
                            "30000 (dropped; counted in ERR_MSG)"]
