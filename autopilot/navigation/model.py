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
from wire.trig import cos_sin

STATE_SIZE = 9
X, Y, PSI, U, V, R, VX, VY, BIAS = range(STATE_SIZE)
STATE_NAMES = ("x_m", "y_m", "psi_rad", "u_r_m_s", "v_r_m_s", "r_rad_s", "V_x_m_s", "V_y_m_s",
               "b_gyro_rad_s")


_EYE = np.eye(STATE_SIZE)
_A_TEMPLATE = np.zeros((STATE_SIZE, STATE_SIZE))
_A_TEMPLATE[X, VX] = _A_TEMPLATE[Y, VY] = _A_TEMPLATE[PSI, R] = 1.0


def state_derivative(s: np.ndarray, f: np.ndarray, p: PlantConsts) -> np.ndarray:
    """s' of the filter's state for force f = [T_u N, T_r N m]: the plant's equations for the
    first six, zero for the current and the bias."""
    d = derivative(0.0, tuple(float(v) for v in s[:6]),
                   (float(f[0]), float(f[1]), float(s[VX]), float(s[VY])), p)
    return np.array((*d, 0.0, 0.0, 0.0))


def _jacobian(x: tuple[float, ...], p: PlantConsts) -> np.ndarray:
    """A at the plant state x = (x, y, psi, u, v, r), on plain floats: the rows of
    d rhs / d (u, v, r), rhs = B f - C(nu_r) nu_r - D nu_r with C of seed eq. (3), times M^-1."""
    psi, u, v, r = x[2], x[3], x[4], x[5]
    c, sn = cos_sin(psi)
    j11, j12, j13 = -p.d11, p.m22 * r - p.d12, p.m22 * v + 2.0 * p.m23 * r - p.d13
    j21, j22, j23 = -p.m11 * r - p.d21, -p.d22, -p.m11 * u - p.d23
    j31 = (p.m11 - p.m22) * v - p.m23 * r - p.d31
    j32, j33 = (p.m11 - p.m22) * u - p.d32, -p.m23 * u - p.d33
    a = _A_TEMPLATE.copy()  # the constant entries; the rest written in below
    a[X, PSI], a[X, U], a[X, V] = -sn * u - c * v, c, -sn
    a[Y, PSI], a[Y, U], a[Y, V] = c * u - sn * v, sn, c
    a[U:R + 1, U:R + 1] = (
        (p.i11 * j11 + p.i12 * j21 + p.i13 * j31, p.i11 * j12 + p.i12 * j22 + p.i13 * j32,
         p.i11 * j13 + p.i12 * j23 + p.i13 * j33),
        (p.i21 * j11 + p.i22 * j21 + p.i23 * j31, p.i21 * j12 + p.i22 * j22 + p.i23 * j32,
         p.i21 * j13 + p.i22 * j23 + p.i23 * j33),
        (p.i31 * j11 + p.i32 * j21 + p.i33 * j31, p.i31 * j12 + p.i32 * j22 + p.i33 * j32,
         p.i31 * j13 + p.i32 * j23 + p.i33 * j33))
    return a


def state_jacobian(s: np.ndarray, p: PlantConsts) -> np.ndarray:
    """A = d s' / d s (9 x 9), by hand from `wire.dynamics.derivative`'s equations: the force
    enters linearly, so A does not depend on it."""
    return _jacobian(tuple(float(v) for v in s[:6]), p)


def _heun(s: np.ndarray, f: np.ndarray, dt_s: float, p: PlantConsts
          ) -> tuple[tuple[float, ...], tuple[float, ...], np.ndarray]:
    """(x at the start, x at the Euler predictor, the new state) of Heun's step."""
    x = tuple(float(v) for v in s[:6])
    inputs = (float(f[0]), float(f[1]), float(s[VX]), float(s[VY]))
    k0 = derivative(0.0, x, inputs, p)
    x1 = tuple(a + dt_s * b for a, b in zip(x, k0, strict=True))
    k1 = derivative(0.0, x1, inputs, p)
    h = 0.5 * dt_s
    return x, x1, np.array([*(a + h * (b + c) for a, b, c in zip(x, k0, k1, strict=True)),
                            inputs[2], inputs[3], float(s[BIAS])])


def transition(s: np.ndarray, f: np.ndarray, dt_s: float, p: PlantConsts) -> np.ndarray:
    """The state one step dt_s later (Heun), as a new array."""
    return _heun(s, f, dt_s, p)[2]


def transition_and_jacobian(
    s: np.ndarray, f: np.ndarray, dt_s: float, p: PlantConsts,
) -> tuple[np.ndarray, np.ndarray]:
    """(transition(s), F): the new state and its exact Jacobian, sharing the stages."""
    x, x1, s_next = _heun(s, f, dt_s, p)
    a0, a1 = _jacobian(x, p), _jacobian(x1, p)
    return s_next, _EYE + (0.5 * dt_s) * (a0 + a1 + dt_s * (a1 @ a0))
