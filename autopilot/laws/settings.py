"""A tracking law's settings: the outer-loop gains per NED axis and the controller configuration
(hand point, actuator limits, the eq. 42 factor, anti-windup). Defaults and checks of every
tunable value live in the parameter table (`autopilot.param_table`); a gain is checked here,
where it is defined."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gains:
    """Outer-loop gains per NED axis (x north, y east)."""

    kv_x: float
    kp_x: float
    ki_x: float
    kv_y: float
    kp_y: float
    ki_y: float

    @staticmethod
    def uniform(kv: float, kp: float, ki: float) -> Gains:
        return Gains(kv, kp, ki, kv, kp, ki)

    def __post_init__(self) -> None:
        for name in ("kv_x", "kp_x", "ki_x", "kv_y", "kp_y", "ki_y"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"gain {name} must be a positive number, got {value}")

    @property
    def kv(self) -> np.ndarray:
        return np.array([self.kv_x, self.kv_y])

    @property
    def kp(self) -> np.ndarray:
        return np.array([self.kp_x, self.kp_y])

    @property
    def ki(self) -> np.ndarray:
        return np.array([self.ki_x, self.ki_y])


@dataclass(frozen=True)
class ControllerConfig:
    gains: Gains
    hand_point_l_m: float
    limits: np.ndarray  # [max |T_u| N, max |T_r| N m] the controller assumes
    s_f: float  # seed eq. (43) scaling: reported tau_scaled = s_f * physical force
    # QV only: eq. (42) as printed multiplies k_vy by (l + Y23); False drops that factor.
    eq42_factor: bool
    anti_windup: bool  # conditional integration while saturated (not in the seed)
