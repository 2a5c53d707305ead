"""Delayed fixes fused as old (autopilot/navigation/history.py): a fix valid at t_s delivered
1 s late leaves the same estimate as the same fix on time, with the same other samples, and
not the one a fix fused as fresh would; outliers are refused and counted."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.navigation.history import NavFilter
from autopilot.navigation.tuning import NavTuning, start_covariance
from tests.navigation_sim import SimPlan, force_at, simulate
from wire.dynamics import plant_constants
from wire.sensor_samples import PositionFix
from wire.vehicle import load_vehicle

TUNING = NavTuning()
CONSTS = plant_constants(load_vehicle("cybership2"))


def _run(plan: SimPlan, arrivals: list[list], s0: np.ndarray) -> NavFilter:
    nav = NavFilter(CONSTS, TUNING)
    nav.start(0.0, s0, start_covariance(TUNING), arrivals[0])
    for k in range(1, plan.steps + 1):
        nav.tick(k * plan.dt_s, arrivals[k], force_at(k - 1, plan))
    return nav


def _as_fresh(arrivals: list[list], dt_s: float) -> list[list]:
    """The same samples, each fix stamped with the step it arrives at."""
    return [[PositionFix(k * dt_s, *s[1:]) if isinstance(s, PositionFix) else s for s in step]
            for k, step in enumerate(arrivals)]


def test_a_fix_one_second_late_is_fused_as_one_second_old() -> None:
    on_time = SimPlan(steps=120, dt_s=0.1, fix_delay_steps=0)
    late = SimPlan(steps=120, dt_s=0.1, fix_delay_steps=10)  # 10 steps of 0.1 s: 1 s late
    truth, arrivals_on_time = simulate(np.zeros(9), CONSTS, TUNING, on_time,
                                       np.random.default_rng(7))
    # the same samples, each fix moved to the step 1 s after its time
    arrivals_late: list[list] = [[s for s in step if not isinstance(s, PositionFix)]
                                 for step in arrivals_on_time]
    for k, step in enumerate(arrivals_on_time):
        for s in step:
            if isinstance(s, PositionFix) and k + 10 <= late.steps:
                arrivals_late[k + 10].append(s)
    # the fixes the late run gets: compare both with the fixes of the last second dropped
    cut = late.steps - 10
    arrivals_on_time = [[s for s in step if not (isinstance(s, PositionFix) and k > cut)]
                        for k, step in enumerate(arrivals_on_time)]
    s0 = truth[0]
    a, b = _run(on_time, arrivals_on_time, s0), _run(late, arrivals_late, s0)
    c = _run(late, _as_fresh(arrivals_late, late.dt_s), s0)
    (s_a, P_a, _), (s_b, P_b, _), (s_c, _, _) = a.estimate(), b.estimate(), c.estimate()
    assert_allclose(s_b, s_a, rtol=0, atol=1e-9)
    assert_allclose(P_b, P_a, rtol=0, atol=1e-9)
    assert b.rollbacks == 12 and a.rollbacks == 0  # fixes at 0, 1, ... 11 s: 12 late ones
    # fused as fresh, a fix 1 s old at ~1 m/s drags the estimate by decimetres
    assert np.max(np.abs(s_c[:2] - s_a[:2])) > 1e-2
    assert np.linalg.norm(s_a[:2] - truth[-1][:2]) < np.linalg.norm(s_c[:2] - truth[-1][:2])


def test_an_outlier_is_refused_and_counted() -> None:
    plan = SimPlan(steps=60, dt_s=0.1, fix_delay_steps=10)
    truth, arrivals = simulate(np.zeros(9), CONSTS, TUNING, plan, np.random.default_rng(8))
    clean = _run(plan, arrivals, truth[0])
    bad = PositionFix(2.0, truth[20][0] + 30.0, truth[20][1], plan.fix_sigma_m)  # 60 sigma
    arrivals[35] = [*arrivals[35], bad]
    with_outlier = _run(plan, arrivals, truth[0])
    assert with_outlier.rejected()["fix"] == clean.rejected()["fix"] + 1
    assert_allclose(with_outlier.estimate()[0], clean.estimate()[0], rtol=0, atol=1e-12)


def test_samples_outside_the_history_are_counted_not_fused() -> None:
    nav = NavFilter(CONSTS, NavTuning(history_s=1.0))
    nav.start(0.0, np.zeros(9), start_covariance(TUNING))
    for k in range(1, 31):
        nav.tick(k * 0.1, [], np.zeros(2))
    before = nav.estimate()[0]
    nav.tick(3.1, [PositionFix(1.0, 5.0, 5.0, 0.5), PositionFix(9.0, 5.0, 5.0, 0.5)],
             np.zeros(2))
    assert (nav.stale, nav.future) == (1, 1)
    assert nav.taken["fix"] == 0
    assert nav.estimate()[0][0] == pytest.approx(before[0], abs=1e-12)
