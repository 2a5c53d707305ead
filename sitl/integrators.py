"""Fixed-step integrators for the plant's x' = f(t, x, u, p), separate from the dynamics.

Each `step(f, t, x, dt, u, p)` returns the state after one step of x' = f(t, x, u, p) and leaves
x untouched; the inputs u are held constant over the step by the caller (zero-order hold), as in
the seed paper's Simulink set-up, and p are the constants. States are tuples of the plant's six
floats: the steps are plain floats, which a system this small runs fastest on, and numba
compiles them as they are (the batch path inlines them into its loop over scenarios, which is
why the arguments are named, not `*args`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

State = tuple[float, float, float, float, float, float]
FloatDerivative = Callable[..., State]
Stepper = Callable[..., State]


def _ahead(x: State, h: float, k: State) -> State:
    """x + h k."""
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
            x[4] + h * k[4], x[5] + h * k[5])


def bs3_step(f: FloatDerivative, t: float, x: State, dt: float, u: Any, p: Any) -> State:
    """Bogacki-Shampine third-order step (MATLAB/Simulink ODE3): weights 2/9, 1/3, 4/9."""
    k1 = f(t, x, u, p)
    h = 0.5 * dt
    k2 = f(t + h, _ahead(x, h, k1), u, p)
    h = 0.75 * dt
    k3 = f(t + h, _ahead(x, h, k2), u, p)
    w1, w2, w3 = 2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0
    return (x[0] + dt * (w1 * k1[0] + w2 * k2[0] + w3 * k3[0]),
            x[1] + dt * (w1 * k1[1] + w2 * k2[1] + w3 * k3[1]),
            x[2] + dt * (w1 * k1[2] + w2 * k2[2] + w3 * k3[2]),
            x[3] + dt * (w1 * k1[3] + w2 * k2[3] + w3 * k3[3]),
            x[4] + dt * (w1 * k1[4] + w2 * k2[4] + w3 * k3[4]),
            x[5] + dt * (w1 * k1[5] + w2 * k2[5] + w3 * k3[5]))


def rk4_step(f: FloatDerivative, t: float, x: State, dt: float, u: Any, p: Any) -> State:
    """Classic fourth-order Runge-Kutta step."""
    h = 0.5 * dt
    k1 = f(t, x, u, p)
    k2 = f(t + h, _ahead(x, h, k1), u, p)
    k3 = f(t + h, _ahead(x, h, k2), u, p)
    k4 = f(t + dt, _ahead(x, dt, k3), u, p)
    w = dt / 6.0
    return (x[0] + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x[1] + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            x[2] + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            x[3] + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            x[4] + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
            x[5] + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]))


STEPPERS: dict[str, Stepper] = {"bs3": bs3_step, "rk4": rk4_step}


def get_stepper(name: str) -> Stepper:
    try:
        return STEPPERS[name]
    except KeyError:
        known = ", ".join(sorted(STEPPERS))
        raise ValueError(f"unknown integrator {name!r}: choose one of {known}") from None
