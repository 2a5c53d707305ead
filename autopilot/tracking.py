"""The array view of one control step (what the node's records and the tests read): the integral
state, the step's output, the hand point, a reference as the laws' floats.

The laws, the outer loop they share and their settings are in `autopilot.laws` (plain floats).
Frames: NED, hand point h = [x + l cos psi, y + l sin psi] with l measured from the body origin O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from autopilot.laws.loop import RefFloats, StepFloats
from wire.planner import Reference


@dataclass(frozen=True)
class IntegralState:
    """E = integral of the hand-point position error, per NED axis, in m s."""

    E: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass(frozen=True)
class ControlOutput:
    """One step's result. f is what is sent to the actuators (already clipped to the limits)."""

    f: np.ndarray  # [T_u N, T_r N m], saturated
    f_unsat: np.ndarray
    saturated: bool
    xi: np.ndarray  # [xi1, xi2, xi3, xi4]: hand point position and water-relative velocity
    errors: np.ndarray  # [dxi1, dxi2, dxi3, dxi4]; velocity errors over ground via V_hat
    current_estimate: np.ndarray  # V_hat [x, y] m/s
    mu: np.ndarray


def hand_point(eta: np.ndarray, l_m: float) -> np.ndarray:
    return np.array([eta[0] + l_m * np.cos(eta[2]), eta[1] + l_m * np.sin(eta[2])])


def ref_floats(ref: Reference) -> RefFloats:
    return (float(ref.p[0]), float(ref.p[1]), float(ref.v[0]), float(ref.v[1]),
            float(ref.a[0]), float(ref.a[1]))




def output_of(result: StepFloats) -> tuple[ControlOutput, IntegralState]:
    """A law's float result as arrays."""
    return ControlOutput(
        f=np.array(result.f), f_unsat=np.array(result.f_unsat), saturated=result.saturated,
        xi=np.array(result.xi), errors=np.array(result.errors),
        current_estimate=np.array(result.current_estimate), mu=np.array(result.mu),
    ), IntegralState(np.array(result.E_next))
