"""The QV diagnostics of one measurement (seed eqs. 44-47), on plain floats, from the controller's
model, for either law: the kinetic energy per quasi-velocity, the velocity deformation, and the
seed's NED reading of the K split beside them (docs/theory.md).

K_i = N_i zeta_i^2 / 2 (eq. 44), which sum to nu_r^T M nu_r / 2; Delta zeta_i = zeta_i - nu_ri
(eq. 47), of which only Delta zeta_2 = -Y23 r is not zero. The seed's own numbers read K1, K2 as
N_i/2 times the squares of the NED components of the water-relative velocity, R(psi) (u_r, v_r).
Written for numba as well as Python (the batch path compiles this very function).
"""

from __future__ import annotations

from typing import NamedTuple

from wire.trig import cos_sin


class DiagConsts(NamedTuple):
    """The controller model's QV transformation: Y23 and N."""

    Y23: float
    N1: float
    N2: float
    N3: float


class DiagFloats(NamedTuple):
    zeta: tuple[float, float, float]
    K_J: tuple[float, float, float]  # [K1, K2, K3], eq. (44)
    K_total_J: float
    delta_zeta2_m_s: float
    K_ned_J: tuple[float, float, float]  # [K1, K2, K3] as the seed's numbers read them


def diagnostics(psi_rad: float, u: float, v: float, r: float, k: DiagConsts) -> DiagFloats:
    z2 = v - k.Y23 * r  # zeta = Y^-1 nu_r
    K1 = 0.5 * k.N1 * u * u
    K2 = 0.5 * k.N2 * z2 * z2
    K3 = 0.5 * k.N3 * r * r
    c, s = cos_sin(psi_rad)
    north = c * u - s * v
    east = s * u + c * v
    return DiagFloats((u, z2, r), (K1, K2, K3), K1 + K2 + K3, z2 - v,
                      (0.5 * k.N1 * north * north, 0.5 * k.N2 * east * east, K3))
