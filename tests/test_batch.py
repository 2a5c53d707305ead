"""The batch path equals the one-at-a-time path, scenario by scenario (studies/batch.py).

The reference is `studies.closed_loop.simulate_closed_loop` with `sitl.plant.Plant`,
`autopilot.param_table.controller_for` and `sitl.current.CurrentField`, summarised by
`analysis.summary.summarize`: an independent implementation (numpy objects, step by step)
of the same mathematics. Tolerance 1e-9, relative to each signal's scale.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.trajectories import sine_reference
from autopilot.mavlink.params import ParamRangeError
from autopilot.tracking import PAPER_GAINS, Gains
from sitl.current import GaussMarkovParams
from studies.batch import (
    METRIC_COLUMNS,
    Scenario,
    reference_run,
    reference_summary,
    scaled_reference,
    simulate_batch,
)
from wire.vehicle import load_vehicle

TOL = 1e-9
# Not cybership2: on these missions its 2 N / 1.5 N m actuators saturate at every step and its
# bang-bang motion amplifies rounding (1e-16) to visible differences; that is chaos, not a bug.
VEHICLES = ("ropos", "xx-auv", "ropos", "xx-auv", "remus100", "lauv")


def random_scenarios(n: int, seed: int) -> list[Scenario]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        vehicle = VEHICLES[rng.integers(len(VEHICLES))]
        v = load_vehicle(vehicle)
        law = ("qv", "cl")[i % 2]
        if rng.random() < 0.3:
            gains = PAPER_GAINS[law]
        else:
            gains = Gains(*(float(g) for g in rng.uniform([1, 0.3, 0.05, 1, 0.3, 0.05],
                                                          [10, 3, 0.5, 10, 3, 0.5])))
        speed = math.hypot(0.0, 0.0)
        mag, direction = rng.uniform(0.0, 0.15), rng.uniform(-math.pi, math.pi)
        gm = None
        if rng.random() < 0.4:
            gm = GaussMarkovParams(float(rng.uniform(0.01, 0.05)), float(rng.uniform(5, 60)))
        out.append(Scenario(
            vehicle=vehicle, law=law, trajectory=("linear", "sine")[int(rng.integers(2))],
            speed_scale=float(rng.choice([1.0, 1.0, 1.3, 0.7])), gains=gains,
            hand_point_l_m=None if rng.random() < 0.5 else float(1.0 + rng.uniform(0, 1.0)),
            model="diagonal" if rng.random() < 0.35 else "plant",
            eq42_factor=bool(rng.random() < 0.8), anti_windup=bool(rng.random() < 0.8),
            current_ned_m_s=(speed + mag * math.cos(direction), mag * math.sin(direction)),
            gauss_markov=gm, seed=int(rng.integers(1 << 31)),
            start=(v.start_x_m + float(rng.normal(0, 2)), v.start_y_m + float(rng.normal(0, 2)),
                   float(rng.uniform(-math.pi, math.pi))),
        ))
    return out


SCENARIOS = random_scenarios(24, seed=8)


@pytest.fixture(scope="module")
def batch():
    return simulate_batch(SCENARIOS, log=True)


@pytest.fixture(scope="module")
def references():
    out = []
    for sc in SCENARIOS:
        controller, res = reference_run(sc)
        out.append((res, reference_summary(controller, res)))
    return out


def close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=TOL, atol=TOL * scale, err_msg=what)


def test_the_mix_covers_what_it_claims():
    assert {sc.law for sc in SCENARIOS} == {"qv", "cl"}
    assert {sc.trajectory for sc in SCENARIOS} == {"linear", "sine"}
    assert {sc.model for sc in SCENARIOS} == {"plant", "diagonal"}
    assert {"ropos", "xx-auv"} <= {sc.vehicle for sc in SCENARIOS}
    assert sum(sc.gauss_markov is not None for sc in SCENARIOS) >= 5
    assert {sc.speed_scale for sc in SCENARIOS} > {1.0}
    assert not all(sc.anti_windup for sc in SCENARIOS)


@pytest.mark.parametrize("i", range(len(SCENARIOS)))
def test_each_scenario_equals_the_one_at_a_time_path(i, batch, references):
    res, summary = references[i]
    n = len(res.t_s)
    assert batch.steps[i] == n
    logs = batch.logs
    close(logs.x[i, :n], res.x, "states")
    close(logs.f[i, :n], res.f, "applied forces")
    close(logs.xi[i, :n], res.xi, "hand-point state xi")
    close(logs.errors[i, :n], res.errors, "errors")
    close(logs.ref_p[i, :n], res.ref_p, "reference")
    assert np.array_equal(logs.saturated[i, :n], res.saturated)
    close(batch.x_final[i], res.x_final, "final state")
    m = {k: batch.metrics[k][i] for k in METRIC_COLUMNS}
    for key in ("settle_time_s", "settle_time_0.2m_s"):
        expected = summary[key]
        assert (math.isnan(m[key]) if expected is None else m[key] == pytest.approx(expected,
                                                                                    abs=1e-12))
    scalar = {"final_error_m": "final_error_m", "max_abs_tau_u_N": "max_abs_tau_u_N",
              "max_abs_tau_r_Nm": "max_abs_tau_r_Nm", "mean_K_total_J": "mean_K_total_J",
              "max_abs_delta_zeta2_m_s": "max_abs_delta_zeta2_m_s",
              "saturation_fraction": "saturation_fraction"}
    for ours, theirs in scalar.items():
        close(np.array(m[ours]), np.array(summary[theirs]), ours)
    close(np.array([m["mean_K1_J"], m["mean_K2_J"], m["mean_K3_J"]]),
          np.array(summary["mean_K_J"]), "mean K")
    close(np.array([m["mean_K1_ned_J"], m["mean_K2_ned_J"], m["mean_K3_J"]]),
          np.array(summary["mean_K_ned_J"]), "mean K, NED reading")
    close(np.array([m["current_estimate_x_m_s"], m["current_estimate_y_m_s"]]),
          np.array(summary["current_estimate_m_s"]), "final current estimate")


def test_a_scenario_does_not_depend_on_its_batch(batch):
    """Chunked differently, without logs, reversed: each scenario gets the same numbers."""
    again = simulate_batch(SCENARIOS[::-1], chunk=5)
    for k in METRIC_COLUMNS:
        np.testing.assert_array_equal(again.metrics[k][::-1], batch.metrics[k], err_msg=k)
    np.testing.assert_array_equal(again.x_final[::-1], batch.x_final)


def test_a_hand_point_the_autopilot_refuses_is_refused():
    """XX AUV: Y23 = -5.2/94.1, so l = 0.01 m lies behind the pivot point (the table's check)."""
    with pytest.raises(ParamRangeError, match="pivot point"):
        simulate_batch([Scenario("xx-auv", hand_point_l_m=0.01)])


def test_scaled_reference_is_the_time_scaled_trajectory():
    """p_d(s t): velocity and acceleration by central differences of the position."""
    s, t, h = 1.7, 40.0, 1e-3
    ref = scaled_reference(sine_reference, s)
    p = [ref(t + k * h).p for k in (-1, 0, 1)]
    np.testing.assert_allclose(ref(t).p, sine_reference(s * t).p)
    np.testing.assert_allclose(ref(t).v, (p[2] - p[0]) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(ref(t).a, (p[2] - 2 * p[1] + p[0]) / h**2, rtol=1e-3,
                               atol=1e-6)
