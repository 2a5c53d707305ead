"""The navigation filter's pieces: the model's and the sensors' Jacobians against central finite
differences, the update against the scalar Kalman formulas, the gate's quantiles against SciPy,
and the pure functions leaving their inputs alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import stats

from autopilot.navigation.ekf import chi2_quantile, predict, update
from autopilot.navigation.health import position_sd_m
from autopilot.navigation.measurements import KINDS, measurement, predicted, wrap_pi
from autopilot.navigation.model import (
    STATE_SIZE,
    X,
    Y,
    state_derivative,
    state_jacobian,
    transition,
    transition_and_jacobian,
)
from autopilot.navigation.tuning import NavTuning, process_noise, start_covariance
from wire.dynamics import plant_constants
from wire.sensor_samples import PositionFix
from wire.vehicle import bundled_vehicle_names, load_vehicle

VEHICLES = bundled_vehicle_names()


def _state(rng: np.random.Generator) -> np.ndarray:
    """A state away from zero in every component, so no Jacobian entry hides behind a zero."""
    return np.array([3.0, -2.0, 2.5, 0.8, -0.2, 0.3, 0.15, -0.1, 0.01]) + 0.1 * rng.standard_normal(
        STATE_SIZE)


def _central(fun, s: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(len(s)):
        e = np.zeros(len(s))
        e[i] = h
        cols.append((fun(s + e) - fun(s - e)) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("name", VEHICLES)
def test_model_jacobian_is_the_derivatives_finite_difference(name: str) -> None:
    p = plant_constants(load_vehicle(name))
    rng = np.random.default_rng(1)
    f = np.array([1.3, -0.4])
    for _ in range(5):
        s = _state(rng)
        assert_allclose(state_jacobian(s, p), _central(lambda z: state_derivative(z, f, p), s),
                        rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("name", VEHICLES)
def test_transition_jacobian_is_the_steps_finite_difference(name: str) -> None:
    p = plant_constants(load_vehicle(name))
    rng = np.random.default_rng(2)
    f = np.array([0.7, 0.2])
    for dt_s in (0.03, 0.2):
        s = _state(rng)
        s_next, F = transition_and_jacobian(s, f, dt_s, p)
        assert_allclose(s_next, transition(s, f, dt_s, p), rtol=0, atol=0)
        assert_allclose(F, _central(lambda z, dt_s=dt_s: transition(z, f, dt_s, p), s),
                        rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("kind", KINDS)
def test_measurement_jacobian_is_the_finite_difference(kind: str) -> None:
    s = _state(np.random.default_rng(3))
    assert_allclose(predicted(kind, s)[1], _central(lambda z: predicted(kind, z)[0], s),
                    rtol=1e-7, atol=1e-8)


def test_dvl_sees_the_current_in_the_body_frame() -> None:
    """Heading east (psi = pi/2) in a 0.2 m/s northward current, at rest in the water: the
    current is 0.2 m/s to port, v = -0.2 (FRD)."""
    s = np.zeros(STATE_SIZE)
    s[2], s[6] = math.pi / 2, 0.2
    assert_allclose(predicted("dvl", s)[0], [0.0, -0.2], atol=1e-15)


def test_update_is_the_scalar_kalman_update() -> None:
    """A fix of x alone, independent states: posterior mean prior + K (z - x), variance
    sigma^2 rho^2 / (sigma^2 + rho^2), K = sigma^2 / (sigma^2 + rho^2); y's cross terms
    untouched."""
    tuning = NavTuning(start_position_sd_m=2.0)
    s, P = np.zeros(STATE_SIZE), start_covariance(tuning)
    fix = PositionFix(0.0, 1.0, 0.0, 1.0)
    out = update(s, P, measurement(fix, s, tuning), gate_nis=math.inf)
    k_gain = 4.0 / (4.0 + 1.0)
    assert out.accepted
    assert out.s[X] == pytest.approx(k_gain * 1.0, rel=1e-12)
    assert out.P[X, X] == pytest.approx(4.0 * 1.0 / 5.0, rel=1e-12)
    assert out.P[Y, Y] == pytest.approx(4.0 * 1.0 / 5.0, rel=1e-12)
    assert out.nis == pytest.approx(1.0 / 5.0, rel=1e-12)


def test_the_gate_refuses_an_outlier_and_changes_nothing() -> None:
    tuning = NavTuning(start_position_sd_m=1.0)
    s, P = np.zeros(STATE_SIZE), start_covariance(tuning)
    fix = PositionFix(0.0, 20.0, 0.0, 1.0)  # NIS = 400 / 2 = 200
    out = update(s, P, measurement(fix, s, tuning), gate_nis=chi2_quantile(2, 0.999))
    assert not out.accepted and out.nis == pytest.approx(200.0)
    assert out.s is s and out.P is P


@pytest.mark.parametrize("dof", [1, 2])
@pytest.mark.parametrize("probability", [0.5, 0.95, 0.999, 1 - 1e-9])
def test_chi2_quantile_is_scipys(dof: int, probability: float) -> None:
    assert chi2_quantile(dof, probability) == pytest.approx(
        stats.chi2.ppf(probability, dof), rel=1e-9)


def test_pure_functions_leave_their_inputs_alone() -> None:
    p = plant_constants(load_vehicle(VEHICLES[0]))
    tuning = NavTuning()
    s, P, f = _state(np.random.default_rng(4)), start_covariance(tuning), np.array([1.0, 0.1])
    s0, P0, f0 = s.copy(), P.copy(), f.copy()
    s1, P1 = predict(s, P, f, 0.1, p, process_noise(tuning, 0.1))
    update(s1, P1, measurement(PositionFix(0.0, 1.0, 2.0, 0.5), s1, tuning), gate_nis=math.inf)
    assert_allclose(s, s0, rtol=0, atol=0)
    assert_allclose(P, P0, rtol=0, atol=0)
    assert_allclose(f, f0, rtol=0, atol=0)


def test_wrap_pi() -> None:
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_pi(-math.pi) == math.pi


def test_tuning_refuses_what_is_no_noise() -> None:
    with pytest.raises(ValueError, match="q_surge_m2_s3"):
        NavTuning(q_surge_m2_s3=-1.0)
    with pytest.raises(ValueError, match="sigma_dvl_m_s"):
        NavTuning(sigma_dvl_m_s=0.0)
    with pytest.raises(ValueError, match="gate_probability"):
        NavTuning(gate_probability=1.0)


def test_position_sd_is_the_largest_eigenvalues_root() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        L = rng.standard_normal((STATE_SIZE, STATE_SIZE))
        P = L @ L.T
        assert position_sd_m(P) == pytest.approx(
            math.sqrt(np.linalg.eigvalsh(P[:2, :2])[-1]), rel=1e-12)
