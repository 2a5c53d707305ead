"""The QV and CL tracking controllers against mathematics: equal closed loops, error dynamics set by
the roots of s^3 + k_v s^2 + k_p s + k_I, the current estimate, the pivot point."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.controller import diagonal_model
from autopilot.laws.cl import NoPivotPointError, pivot_model, pivot_point_x_m
from autopilot.laws.qv import qv_model
from autopilot.laws.settings import Gains
from autopilot.mavlink.params import ParamRangeError
from tests.helpers import SEED_CURRENT, controller, in_process
from wire.vehicle import load_vehicle, load_vehicle_file

CONTROL = {name: load_vehicle_file(name).control for name in ("ropos", "xx-auv")}


def run(vehicle_name: str, law: str, trajectory: str, *, model=None, gains=None,
        eq42_factor: bool = True, **kwargs):
    return in_process(vehicle_name, trajectory,
                      controller(law, vehicle_name, model=model, gains=gains,
                                 eq42_factor=eq42_factor), **kwargs)


@pytest.mark.parametrize("vehicle", ["ropos", "xx-auv", "cybership2"])
@pytest.mark.parametrize("trajectory", ["linear", "sine"])
def test_qv_equals_cl_without_the_eq42_factor(vehicle: str, trajectory: str) -> None:
    gains = Gains.uniform(4.0, 1.0, 0.25)
    qv = run(vehicle, "qv", trajectory, gains=gains, eq42_factor=False)
    cl = run(vehicle, "cl", trajectory, gains=gains)
    assert qv.saturated.any()  # the comparison covers the saturated start too
    np.testing.assert_allclose(qv.x, cl.x, rtol=0, atol=1e-9 * max(1.0, np.abs(qv.x).max()))
    # forces come from differences of larger terms: rounding shows at ~1e-8 of the peak force.
    # CyberShip II on the line is saturated throughout, and there the loop amplifies a rounding
    # difference about tenfold every 400 steps (measured: 1e-14 N at step 400, 3e-6 N at step
    # 4000), so the two laws' forces are compared over the first 3000 steps (90 s), where that
    # growth is still below 1e-8 of the peak, and the states over the whole run
    horizon = 3000
    np.testing.assert_allclose(qv.f[:horizon], cl.f[:horizon], rtol=0,
                               atol=1e-7 * np.abs(qv.f).max())


def test_eq42_factor_is_the_only_difference() -> None:
    gains = Gains.uniform(4.0, 1.0, 0.25)
    qv42 = run("ropos", "qv", "linear", gains=gains, eq42_factor=True)
    v = load_vehicle("ropos")
    factor = CONTROL["ropos"].hand_point_l_m + qv_model(v.M).Y23
    cl_scaled = run("ropos", "cl", "linear", gains=dataclasses.replace(gains, kv_y=4.0 * factor))
    np.testing.assert_allclose(qv42.x, cl_scaled.x, atol=1e-7)
    plain = run("ropos", "cl", "linear", gains=gains)
    assert np.abs(qv42.x - plain.x).max() > 1e-2


def prony_slowest_pole(t: np.ndarray, e: np.ndarray, h_steps: int) -> complex:
    """Fit e[k+2] = a e[k+1] + b e[k] (sampled every h_steps) and return the root with largest
    real part as a continuous-time pole: an estimate independent of the controller's code."""
    s = e[::h_steps]
    A = np.column_stack((s[1:-1], s[:-2]))
    a, b = np.linalg.lstsq(A, s[2:], rcond=None)[0]
    z = np.roots([1.0, -a, -b])
    h = t[h_steps] - t[0]
    poles = np.log(z.astype(complex)) / h
    return poles[np.argmax(poles.real)]


