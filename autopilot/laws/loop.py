"""What both laws share, on plain floats: the outer linear loop, the hand-point input, the one
clip and conditional integration (seed eqs. 12, 14-15, 39-42).

Both laws linearise the hand point's dynamics to xi'' = mu and close the same loop per NED axis:

    mu = -k_v (xi_vel - xi_vel_d) - k_p (xi_pos - xi_pos_d) - k_I E + xi_acc_d,
    E' = xi_pos - xi_pos_d

with xi_vel the hand point's velocity relative to the water, so E converges to k_v V / k_I and
V_hat = k_I E / k_v estimates the current (seed eq. 17, corrected). The controller is sampled:
it reads the measurement, computes the command held over the step, then updates E with the
step's position error (forward Euler). Anti-windup (not in the seed; CTRL_AW) is conditional
integration: while either actuator command is clipped, E is not updated.

Every function here is written for numba as well as for Python: floats, tuples and named tuples
in and out, no objects, no comprehensions (the batch path compiles these very functions).
Frames: NED; xi = [hand point north, east, its water-relative velocity north, east].
"""

from __future__ import annotations

from typing import NamedTuple

RefFloats = tuple[float, float, float, float, float, float]
"""A reference as plain floats: (p_x, p_y, v_x, v_y, a_x, a_y), NED."""


class LoopConsts(NamedTuple):
    """The outer loop's and the clip's settings, computed once."""

    kv_x: float  # the velocity gain each axis applies (eq. 42's factor in, for QV)
    kv_y: float
    kp_x: float
    kp_y: float
    ki_x: float
    ki_y: float
    lim_u: float  # max |T_u| N
    lim_r: float  # max |T_r| N m
    anti_windup: bool


class StepFloats(NamedTuple):
    """One step's result, and the integral state the next step starts from."""

    f: tuple[float, float]  # [T_u N, T_r N m] as sent, clipped to the limits
    f_unsat: tuple[float, float]
    saturated: bool
    xi: tuple[float, float, float, float]
    errors: tuple[float, float, float, float]  # position, and velocity over ground via V_hat
    current_estimate: tuple[float, float]  # V_hat [x, y] m/s
    mu: tuple[float, float]
    E_next: tuple[float, float]


def outer_loop(xi: tuple[float, float, float, float], ref: RefFloats, E: tuple[float, float],
               k: LoopConsts) -> tuple[float, float]:
    """mu of seed eqs. (14)-(15) / (42)."""
    return (-k.kv_x * (xi[2] - ref[2]) - k.kp_x * (xi[0] - ref[0]) - k.ki_x * E[0] + ref[4],
            -k.kv_y * (xi[3] - ref[3]) - k.kp_y * (xi[1] - ref[1]) - k.ki_y * E[1] + ref[5])


def hand_point_input(c: float, s: float, a0: float, a1: float, lever_m: float,
                     mu: tuple[float, float]) -> tuple[float, float]:
    """[tau_1, tau_2] = G^-1 (mu - R(psi) a): the body-frame drift a = (a0, a1) of the hand point
    removed, and G = [[c, -L s], [s, L c]] (eqs. 12, 39) inverted as [[c, s], [-s/L, c/L]]."""
    b1 = mu[0] - (c * a0 - s * a1)
    b2 = mu[1] - (s * a0 + c * a1)
    return c * b1 + s * b2, (c * b2 - s * b1) / lever_m


def clip(value: float, limit: float) -> tuple[float, bool]:
    """The value within +-limit, and whether it was clipped. A NaN passes through and counts
    as clipped, so the numerical failsafe sees it (written with comparisons, not min/max, so
    that compiled and interpreted code treat a NaN alike)."""
    if value > limit:
        return limit, True
    if value < -limit:
        return -limit, True
    return value, value != value


def finish(f_u: float, f_r: float, xi: tuple[float, float, float, float],
           mu: tuple[float, float], ref: RefFloats, E: tuple[float, float], k: LoopConsts,
           dt_s: float) -> StepFloats:
    """The clip, the current estimate, the errors and conditional integration."""
    sat_u, clipped_u = clip(f_u, k.lim_u)
    sat_r, clipped_r = clip(f_r, k.lim_r)
    saturated = clipped_u or clipped_r
    vh_x = k.ki_x * E[0] / k.kv_x
    vh_y = k.ki_y * E[1] / k.kv_y
    ex = xi[0] - ref[0]
    ey = xi[1] - ref[1]
    errors = (ex, ey, xi[2] + vh_x - ref[2], xi[3] + vh_y - ref[3])
    E_next = E if saturated and k.anti_windup else (E[0] + dt_s * ex, E[1] + dt_s * ey)
    return StepFloats((sat_u, sat_r), (f_u, f_r), saturated, xi, errors, (vh_x, vh_y), mu,
                      E_next)
