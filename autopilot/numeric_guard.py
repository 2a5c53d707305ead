"""Numerical trouble, detected before it reaches the thrusters: a state that is not finite or is
diverging, and a control law whose output is not finite (a singular law).

A state diverges when a speed exceeds DIVERGENCE_FACTOR times the steady speed the actuator
limits can reach against linear damping (surge T_max / d11, sway the same bound, yaw
N_max / d33): no vehicle within its limits gets there, so a plant or model that does is wrong.
Pure functions; the node decides what to do (zero thrust, disarmed, and a CRITICAL text).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wire.vehicle import Vehicle

DIVERGENCE_FACTOR = 10.0
NOT_FINITE = "state not finite"


def speed_bounds(model: Vehicle, limits: np.ndarray) -> np.ndarray:
    """[u, v, r] bounds, m/s, m/s, rad/s, beyond which the state is diverging."""
    surge = model.top_speed_m_s(float(limits[0]))
    yaw = float(limits[1]) / model.d33 if model.d33 > 0 else math.inf
    return DIVERGENCE_FACTOR * np.array([surge, surge, yaw])


def state_trouble(eta: np.ndarray, nu_r: np.ndarray, bounds: Sequence[float]) -> str | None:
    """Why this state must not be controlled, or None (plain floats: it runs every step)."""
    values = (float(eta[0]), float(eta[1]), float(eta[2]), float(nu_r[0]), float(nu_r[1]),
              float(nu_r[2]))
    if not all(map(math.isfinite, values)):
        return NOT_FINITE
    for i, (speed, bound) in enumerate(zip(values[3:], bounds, strict=True)):
        if abs(speed) > bound:
            name, unit = (("u", "m/s"), ("v", "m/s"), ("r", "rad/s"))[i]
            return (f"state diverging: |{name}| = {abs(speed):.3g} {unit}, over "
                    f"{bound:.3g} {unit}")
    return None


def force_trouble(f: np.ndarray) -> str | None:
    if not (math.isfinite(f[0]) and math.isfinite(f[1])):
        return "control law output not finite (singular)"
    return None
