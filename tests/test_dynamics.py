"""Physics of the plant: energy, integrator orders, unwrapped yaw, the current model. The oracle
for the derivative is the seed's eq. (1)-(3) with matrices (`matrix_dynamics`, written here), and
for the steps a Butcher tableau (`tableau_step`) and scipy's DOP853."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sitl.current import CurrentField, GaussMarkovParams
from sitl.dynamics import derivative, kinetic_energy_J, plant_constants
from sitl.integrators import STEPPERS, bs3_step, get_stepper, rk4_step
from sitl.plant import Plant
from wire.vehicle import Vehicle, load_vehicle

NO_CURRENT = np.zeros(2)


def matrix_dynamics(v: Vehicle, x: np.ndarray, f: np.ndarray, current: np.ndarray) -> np.ndarray:
    """eta' = R(psi) nu_r + V, nu_r' = M^-1 (B f - C(nu_r) nu_r - D nu_r), C of seed eq. (3)."""
    psi, nu = x[2], x[3:6]
    R = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
    c13, c23 = -v.M[1, 1] * nu[1] - v.M[1, 2] * nu[2], v.M[0, 0] * nu[0]
    C = np.array([[0.0, 0.0, c13], [0.0, 0.0, c23], [-c13, -c23, 0.0]])
    nu_dot = np.linalg.solve(v.M, v.B @ f - C @ nu - v.D @ nu)
    return np.concatenate((R @ nu[:2] + current, [nu[2]], nu_dot))


def tableau_step(A: list[list[float]], b: list[float], c: list[float], f, t: float,
                 x: np.ndarray, dt: float) -> np.ndarray:
    """An explicit Runge-Kutta step from its Butcher tableau."""
    ks: list[np.ndarray] = []
    for i in range(len(b)):
        ks.append(f(t + c[i] * dt, x + dt * sum(a * k for a, k in zip(A[i], ks, strict=False))))
    return x + dt * sum(w * k for w, k in zip(b, ks, strict=True))


TABLEAUS = {  # Bogacki-Shampine 3(2) as Simulink's ODE3 uses its third-order weights; RK4
    "bs3": ([[], [0.5], [0.0, 0.75]], [2 / 9, 1 / 3, 4 / 9], [0.0, 0.5, 0.75]),
    "rk4": ([[], [0.5], [0.0, 0.5], [0.0, 0.0, 1.0]], [1 / 6, 1 / 3, 1 / 3, 1 / 6],
            [0.0, 0.5, 0.5, 1.0]),
}


def solve_reference(f, x0: np.ndarray, t_end: float) -> np.ndarray:
    """High-accuracy state at t_end (scipy's DOP853)."""
    sol = solve_ivp(f, (0.0, t_end), np.asarray(x0, dtype=float), method="DOP853", rtol=1e-11,
                    atol=1e-12)
    assert sol.success, sol.message
    return sol.y[:, -1]


def integrate(stepper, v: Vehicle, f_in: np.ndarray, current: np.ndarray, x0: np.ndarray,
              dt: float, n_steps: int) -> np.ndarray:
    """The plant's own steps on its own derivative: states at k dt, k = 0..n_steps."""
    p = plant_constants(v)
    out = [tuple(float(a) for a in x0)]
    for k in range(n_steps):
        out.append(stepper(derivative, k * dt, out[-1], dt, (float(f_in[0]), float(f_in[1]),
                                                             float(current[0]),
                                                             float(current[1])), p))
    return np.array(out)


def undamped(name: str) -> Vehicle:
    return dataclasses.replace(load_vehicle(name), d11=0.0, d22=0.0, d23=0.0, d32=0.0, d33=0.0)


@pytest.mark.parametrize("name", ["ropos", "xx-auv"])
def test_energy_is_conserved_without_damping_or_input(name: str) -> None:
    p = undamped(name)
    x0 = np.array([0.0, 0.0, 0.3, 1.0, -0.4, 0.25])

    def drift(dt: float) -> tuple[float, np.ndarray]:
        traj = integrate(rk4_step, p, np.zeros(2), NO_CURRENT, x0, dt, round(300.0 / dt))
        K = np.array([kinetic_energy_J(p.M, x[3:6]) for x in traj])
        return float(np.max(np.abs(K / K[0] - 1.0))), traj

    # C(nu) is skew-symmetric, so dK/dt = -nu^T C nu = 0: K stays K0 but for RK4's own error,
    # of fourth order or better: small, and at least 2^4 times smaller when the step is halved.
    coarse, _ = drift(0.02)
    fine, traj = drift(0.01)
    assert fine < 1e-8
    assert 12.0 < coarse / fine < 40.0
    assert abs(traj[-1, 2] - x0[2]) > 1.0  # the vehicle did turn: the test exercises coupling


@pytest.mark.parametrize("name", ["ropos", "xx-auv"])
def test_energy_only_decreases_with_damping(name: str) -> None:
    p = load_vehicle(name)
    x0 = np.array([0.0, 0.0, 0.0, 1.0, -0.4, 0.25])
    traj = integrate(rk4_step, p, np.zeros(2), np.array([0.3, -0.2]), x0, 0.01, 20_000)
    K = np.array([kinetic_energy_J(p.M, x[3:6]) for x in traj])
    assert np.all(np.diff(K) <= 0.0)
    assert K[-1] < 1e-3 * K[0]


@pytest.mark.parametrize(("stepper", "order"), [(bs3_step, 3), (rk4_step, 4)])
@pytest.mark.parametrize("name", ["ropos", "xx-auv"])
def test_integrator_order_from_step_halving(stepper, order: int, name: str) -> None:
    v = load_vehicle(name)
    f_in, current = np.array([0.4, 0.1]) * v.limits, np.array([0.05, -0.08])
    x0 = np.array([-2.0, 6.0, 0.0, 0.2, 0.1, 0.05])
    t_end = 20.0
    exact = solve_reference(lambda t, x: matrix_dynamics(v, x, f_in, current), x0, t_end)
    errors = []
    for dt in (0.4, 0.2, 0.1):
        n = round(t_end / dt)
        errors.append(np.linalg.norm(integrate(stepper, v, f_in, current, x0, dt, n)[-1]
                                     - exact))
    measured = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert measured == pytest.approx([order, order], abs=0.15)


def test_yaw_is_unwrapped_through_full_turns() -> None:
    v = load_vehicle("xx-auv")
    plant = Plant.from_vehicle(v, "rk4")
    x = np.zeros(6)
    states = [x]
    dt = 0.03
    f_in = np.array([0.0, v.max_yaw_moment_Nm])
    for k in range(4000):  # 120 s of full yaw moment: many full turns
        x = plant.step(k * dt, x, f_in, NO_CURRENT, dt)
        states.append(x)
    psi = np.array(states)[:, 2]
    r = np.array(states)[:, 5]
    assert psi[-1] > 6 * 2 * math.pi
    # continuous: each step moves psi by the mean yaw rate times dt, never by a 2 pi jump
    np.testing.assert_allclose(np.diff(psi), 0.5 * (r[:-1] + r[1:]) * dt, atol=1e-4)
    exact = solve_reference(lambda t, s: matrix_dynamics(v, s, f_in, NO_CURRENT), np.zeros(6),
                            120.0)
    assert psi[-1] == pytest.approx(exact[2], rel=1e-6)



def test_unknown_integrator_is_named() -> None:
    with pytest.raises(ValueError, match="unknown integrator 'euler'"):
        get_stepper("euler")


def test_a_plant_step_does_not_mutate_inputs() -> None:
    plant = Plant.from_vehicle(load_vehicle("ropos"))
    x = np.array([1.0, 2.0, 0.5, 0.3, 0.1, 0.02])
    f = np.array([100.0, 50.0])
    current = np.array([0.05, -0.08])
    copies = (x.copy(), f.copy(), current.copy())
    after = plant.step(0.0, x, f, current, 0.03)
    assert not np.array_equal(after, x)
    for a, b in zip((x, f, current), copies, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("dt", [0.03, 0.3])
def test_gauss_markov_statistics_do_not_depend_on_step(dt: float) -> None:
    sigma, T = 0.02, 5.0
    field = CurrentField((0.05, -0.08), GaussMarkovParams(sigma, T), seed=7)
    n = round(4000.0 * T / dt)  # 4000 correlation times
    w = np.empty((n, 2))
    for k in range(n):
        w[k] = field.value() - field.mean_ned_m_s
        field.advance(dt)
    # Stationary variance sigma^2; with ~4000/2 independent stretches the sample std has a relative
    # standard error of about 1/sqrt(2 * 2000) = 1.6 %: allow 6 %.
    assert np.std(w, axis=0) == pytest.approx([sigma, sigma], rel=0.06)
    lag = round(T / dt)  # autocorrelation at tau = T must be exp(-1)
    rho = np.mean(w[lag:] * w[:-lag], axis=0) / np.var(w, axis=0)
    assert rho == pytest.approx([math.exp(-1.0)] * 2, abs=0.05)


def test_gauss_markov_is_seeded() -> None:
    def run(seed: int) -> np.ndarray:
        field = CurrentField((0.0, 0.0), GaussMarkovParams(0.02, 5.0), seed=seed)
        out = []
        for _ in range(100):
            out.append(field.value())
            field.advance(0.03)
        return np.array(out)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


@pytest.mark.parametrize("name", ["ropos", "xx-auv", "remus100", "lauv", "cybership2"])
def test_the_derivative_and_steps_are_the_matrix_equations_and_tableaus(name: str) -> None:
    """`derivative` (plain floats) against the seed's equations with matrices, and each stepper
    against its Butcher tableau, on random states, forces and currents."""
    vehicle = load_vehicle(name)
    p = plant_constants(vehicle)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = rng.normal(size=6) * [10, 10, 3, 1, 0.5, 0.2]
        f = rng.normal(size=2) * vehicle.limits
        v = rng.normal(size=2) * 0.2
        want = matrix_dynamics(vehicle, x, f, v)
        got = derivative(0.0, tuple(x), (f[0], f[1], v[0], v[1]), p)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        for integrator, step in STEPPERS.items():
            tableau = tableau_step(*TABLEAUS[integrator],
                                   lambda t, xx, f=f, v=v: matrix_dynamics(vehicle, xx, f, v),
                                   0.0, x, 0.03)
            floats = step(derivative, 0.0, tuple(x), 0.03, (f[0], f[1], v[0], v[1]), p)
            np.testing.assert_allclose(floats, tableau, rtol=1e-12, atol=1e-12)
