"""3-DOF horizontal-plane vehicle dynamics as a pure function: the state derivative.

A pure function of the vehicle file, so it sits in `wire`: the SITL integrates it as the plant
(`sitl.plant`), the autopilot's navigation filter predicts with it (`autopilot.navigation`).

Model (seed eqs. 1-3): eta' = R(psi) nu_r + [V_x, V_y, 0];  M nu_r' + C(nu_r) nu_r + D nu_r = B f.
State x = [x_m, y_m, psi_rad, u_r, v_r, r]: NED position of the body origin O, yaw (unwrapped:
psi is integrated as it is, never wrapped), and the water-relative body velocities (FRD) at O.
Input f = [T_u, T_r]: surge force in N and yaw moment in N m at O. Current V = [V_x, V_y] in NED,
m/s, irrotational and held constant over an integration step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from wire.trig import cos_sin
from wire.vehicle import Vehicle

STATE_SIZE = 6


class PlantConsts(NamedTuple):
    """What `derivative` needs, computed once from a Vehicle (M^-1 is not re-inverted per call):
    m11, m22, m23 of C(nu_r), then M^-1, D and B entry by entry, in the general form (no entry
    assumed zero)."""

    m11: float
    m22: float
    m23: float
    i11: float
    i12: float
    i13: float
    i21: float
    i22: float
    i23: float
    i31: float
    i32: float
    i33: float
    d11: float
    d12: float
    d13: float
    d21: float
    d22: float
    d23: float
    d31: float
    d32: float
    d33: float
    b11: float
    b12: float
    b21: float
    b22: float
    b31: float
    b32: float


def plant_constants(vehicle: Vehicle) -> PlantConsts:
    M = vehicle.M
    return PlantConsts(float(M[0, 0]), float(M[1, 1]), float(M[1, 2]),
                       *(float(v) for a in (np.linalg.inv(M), vehicle.D, vehicle.B)
                         for v in a.ravel()))


def kinetic_energy_J(M: np.ndarray, nu_r: np.ndarray) -> float:
    """K = nu_r^T M nu_r / 2 (seed eq. 44)."""
    return 0.5 * float(nu_r @ M @ nu_r)


Inputs = tuple[float, float, float, float]
"""u = (T_u N, T_r N m, V_x m/s, V_y m/s): the force and the current, held over a step."""


def derivative(
    t: float, x: tuple[float, float, float, float, float, float], inputs: Inputs,
    p: PlantConsts,
) -> tuple[float, float, float, float, float, float]:
    """x' = F(t, x, f; V) for state x, inputs (f_u, f_r, V_x, V_y). Pure, plain floats
    (numba compiles it as it is, for the batch path)."""
    f_u, f_r, vx, vy = inputs
    psi, u, v, r = x[2], x[3], x[4], x[5]
    c, s = cos_sin(psi)
    c13 = -p.m22 * v - p.m23 * r  # C(nu_r) of seed eq. (3): skew-symmetric
    c23 = p.m11 * u
    rhs1 = (p.b11 * f_u + p.b12 * f_r) - c13 * r - (p.d11 * u + p.d12 * v + p.d13 * r)
    rhs2 = (p.b21 * f_u + p.b22 * f_r) - c23 * r - (p.d21 * u + p.d22 * v + p.d23 * r)
    rhs3 = (p.b31 * f_u + p.b32 * f_r) - (-c13 * u - c23 * v) - (p.d31 * u + p.d32 * v
                                                                    + p.d33 * r)
    return (c * u - s * v + vx, s * u + c * v + vy, r,
            p.i11 * rhs1 + p.i12 * rhs2 + p.i13 * rhs3,
            p.i21 * rhs1 + p.i22 * rhs2 + p.i23 * rhs3,
            p.i31 * rhs1 + p.i32 * rhs2 + p.i33 * rhs3)
