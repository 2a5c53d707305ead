"""The navigation filter is consistent: over N Monte Carlo runs, the NEES averaged at each step
lies within its two-sided 95 % chi-square bounds (N n degrees of freedom, divided by N) at
most steps; a filter tuned over- or under-confident fails the same check.

Truth and samples come from the filter's own model with the process noise its tuning declares
(tests/navigation_sim.py), the textbook NEES setting (Bar-Shalom, Li, Kirubarajan, Estimation
with Applications to Tracking and Navigation, sec. 5.4.2): what it checks is the filter's
arithmetic, linearisation and delayed fusion, not the model's match to the plant. The runs have
fixes 1 s late, so the rollback is inside the check. The initial error is drawn from the
initial covariance. 20 runs of 150 steps (15 s) are about 3000 filter steps a tuning, a second
or two; they have the power to tell a filter whose noise sigmas are off by a factor of two either
way (tested: under 5 % of the steps inside then, 99 % with the true tuning).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy import stats

from autopilot.navigation.history import NavFilter
from autopilot.navigation.measurements import wrap_pi
from autopilot.navigation.model import PSI, STATE_SIZE
from autopilot.navigation.tuning import NavTuning, start_covariance
from tests.navigation_sim import SimPlan, force_at, simulate
from wire.dynamics import plant_constants
from wire.vehicle import load_vehicle

RUNS = 20
PLAN = SimPlan(steps=150, dt_s=0.1, fix_delay_steps=10)
# started as the autopilot starts it: from a first fix and heading (sigmas of that order)
TRUE = NavTuning(start_position_sd_m=1.0, start_yaw_sd_rad=0.02, start_current_sd_m_s=0.05)
CONSTS = plant_constants(load_vehicle("cybership2"))


def _mean_nees(filter_tuning: NavTuning) -> np.ndarray:
    """The NEES at each step 1..steps, averaged over the runs (same seeds for every tuning)."""
    total = np.zeros(PLAN.steps)
    P0 = start_covariance(TRUE)
    for run in range(RUNS):
        rng = np.random.default_rng(100 + run)
        s_true0 = np.array([0.0, 0.0, 0.3, 0.5, 0.0, 0.0, 0.1, -0.05, 0.002])
        truth, arrivals = simulate(s_true0, CONSTS, TRUE, PLAN, rng)
        s0 = s_true0 + np.linalg.cholesky(P0) @ rng.standard_normal(STATE_SIZE)
        nav = NavFilter(CONSTS, filter_tuning)
        nav.start(0.0, s0, start_covariance(filter_tuning), arrivals[0])
        for k in range(1, PLAN.steps + 1):
            nav.tick(k * PLAN.dt_s, arrivals[k], force_at(k - 1, PLAN))
            s, P, _ = nav.estimate()
            e = s - truth[k]
            e[PSI] = wrap_pi(float(e[PSI]))
            total[k - 1] += float(e @ np.linalg.solve(P, e))
    return total / RUNS


def _share_inside(mean_nees: np.ndarray) -> float:
    dof = RUNS * STATE_SIZE
    lo, hi = stats.chi2.ppf([0.025, 0.975], dof) / RUNS
    return float(np.mean((mean_nees >= lo) & (mean_nees <= hi)))


def test_the_filter_is_consistent() -> None:
    # 95 % bounds: a consistent filter has about 95 % of its steps inside; the steps' NEES are
    # correlated in time (the share varies more from seed to seed), so down to 85 % passes
    assert _share_inside(_mean_nees(TRUE)) >= 0.85


def _scaled(factor: float) -> NavTuning:
    """The true tuning with every velocity and heading noise sigma times `factor` (the
    densities q times factor^2)."""
    return replace(TRUE, q_surge_m2_s3=TRUE.q_surge_m2_s3 * factor ** 2,
                   q_sway_m2_s3=TRUE.q_sway_m2_s3 * factor ** 2,
                   q_yaw_rate_rad2_s3=TRUE.q_yaw_rate_rad2_s3 * factor ** 2,
                   sigma_dvl_m_s=TRUE.sigma_dvl_m_s * factor,
                   sigma_yaw_rad=TRUE.sigma_yaw_rad * factor)


def test_an_over_confident_filter_fails_the_check() -> None:
    """Sigmas half the truth's: the NEES sits above the bounds."""
    mean_nees = _mean_nees(_scaled(0.5))
    assert _share_inside(mean_nees) < 0.5
    assert np.median(mean_nees) > STATE_SIZE


def test_an_under_confident_filter_fails_the_check() -> None:
    """Sigmas twice the truth's: the NEES sits below the bounds."""
    mean_nees = _mean_nees(_scaled(2.0))
    assert _share_inside(mean_nees) < 0.5
    assert np.median(mean_nees) < STATE_SIZE
