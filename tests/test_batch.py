"""The batch path equals the one-at-a-time path, scenario by scenario (studies/batch.py).

The reference is `studies.closed_loop.simulate_closed_loop` with `sitl.plant.Plant`,
`autopilot.param_table.controller_for` and `sitl.current.CurrentField`, summarised by
`analysis.summary.summarize`: the same law, plant and current functions run as Python, against
their numba-compiled selves and the batch path's own loop, metrics and bookkeeping (noise order,
reference tables, settle times). Tolerance 1e-9, relative to each signal's scale. That the
functions are the right mathematics is shown elsewhere (test_controllers, test_dynamics).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from analysis.trajectories import sine_reference
from autopilot.laws import LAWS
from autopilot.laws.settings import Gains
from autopilot.mavlink.params import ParamRangeError
from sitl.current import GaussMarkovParams
from studies.batch import METRIC_COLUMNS, simulate_batch
from studies.scenarios import Scenario, reference_run, reference_summary, scaled_reference
from wire.vehicle import bundled_vehicle_names, load_vehicle

TOL = 1e-9
VEHICLES = ("ropos", "xx-auv", "remus100", "lauv", "cybership2")


def random_scenarios(n: int, seed: int) -> list[Scenario]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        vehicle = VEHICLES[rng.integers(len(VEHICLES))]
        v = load_vehicle(vehicle)
        law = ("qv", "cl")[i % 2]
        if rng.random() < 0.3:
            gains = LAWS[law].paper_gains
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


SCENARIOS = random_scenarios(200, seed=8)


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
    assert {sc.vehicle for sc in SCENARIOS} == set(bundled_vehicle_names()) == set(VEHICLES)
    assert sum(sc.gauss_markov is not None for sc in SCENARIOS) >= 50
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
    """In another order, without logs, in one thread and in three: each scenario gets the same
    numbers."""
    for workers in (1, 3):
        again = simulate_batch(SCENARIOS[:40][::-1], workers=workers)
        for k in METRIC_COLUMNS:
            np.testing.assert_array_equal(again.metrics[k][::-1], batch.metrics[k][:40],
                                          err_msg=k)
        np.testing.assert_array_equal(again.x_final[::-1], batch.x_final[:40])


def test_an_unknown_law_is_named():
    with pytest.raises(ValueError, match="unknown law 'pid'"):
        simulate_batch([Scenario("ropos", law="pid")])
    with pytest.raises(ValueError, match="workers must be at least 1"):
        simulate_batch([Scenario("ropos")], workers=0)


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


def test_every_registered_law_compiles_and_is_its_python_self():
    """Each law's step, compiled by numba from its own source, gives the interpreted step's
    floats on random states, references and integral states, for every bundled vehicle."""
    from studies.compiled import compiled
    from studies.scenarios import build_controller

    rng = np.random.default_rng(5)
    for name, law in LAWS.items():
        step = compiled(law.step)
        for vehicle in VEHICLES:
            consts = build_controller(Scenario(vehicle, law=name)).consts
            for _ in range(20):
                x = tuple(float(a) for a in rng.normal(size=6) * [20, 20, 3, 1, 0.3, 0.2])
                ref = tuple(float(a) for a in rng.normal(size=6) * [20, 20, 1, 1, 0.1, 0.1])
                E = (float(rng.normal() * 5), float(rng.normal() * 5))
                want = law.step(*x, ref, E, consts, 0.03)
                got = step(*x, ref, E, consts, 0.03)
                np.testing.assert_allclose(*(np.concatenate(
                    [np.ravel(np.array(v, dtype=float)) for v in r]) for r in (got, want)),
                    rtol=1e-14, atol=1e-14, err_msg=f"{name} on {vehicle}")
                assert bool(got.saturated) == want.saturated


def test_the_compiler_refuses_what_is_not_ours():
    from studies.compiled import compiled

    with pytest.raises(TypeError, match="not a plain function of this project"):
        compiled(math.cos)


def test_the_batch_loop_runs_as_python_without_an_index_error(tmp_path):
    """NUMBA_DISABLE_JIT=1: the same loop interpreted, where numpy checks every index (numba does
    not), on two short Gauss-Markov scenarios; it gives the compiled loop's numbers."""
    import json
    import subprocess
    import sys

    code = (
        "import json; from sitl.current import GaussMarkovParams as G;"
        "from studies.batch import simulate_batch; from studies.scenarios import Scenario as S;"
        "r = simulate_batch([S('xx-auv', 'qv', 'linear', gauss_markov=G(0.02, 9.0), seed=3),"
        " S('ropos', 'cl', 'linear', gauss_markov=G(0.03, 20.0), seed=4)], workers=1);"
        "print(json.dumps(r.x_final.tolist()))")
    env = {**__import__("os").environ, "NUMBA_DISABLE_JIT": "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parent.parent)
    interpreted = np.array(json.loads(out.stdout))
    compiled_run = simulate_batch([
        Scenario("xx-auv", "qv", "linear", gauss_markov=GaussMarkovParams(0.02, 9.0), seed=3),
        Scenario("ropos", "cl", "linear", gauss_markov=GaussMarkovParams(0.03, 20.0), seed=4)])
    close(compiled_run.x_final, interpreted, "final states, compiled against interpreted")