@pytest.mark.parametrize("vehicle", ["ropos", "xx-auv"])
@pytest.mark.parametrize(("law", "eq42"), [("qv", True), ("qv", False), ("cl", False)])
def test_error_decays_at_the_slowest_root(vehicle: str, law: str, eq42: bool) -> None:
    v = load_vehicle(vehicle)
    big = v.limits * 1e6  # the unsaturated regime, by construction
    plant = dataclasses.replace(v, max_surge_force_N=big[0], max_yaw_moment_Nm=big[1])
    gains = Gains.uniform(4.0, 1.0, 0.25) if law == "qv" else Gains.uniform(50.0, 5.0, 0.5)
    # start 0.5 m off the linear trajectory's start, heading along it
    l_m = CONTROL[vehicle].hand_point_l_m
    x0 = np.array([-l_m * np.cos(np.pi / 4) + 0.3, -l_m * np.sin(np.pi / 4) - 0.4, np.pi / 4,
                   0.0, 0.0, 0.0])
    duration = 150.0 if law == "qv" else 300.0
    # the controller's own model has the lifted limits, so its LIM_* allow them
    res = run(vehicle, law, "linear", gains=gains, eq42_factor=eq42, model=plant,
              plant_vehicle=plant, x0=x0, duration_s=duration)
    assert not res.saturated.any()
    lever = l_m + qv_model(v.M).Y23
    kv_y = gains.kv_y * (lever if (law == "qv" and eq42) else 1.0)
    for axis, kv in ((0, gains.kv_x), (1, kv_y)):
        roots = np.roots([1.0, kv, gains.kp_x, gains.ki_x])
        slowest = roots[np.argmax(roots.real)]
        # after the fast root has died, before rounding noise: e^{sigma t} from 10 to 6 in ~20 %
        t = res.t_s
        window = (t > 10.0) & (t < (90.0 if law == "qv" else 200.0))
        measured = prony_slowest_pole(t[window], res.errors[window, axis], 33)
        assert measured.real == pytest.approx(slowest.real, rel=0.01)
        assert abs(measured.imag) == pytest.approx(abs(slowest.imag), rel=0.01)
    # the integral state converges to k_v V / k_I: the estimate is the true current
    np.testing.assert_allclose(res.current_estimate[-1], SEED_CURRENT, atol=1e-4)


@pytest.mark.parametrize("trajectory", ["linear", "sine"])
def test_current_estimate_converges_in_the_paper_runs(trajectory: str) -> None:
    for law in ("qv", "cl"):
        res = run("ropos", law, trajectory)
        np.testing.assert_allclose(res.current_estimate[-1], SEED_CURRENT, atol=2e-3)


def test_pivot_point_is_where_the_yaw_moment_gives_no_sway() -> None:
    v = load_vehicle("ropos")
    x_p = pivot_point_x_m(v.M, v.B)
    assert x_p == pytest.approx(v.m23 / v.m22, rel=1e-12)  # = -Y23
    pm = pivot_model(v.M, v.D, v.B)
    assert pm.M_p[1, 2] == pytest.approx(0.0, abs=1e-9)  # inertia diagonal at the pivot point
    np.testing.assert_allclose(np.diag(pm.M_p), qv_model(v.M).N, rtol=1e-12)
    with pytest.raises(NoPivotPointError):
        pivot_point_x_m(v.M, np.array([[1.0, 0.0], [0.5, 0.0], [0.0, 1.0]]))


def qv_by_matrices(M: np.ndarray, psi: float, nu: np.ndarray):
    """The seed's Sec. 3 by matrix algebra, independent of the code: Y with Y23 = -m23/m22,
    N = Y^T M Y (diagonal), zeta = Y^-1 nu, K_i = N_i zeta_i^2 / 2 (eq. 44), and the seed's NED
    reading with R(psi) (u, v)."""
    Y = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -M[1, 2] / M[1, 1]], [0.0, 0.0, 1.0]])
    N_full = Y.T @ M @ Y
    N = np.diag(N_full)
    zeta = np.linalg.solve(Y, nu)
    R = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
    ned = R @ nu[:2]
    return N_full, N, zeta, 0.5 * N * zeta**2, 0.5 * N[:2] * ned**2


