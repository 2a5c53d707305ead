"""The extended Kalman filter's two steps as pure functions (arrays in, new arrays out) and the
innovation gate.

Predict: s' = transition(s, f), P' = F P F^T + Q (`autopilot.navigation.model`).
Update: S = H P H^T + R, K = P H^T S^-1, s' = s + K nu, P' = P - K S K^T (= P - K H P),
symmetrised; every sensor here has two components, so S is 2 x 2 and inverted by hand. (Joseph's
form would cost four more 9 x 9 products a sample; the NEES check, which would see a covariance
gone wrong, passes without it.)
Gate: the normalised innovation squared nu^T S^-1 nu (Mahalanobis) is chi-square with dim(z)
degrees of freedom if the sample is good; one beyond the quantile of the gate probability is
refused. The quantiles are exact for the 1 and 2 degrees of freedom the sensors have
(P(chi2_1 > q) = erfc(sqrt(q / 2)), P(chi2_2 <= q) = 1 - exp(-q / 2)), no SciPy at run time.

Why an EKF: the model is smooth and only mildly nonlinear over a step (the rotation by psi and
the Coriolis terms), every sensor's h is linear or a rotation, and the Jacobians are a few lines
by hand; a UKF would cost 19 sigma-point propagations a step for no accuracy that matters here.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from autopilot.navigation.measurements import Measurement
from autopilot.navigation.model import transition_and_jacobian
from wire.dynamics import PlantConsts


def predict(
    s: np.ndarray, P: np.ndarray, f: np.ndarray, dt_s: float, p: PlantConsts, Q: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(s, P) one step dt_s later under force f = [T_u, T_r]."""
    s_next, F = transition_and_jacobian(s, f, dt_s, p)
    P_next = F @ P @ F.T + Q
    return s_next, 0.5 * (P_next + P_next.T)


class Updated(NamedTuple):
    s: np.ndarray
    P: np.ndarray
    nis: float  # normalised innovation squared
    accepted: bool


def update(s: np.ndarray, P: np.ndarray, m: Measurement, gate_nis: float) -> Updated:
    """(s, P) after fusing m (two components), or unchanged if its NIS is beyond `gate_nis`."""
    PHt = P @ m.H.T
    S = m.H @ PHt + m.R
    a, b, c, d = float(S[0, 0]), float(S[0, 1]), float(S[1, 0]), float(S[1, 1])
    det = a * d - b * c
    S_inv = np.array([[d / det, -b / det], [-c / det, a / det]])
    nu0, nu1 = float(m.innovation[0]), float(m.innovation[1])
    nis = (nu0 * (S_inv[0, 0] * nu0 + S_inv[0, 1] * nu1)
           + nu1 * (S_inv[1, 0] * nu0 + S_inv[1, 1] * nu1))
    if not nis <= gate_nis:  # a NaN innovation is refused too
        return Updated(s, P, nis, False)
    K = PHt @ S_inv
    P_next = P - K @ PHt.T
    return Updated(s + K @ m.innovation, 0.5 * (P_next + P_next.T), nis, True)


def chi2_quantile(dof: int, probability: float) -> float:
    """q with P(chi2_dof <= q) = probability, for dof 1 or 2."""
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {probability}")
    if dof == 2:
        return -2.0 * math.log1p(-probability)
    if dof == 1:  # on the tail erfc, which keeps its digits where erf rounds to 1
        tail = 1.0 - probability
        lo, hi = 0.0, 1.0
        while math.erfc(math.sqrt(hi / 2.0)) > tail:
            hi *= 2.0
        while hi - lo > 1e-15 * hi:  # bisection to the last bits of a double
            mid = 0.5 * (lo + hi)
            if math.erfc(math.sqrt(mid / 2.0)) > tail:
                lo = mid
            else:
                hi = mid
        return hi
    raise ValueError(f"chi-square quantile here for 1 or 2 degrees of freedom, got {dof}")
