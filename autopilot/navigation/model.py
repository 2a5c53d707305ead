"""The filter's process model: the vehicle's own dynamics (`wire.dynamics.derivative`, the plant's
equations) driven by the commanded force, with the current and the gyro bias as random walks.

State s (size 9), frames as in `wire.dynamics` (NED, body FRD, psi unwrapped):
    s = [x_m, y_m, psi_rad, u_r_m_s, v_r_m_s, r_rad_s, V_x_m_s, V_y_m_s, b_gyro_rad_s]
Continuous model: the first six rows are `derivative(t, s[:6], (T_u, T_r, V_x, V_y))`; the
current and the bias have zero drift (their process noise makes them random walks).
Discretisation over one step dt: Heun's method (explicit trapezoid, second order), whose exact
Jacobian is F = I + dt/2 (A0 + A1 (I + dt A0)), A0 and A1 the model's Jacobian at the start and
at the Euler predictor (the chain rule through the two stages, checked against finite
differences in tests/test_navigation_model.py). The step is the SITL's (0.03 s by default),
short beside the vehicles' time constants (m11/d11 of several seconds), so second order is
ample for the filter's mean.
"""

from __future__ import annotations

import numpy as np

from wire.dynamics import PlantConsts, derivative

STATE_SIZE = 9
X, Y, PSI, U, V, R, VX, VY, BIAS = range(STATE_SIZE)
STATE_NAMES = ("x_m", "y_m", "psi_rad", "u_r_m_s", "v_r_m_s", "r_rad_s", "V_x_m_s", "V_y_m_s",
               "b_gyro_rad_s")


def state_derivative(s: np.ndarray, f: np.ndarray, p: PlantConsts) -> np.ndarray:
    """s' of the filter's state for force f = [T_u N, T_r N m]: the plant's equations for the
    first six, zero for the current and the bias."""
    d = derivative(0.0, tuple(float(v) for v in s[:6]),
                   (float(f[0]), float(f[1]), float(s[VX]), float(s[VY])), p)
    return np.array((*d, 0.0, 0.0, 0.0))


def state_jacobian(s: np.ndarray, p: PlantConsts) -> np.ndarray:
    """A = d s' / d s (9 x 9), by hand from `wire.dynamics.derivative`'s equations: the force
    enters linearly, so A does not depend on it."""
    psi, u, v, r = s[PSI], s[U], s[V], s[R]
    c, sn = np.cos(psi), np.sin(psi)
    a = np.zeros((STATE_SIZE, STATE_SIZE))
    a[X, PSI], a[X, U], a[X, V], a[X, VX] = -sn * u - c * v, c, -sn, 1.0
    a[Y, PSI], a[Y, U], a[Y, V], a[Y, VY] = c * u - sn * v, sn, c, 1.0
    a[PSI, R] = 1.0
    # d rhs_i / d (u, v, r), rhs = B f - C(nu_r) nu_r - D nu_r with C of seed eq. (3)
    j_rhs = np.array([
        [-p.d11, p.m22 * r - p.d12, p.m22 * v + 2.0 * p.m23 * r - p.d13],
        [-p.m11 * r - p.d21, -p.d22, -p.m11 * u - p.d23],
        [(p.m11 - p.m22) * v - p.m23 * r - p.d31, (p.m11 - p.m22) * u - p.d32,
         -p.m23 * u - p.d33],
    ])
    m_inv = np.array([[p.i11, p.i12, p.i13], [p.i21, p.i22, p.i23], [p.i31, p.i32, p.i33]])
    a[U:R + 1, U:R + 1] = m_inv @ j_rhs
    return a


def transition(s: np.ndarray, f: np.ndarray, dt_s: float, p: PlantConsts) -> np.ndarray:
    """The state one step dt_s later (Heun), as a new array."""
    k0 = state_derivative(s, f, p)
    k1 = state_derivative(s + dt_s * k0, f, p)
    return s + 0.5 * dt_s * (k0 + k1)


def transition_and_jacobian(
    s: np.ndarray, f: np.ndarray, dt_s: float, p: PlantConsts,
) -> tuple[np.ndarray, np.ndarray]:
    """(transition(s), F): the new state and its exact Jacobian, sharing the stages."""
    k0 = state_derivative(s, f, p)
    s1 = s + dt_s * k0
    k1 = state_derivative(s1, f, p)
    a0, a1 = state_jacobian(s, p), state_jacobian(s1, p)
    eye = np.eye(STATE_SIZE)
    return s + 0.5 * dt_s * (k0 + k1), eye + 0.5 * dt_s * (a0 + a1 @ (eye + dt_s * a0))
