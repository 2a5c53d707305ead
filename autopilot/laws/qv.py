"""The quasi-velocity (QV) law of the seed paper: its transformation (Sec. 3) and its tracking
step, eqs. (24)-(43), with the misprints read as in docs/theory.md: F3 uses c13* zeta1, xi3/xi4
use (zeta2 + Y23 zeta3), and the applied force and moment are T_u = N1 tau_u*, T_r = N3 tau_r*
(eq. 43 is the plotted, s_f-scaled signal).

M = Y^-T N Y^-1 with Y = [[1, 0, 0], [0, 1, Y23], [0, 0, 1]], Y23 = -m23/m22 and
N = Y^T M Y = diag(m11, m22, m33 - m23^2/m22) (the seed prints N2 = m11: a misprint).
zeta = Y^-1 nu_r: zeta1 = u_r, zeta2 = v_r - Y23 r (the sway velocity of the pivot point, at
x = m23/m22 = -Y23 on the centre line), zeta3 = r.
Frames: NED; body FRD at the origin O; the hand point is l ahead of O, so l + Y23 ahead of the
pivot point whose sway velocity is zeta2. `step` is plain floats (numba compiles it as it is).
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

PAPER_GAINS = Gains.uniform(4.0, 1.0, 0.25)  # the seed's eq. (50)


@dataclass(frozen=True)
class QVModel:
    """The QV transformation of a vehicle model: Y23 and N (seed eqs. 18-20)."""

    Y23: float
    N: tuple[float, float, float]

    @property
    def coupling_index(self) -> float:
        """||Y^-1||, the spectral norm: 1 for no inertial coupling."""
        Y_inv = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -self.Y23], [0.0, 0.0, 1.0]])
        return float(np.linalg.norm(Y_inv, 2))


def qv_model(M: np.ndarray) -> QVModel:
    M = np.asarray(M, dtype=float)
    if M[0, 1] != 0.0 or M[0, 2] != 0.0 or M[1, 0] != 0.0 or M[2, 0] != 0.0:
        raise ValueError("QV model needs surge decoupled from sway and yaw (m12 = m13 = 0)")
    m11, m22, m23, m33 = (float(M[0, 0]), float(M[1, 1]), float(M[1, 2]), float(M[2, 2]))
    return QVModel(Y23=-m23 / m22, N=(m11, m22, m33 - m23 * m23 / m22))


class QVConsts(NamedTuple):
    """What `step` needs, computed once from the settings and the model."""

    l_m: float  # the hand point l ahead of O
    L: float  # l + Y23, the hand point's lever arm from the pivot point
    Y23: float
    N1: float
    N2: float
    N3: float
    m11: float
    m22: float
    m23: float
    d11: float
    d22: float
    d23: float
    d32: float
    d33: float
    loop: LoopConsts


def effective_kv(cfg: ControllerConfig, model: Vehicle) -> tuple[float, float]:
    """Velocity gain per axis: eq. (42) multiplies k_vy by (l + Y23) unless dropped."""
    factor = cfg.hand_point_l_m + qv_model(model.M).Y23 if cfg.eq42_factor else 1.0
    return cfg.gains.kv_x, cfg.gains.kv_y * factor


def constants(cfg: ControllerConfig, model: Vehicle) -> QVConsts:
    """The law's constants for `model` (the controller's own, which may differ from the plant)."""
    M, D = model.M, model.D
    qv = qv_model(M)
    if np.any(D[0, 1:] != 0.0) or np.any(D[1:, 0] != 0.0):
        raise ValueError(f"{model.name}: the QV law needs surge damping decoupled (d12 = d13 = "
                         "d21 = d31 = 0)")
    kv_x, kv_y = effective_kv(cfg, model)
    g = cfg.gains
    loop = LoopConsts(kv_x, kv_y, g.kp_x, g.kp_y, g.ki_x, g.ki_y, float(cfg.limits[0]),
                      float(cfg.limits[1]), cfg.anti_windup)
    return QVConsts(
        cfg.hand_point_l_m, cfg.hand_point_l_m + qv.Y23, qv.Y23, *qv.N,
        float(M[0, 0]), float(M[1, 1]), float(M[1, 2]), float(D[0, 0]), float(D[1, 1]),
        float(D[1, 2]), float(D[2, 1]), float(D[2, 2]), loop)


def step(x_m: float, y_m: float, psi: float, u: float, v: float, r: float, ref: RefFloats,
         E: tuple[float, float], k: QVConsts, dt_s: float) -> StepFloats:
    """One control step, eqs. (24)-(43): state (x, y, psi, u_r, v_r, r) at O in, force out."""
    c, s = cos_sin(psi)
    z1, z2, z3 = u, v - k.Y23 * r, r  # zeta = Y^-1 nu_r
    L = k.L
    v_r = z2 + k.Y23 * z3
    c13s = -(k.m22 * v_r + k.m23 * z3)
    c23s = k.m11 * z1
    F1 = -(c13s * z3 + k.d11 * z1) / k.N1  # eqs. (27)-(29), F3 with c13* zeta1
    F2 = -(c23s * z3 + k.d22 * v_r + k.d23 * z3) / k.N2
    F3 = (c13s * z1 + (c23s - (k.d32 + k.Y23 * k.d22)) * v_r
          - (k.Y23 * (c23s + k.d23) + k.d33) * z3) / k.N3
    lateral = z2 + L * z3  # v_r + l r, eqs. (34)-(35) corrected
    xi = (x_m + k.l_m * c, y_m + k.l_m * s, c * z1 - s * lateral, s * z1 + c * lateral)
    mu = outer_loop(xi, ref, E, k.loop)  # eq. (42)
    # eqs. (40)-(41): the drift of the hand point in body axes, then G^-1
    tau1, tau2 = hand_point_input(c, s, F1 - z2 * z3 - L * z3 * z3, F2 + z1 * z3 + L * F3, L,
                                  mu)
    return finish(k.N1 * tau1, k.N3 * tau2, xi, mu, ref, E, k.loop, dt_s)
