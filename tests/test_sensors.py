"""sitl.sensors: each model's statistics against its profile, the clocks, the latency, the hook.

Every statistical bound is from sampling theory at a two-sided level of ALPHA = 1e-4 (so a run of
this file fails by chance about once in a few thousand): the sample variance of n normal draws
against chi-square(n - 1), a count against its binomial distribution (scipy.stats, the test
extra). Exact claims (rate, latency in steps, valid times, the ground velocity) are checked
exactly, against formulas written here.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from sitl.sensors import SampleClock, SensorSuite, ground_velocity_body, latency_steps
from wire.codec import Codec
from wire.sensor_profile import (
    AhrsProfile,
    DvlProfile,
    FixProfile,
    SensorProfile,
)
from wire.sensor_profile import (
    load_sensor_profile as load,
)

ALPHA = 1e-4
DT_US = 30_000
DT_S = 0.03
X = (10.0, -20.0, 0.7, 0.5, -0.1, 0.02)  # x, y, psi, u_r, v_r, r
CURRENT = (0.05, -0.08)


def variance_ok(samples: np.ndarray, sigma: float) -> bool:
    """The sample variance of n draws of N(mu, sigma^2) within chi-square(n - 1) bounds."""
    n = len(samples)
    s2 = float(np.var(samples, ddof=1))
    lo, hi = stats.chi2.ppf([ALPHA / 2, 1 - ALPHA / 2], n - 1) / (n - 1)
    return lo * sigma**2 <= s2 <= hi * sigma**2


def count_ok(count: int, n: int, p: float) -> bool:
    lo, hi = stats.binom.ppf([ALPHA / 2, 1 - ALPHA / 2], n, p)
    return lo <= count <= hi


def profile(**sections: object) -> SensorProfile:
    return SensorProfile("test", "test profile", **sections)


def run(suite: SensorSuite, steps: int, x=X, current=CURRENT):
    return [suite.measure(k, x, current) for k in range(steps)]


# --- clocks and latency ---------------------------------------------------------------------

@pytest.mark.parametrize("rate_hz", [20.0, 5.0, 4.0, 1.0, 0.1, 7.3])
def test_a_sensor_holds_its_rate_on_the_step_grid(rate_hz: float) -> None:
    clock = SampleClock.of(rate_hz, DT_US)
    n = 10_000
    due = [k for k in range(n) if clock.due(k)]
    # step 0, then one each time t = k dt crosses a whole number of periods 1/f
    assert len(due) == math.floor((n - 1) * DT_S * rate_hz + 1e-9) + 1
    gaps = set(np.diff(due))
    period = 1.0 / (rate_hz * DT_S)
    assert gaps <= {math.floor(period), math.ceil(period)}


def test_a_rate_above_the_step_rate_samples_every_step() -> None:
    clock = SampleClock.of(100.0, DT_US)
    assert all(clock.due(k) for k in range(100))
    assert clock.rate_hz() == pytest.approx(1 / DT_S)


def test_a_fix_measured_at_step_k_is_sent_at_k_plus_the_latency() -> None:
    fix = FixProfile(rate_hz=1.0, sigma_m=1.0, latency_s=1.5)
    assert latency_steps(1.5, DT_US) == 50  # 1.5 s / 0.03 s
    suite = SensorSuite(profile(fix=fix), DT_US, seed=1)
    sent = [(k, f) for k, s in enumerate(run(suite, 2000)) for f in s.fixes]
    measured = [k for k in range(2000) if SampleClock.of(1.0, DT_US).due(k) and k + 50 < 2000]
    assert [k for k, _ in sent] == [k + 50 for k in measured]
    for k, f in sent:
        assert f.t_s == (k - 50) * DT_US * 1e-6  # valid when measured, not when sent


# --- noise, bias, dropouts, outliers ---------------------------------------------------------

def test_ahrs_heading_and_rate_noise_and_constant_heading_bias() -> None:
    ahrs = AhrsProfile(rate_hz=100.0, heading_sigma_rad=0.02, yaw_rate_sigma_rad_s=0.003,
                       heading_bias_rad=0.1)
    samples = [s.heading for s in run(SensorSuite(profile(ahrs=ahrs), DT_US, 2), 5000)]
    yaw = np.array([h.yaw_rad for h in samples])
    rate = np.array([h.yaw_rate_rad_s for h in samples])
    assert variance_ok(yaw, 0.02) and variance_ok(rate, 0.003)
    # the mean heading is psi + bias, within 4.5 standard errors
    assert abs(yaw.mean() - (X[2] + 0.1)) < 4.5 * 0.02 / math.sqrt(len(yaw))
    assert abs(rate.mean() - X[5]) < 4.5 * 0.003 / math.sqrt(len(rate))


def test_the_gyro_bias_random_walk_variance_grows_as_q2_t() -> None:
    q = 1e-3
    ahrs = AhrsProfile(rate_hz=100.0, heading_sigma_rad=0.0, yaw_rate_sigma_rad_s=0.0,
                       gyro_bias_walk_rad_s_sqrt_s=q)
    runs, steps = 400, 300
    bias = np.array([[s.heading.yaw_rate_rad_s - X[5] for s in
                      run(SensorSuite(profile(ahrs=ahrs), DT_US, seed), steps)]
                     for seed in range(runs)])
    for k in (50, 150, 299):  # Var b_k = q^2 k dt: b_0 = 0, one increment per step before k
        assert variance_ok(bias[:, k], q * math.sqrt(k * DT_S)), k
    assert np.all(bias[:, 0] == 0.0)


def test_dvl_measures_the_velocity_over_ground_with_its_noise_and_dropouts() -> None:
    dvl = DvlProfile(rate_hz=100.0, sigma_u_m_s=0.01, sigma_v_m_s=0.03,
                     dropout_probability=0.2)
    n = 6000
    got = [d for s in run(SensorSuite(profile(dvl=dvl), DT_US, 3), n) for d in s.dvl]
    assert count_ok(n - len(got), n, 0.2)
    # independent of the code's formula: R(psi) as a matrix, its transpose on the NED current
    c, s = math.cos(X[2]), math.sin(X[2])
    rotation = np.array([[c, -s], [s, c]])
    u_g, v_g = np.array(X[3:5]) + rotation.T @ np.array(CURRENT)
    assert ground_velocity_body(X[2], X[3], X[4], *CURRENT) == pytest.approx((u_g, v_g),
                                                                              abs=1e-15)
    u = np.array([d.u_ground_m_s for d in got])
    v = np.array([d.v_ground_m_s for d in got])
    assert variance_ok(u, 0.01) and variance_ok(v, 0.03)
    assert abs(u.mean() - u_g) < 4.5 * 0.01 / math.sqrt(len(u))
    assert abs(v.mean() - v_g) < 4.5 * 0.03 / math.sqrt(len(v))


def test_fix_noise_dropouts_and_outliers() -> None:
    fix = FixProfile(rate_hz=100.0, sigma_m=1e-3, dropout_probability=0.1,
                     outlier_probability=0.05, outlier_m=20.0)
    n = 8000
    got = [f for s in run(SensorSuite(profile(fix=fix), DT_US, 4), n) for f in s.fixes]
    assert count_ok(n - len(got), n, 0.1)
    off = np.array([math.hypot(f.north_m - X[0], f.east_m - X[1]) for f in got])
    outliers = off > 10.0  # 20 m against a 1 mm noise: no doubt which is which
    assert count_ok(int(outliers.sum()), len(got), 0.05)
    assert off[outliers] == pytest.approx(20.0, abs=1e-2)  # 20 m, plus 1 mm noise (10 sigma)
    assert all(f.sigma_m == 1e-3 for f in got)  # an outlier claims the same accuracy
    good = [f for f, o in zip(got, outliers, strict=True) if not o]
    assert variance_ok(np.array([f.north_m for f in good]), 1e-3)
    assert variance_ok(np.array([f.east_m for f in good]), 1e-3)


# --- determinism and the runtime hook --------------------------------------------------------

def wire_bytes(seed: int, steps: int = 400, prof: SensorProfile | None = None) -> list[bytes]:
    suite = SensorSuite(prof or load("ropos-usbl"), DT_US, seed)
    codec = Codec(1, 191)
    return [codec.encode(m) for k in range(steps) for m in suite.messages(k, X, CURRENT)]


def test_two_seeded_runs_send_the_same_bytes_and_another_seed_does_not() -> None:
    assert wire_bytes(7) == wire_bytes(7)
    assert wire_bytes(7) != wire_bytes(8)


def test_a_failed_sensor_leaves_the_others_noise_as_in_the_clean_run() -> None:
    clean = load("ropos-usbl")
    failed = replace(clean, dvl=replace(clean.dvl, failed=True))
    a = run(SensorSuite(clean, DT_US, 5), 600)
    b = run(SensorSuite(failed, DT_US, 5), 600)
    assert all(s.dvl == () for s in b) and any(s.dvl for s in a)
    assert [s.fixes for s in a] == [s.fixes for s in b]
    assert [s.heading for s in a] == [s.heading for s in b]


def test_runtime_faults_through_a_new_profile() -> None:
    ahrs = AhrsProfile(rate_hz=100.0, heading_sigma_rad=0.0, yaw_rate_sigma_rad_s=0.0)
    fix = FixProfile(rate_hz=100.0, sigma_m=0.5)
    suite = SensorSuite(profile(ahrs=ahrs, fix=fix), DT_US, 6)
    before = run_from(suite, 0, 1000)
    # a bias step of 0.01 rad/s, a fix outage from t = 40 s to 50 s, noise x 4
    p = suite.profile
    suite.set_profile(replace(p, noise_scale=4.0,
                              ahrs=replace(p.ahrs, gyro_bias_rad_s=0.01),
                              fix=replace(p.fix, outages_s=((40.0, 50.0),))))
    after = run_from(suite, 1000, 2000)
    assert all(s.heading.yaw_rate_rad_s == X[5] for s in before)
    assert all(s.heading.yaw_rate_rad_s == pytest.approx(X[5] + 0.01, abs=1e-15) for s in after)
    times = [f.t_s for s in after for f in s.fixes]
    assert not [t for t in times if 40.0 <= t < 50.0] and len(times) > 600
    assert all(f.sigma_m == 2.0 for s in after for f in s.fixes)
    assert variance_ok(np.array([f.north_m for s in after for f in s.fixes]), 2.0)
    suite.set_profile(replace(suite.profile, ahrs=replace(suite.profile.ahrs, failed=True)))
    assert suite.measure(2000, X, CURRENT).heading is None


def run_from(suite: SensorSuite, start: int, stop: int):
    return [suite.measure(k, X, CURRENT) for k in range(start, stop)]


def test_each_step_is_measured_once_in_order() -> None:
    suite = SensorSuite(load("ropos-usbl"), DT_US, 0)
    suite.measure(0, X, CURRENT)
    with pytest.raises(ValueError, match="step 1 expected, got 0"):
        suite.measure(0, X, CURRENT)


def test_the_tick_closes_each_step() -> None:
    suite = SensorSuite(load("ropos-usbl"), DT_US, 0)
    for k in range(300):
        msgs = suite.messages(k, X, CURRENT)
        assert [m.get_type() for m in msgs][-1] == "HIL_SENSOR"
        assert msgs[-1].time_usec == k * DT_US
        assert [m.get_type() for m in msgs[:-1]].count("HIL_SENSOR") == 0