def test_the_qv_transformation_is_the_matrix_algebra() -> None:
    v = load_vehicle("xx-auv")
    m = qv_model(v.M)
    N_full, N, _, _, _ = qv_by_matrices(v.M, 0.0, np.zeros(3))
    np.testing.assert_allclose(N_full - np.diag(N), 0.0, atol=1e-12)  # M = Y^-T N Y^-1
    np.testing.assert_allclose(m.N, N, rtol=1e-14)
    assert m.Y23 == -v.m23 / v.m22


def test_model_mismatch_controller_still_tracks_and_differs() -> None:
    v = load_vehicle("ropos")
    exact = run("ropos", "cl", "linear")
    mismatch = run("ropos", "cl", "linear", model=diagonal_model(v))
    assert np.abs(exact.x - mismatch.x).max() > 1e-4  # ignored m23 changes the closed loop
    assert mismatch.hand_error_m[-1] < 0.05


def test_hand_point_behind_pivot_is_refused() -> None:
    # XX AUV: the pivot point is m23/m22 = 5.2/94.1 = 0.0553 m ahead of O; l = 0.05 m is inside
    # CTRL_HAND_L's range [0.001, 100] but behind it
    with pytest.raises(ParamRangeError,
                       match=r"CTRL_HAND_L: override hand point l = 0\.05 m lies at or behind"):
        controller("qv", "xx-auv", values={"CTRL_HAND_L": 0.05})


@pytest.mark.parametrize("name", ["linear", "sine"])
def test_the_trajectory_tables_are_the_references(name: str) -> None:
    """A PaperTrajectory's table (many times at once) is its reference at each time, and the
    closed loop fed from it is the closed loop fed by the function."""
    from analysis.trajectories import PAPER_TRAJECTORIES
    from autopilot.param_table import controller_for
    from sitl.current import CurrentField
    from sitl.plant import Plant, initial_state
    from studies.closed_loop import simulate_closed_loop

    tr = PAPER_TRAJECTORIES[name]
    t = np.linspace(0.0, tr.duration_s, 301)
    want = np.array([[*r.p, *r.v, *r.a] for r in map(tr.reference, t)])
    np.testing.assert_allclose(tr.table(t), want, rtol=1e-15, atol=1e-15)
    file = load_vehicle_file("ropos")
    runs = [simulate_closed_loop(Plant.from_vehicle(file.model), controller_for("qv", file),
                                 tr.reference, initial_state(file.model), 30.0, 0.03,
                                 CurrentField((0.05, -0.08)), reference_table=table)
            for table in (None, tr.table)]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)


def test_the_diagnostics_are_the_matrix_algebra_and_sum_to_the_kinetic_energy() -> None:
    """TrackingController.diagnostics (autopilot.laws.diagnostics, plain floats) against the
    seed's Sec. 3 done with matrices, and against nu^T M nu / 2 from the mass matrix."""
    file = load_vehicle_file("xx-auv")
    ctrl = controller("qv", "xx-auv")
    M = file.model.M
    rng = np.random.default_rng(11)
    for _ in range(100):
        psi, nu = rng.normal() * 3, rng.normal(size=3) * [1.0, 0.3, 0.2]
        d = ctrl.diagnostics(psi, nu)
        _, _, zeta, K, K_ned = qv_by_matrices(M, psi, nu)
        np.testing.assert_allclose(d.zeta, zeta, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(d.K_J, K, rtol=1e-12)
        np.testing.assert_allclose(d.K_ned_J[:2], K_ned, rtol=1e-12, atol=1e-15)
        assert d.K_ned_J[2] == d.K_J[2]
        assert d.delta_zeta2_m_s == pytest.approx(zeta[1] - nu[1], abs=1e-15)
        assert d.delta_zeta2_m_s == pytest.approx(-ctrl.qv.Y23 * nu[2], abs=1e-15)  # eq. (47)
        assert d.K_total_J == pytest.approx(0.5 * nu @ M @ nu, rel=1e-12)
