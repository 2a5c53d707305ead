"""The classic (CL) input-output linearising law of Paliotta et al. 2019 (the seed's Theorem 1,
eqs. 10-15), written at the pivot point as its Assumption 5 requires.

The pivot point is derived from the model's M and B: the point x_p on the centre line where the
actuators produce no sway acceleration. The model is moved there (nu_p = [u, v + x_p r, r],
M_p = H^T M H, D_p = H^T D H with H = [[1,0,0],[0,1,-x_p],[0,0,1]]) and put in Paliotta's form
u' = F_ur + tau_u, v' = X(u) r + Y(u) v, r' = F_r + tau_r, with X(u) = -X1 u + X2 and
Y(u) = -Y1 u - Y2. Frames: NED; body FRD. `step` is plain floats (numba compiles it as it is).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from autopilot.laws.loop import (
    LoopConsts,
    RefFloats,
    StepFloats,
    finish,
    hand_point_input,
    outer_loop,
)
from autopilot.laws.settings import ControllerConfig, Gains
from wire.trig import cos_sin
from wire.vehicle import Vehicle

PAPER_GAINS = Gains.uniform(50.0, 5.0, 0.5)  # the seed's eq. (51), Paliotta et al.'s own


class NoPivotPointError(ValueError):
    """The actuators of this model produce sway acceleration at every point of the centre line."""


def pivot_point_x_m(M: np.ndarray, B: np.ndarray) -> float:
    """x_p such that M_p^-1 B_p f has no sway row, for every input f (Assumption 5)."""
    A = np.linalg.solve(M, B)  # accelerations at O per unit input
    # Sway acceleration at x_p: (row 1) + x_p (row 2). The yaw-moment column fixes x_p ...
    if A[2, 1] == 0.0:
        raise NoPivotPointError("the second input produces no yaw acceleration")
    x_p = -A[1, 1] / A[2, 1]
    # ... and the surge-force column must then produce none either.
    residual = A[1, 0] + x_p * A[2, 0]
    if abs(residual) > 1e-12 * max(1.0, float(np.abs(A).max())):
        raise NoPivotPointError(f"no common pivot point (surge-input sway residual {residual})")
    return float(x_p)


@dataclass(frozen=True)
class PivotModel:
    """The model at the pivot point, with its input gain [tau_u, tau_r] = A [T_u, T_r]."""

    x_p: float
    M_p: np.ndarray
    D_p: np.ndarray
    input_gain: np.ndarray


def pivot_model(M: np.ndarray, D: np.ndarray, B: np.ndarray) -> PivotModel:
    x_p = pivot_point_x_m(M, B)
    H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -x_p], [0.0, 0.0, 1.0]])
    M_p = H.T @ M @ H
    D_p = H.T @ D @ H
    A = np.linalg.solve(M_p, H.T @ B)
    return PivotModel(x_p=x_p, M_p=M_p, D_p=D_p, input_gain=A[[0, 2], :])


class CLConsts(NamedTuple):
    """What `step` needs, computed once from the settings and the model."""

    l_m: float  # the hand point l ahead of O
    x_p: float
    l_p: float  # l - x_p, the same hand point measured from the pivot point
    m11: float  # M_p's
    m22: float
    m23: float
    m33: float
    d11: float  # D_p's
    d32: float
    d33: float
    X1: float  # m11 / m22
    X2: float  # -d23 / m22
    Y1: float  # 0: linear damping only (Assumption 3)
    Y2: float  # d22 / m22
    g11: float  # input_gain^-1: [T_u, T_r] = g @ [tau_u, tau_r]
    g12: float
    g21: float
    g22: float
    loop: LoopConsts


def constants(cfg: ControllerConfig, model: Vehicle) -> CLConsts:
    """The law's constants for `model` (the controller's own, which may differ from the plant)."""
    pm = pivot_model(model.M, model.D, model.B)
    M, D = pm.M_p, pm.D_p
    if np.any(M[0, 1:] != 0.0) or np.any(D[0, 1:] != 0.0) or np.any(D[1:, 0] != 0.0):
        raise ValueError(f"{model.name}: the CL law needs surge decoupled at the pivot point "
                         "(m12 = m13 = d12 = d13 = d21 = d31 = 0)")
    g = np.linalg.inv(pm.input_gain)
    gains = cfg.gains
    loop = LoopConsts(gains.kv_x, gains.kv_y, gains.kp_x, gains.kp_y, gains.ki_x, gains.ki_y,
                      float(cfg.limits[0]), float(cfg.limits[1]), cfg.anti_windup)
    m22 = float(M[1, 1])
    return CLConsts(
        cfg.hand_point_l_m, pm.x_p, cfg.hand_point_l_m - pm.x_p, float(M[0, 0]), m22,
        float(M[1, 2]), float(M[2, 2]), float(D[0, 0]), float(D[2, 1]), float(D[2, 2]),
        float(M[0, 0]) / m22, -float(D[1, 2]) / m22, 0.0, float(D[1, 1]) / m22,
        float(g[0, 0]), float(g[0, 1]), float(g[1, 0]), float(g[1, 1]), loop)


def step(x_m: float, y_m: float, psi: float, u: float, v_O: float, r: float, ref: RefFloats,
         E: tuple[float, float], k: CLConsts, dt_s: float) -> StepFloats:
    """One control step, eqs. (10)-(15): state (x, y, psi, u_r, v_r, r) at O in, force out."""
    c, s = cos_sin(psi)
    v = v_O + k.x_p * r  # sway velocity of the pivot point
    l_p = k.l_p
    lateral = v + l_p * r
    xi = (x_m + k.l_m * c, y_m + k.l_m * s, c * u - s * lateral, s * u + c * lateral)
    F_ur = ((k.m22 * v + k.m23 * r) * r - k.d11 * u) / k.m11
    coriolis = (k.m22 * v + k.m23 * r) * u - k.m11 * u * v  # -c13 u - c23 v
    F_r = (-coriolis - k.d32 * v - k.d33 * r) / k.m33
    mu = outer_loop(xi, ref, E, k.loop)  # eqs. (14)-(15)
    # eq. (11): the drift of the hand point in body axes; eq. (12): G^-1
    a0 = F_ur - v * r - l_p * r * r
    a1 = u * r + (-k.X1 * u + k.X2) * r + (-k.Y1 * u - k.Y2) * v + F_r * l_p
    tau1, tau2 = hand_point_input(c, s, a0, a1, l_p, mu)
    return finish(k.g11 * tau1 + k.g12 * tau2, k.g21 * tau1 + k.g22 * tau2, xi, mu, ref, E,
                  k.loop, dt_s)
