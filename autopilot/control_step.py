"""One control step, sans-IO: the force for one observation, the integral state the next step
starts from, and the builder of its per-step record (built later, once the command has gone:
`AutopilotNode.take_records`).

Armed in MANUAL the force is the sticks' (fractions of full scale, clipped to the LIM_*
limits); armed with a reference (AUTO's mission, a held point) it is the tracking law's; else
zero. A law whose force is not finite commands zero and says why (`on_fault`: the numerical
failsafe). Forces in N and N m, frames NED.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from autopilot.controller import TrackingController
from autopilot.numeric_guard import force_trouble
from autopilot.step_record import telemetry_message
from autopilot.tracking import IntegralState, hand_point, output_of
from wire.codec import MavlinkMessage
from wire.messages import Observation
from wire.planner import Reference


@dataclass(frozen=True)
class StepOutput:
    """What one step comes to: its force [N, N m], the next integral state, its record's
    builder."""

    f: np.ndarray
    next_state: IntegralState
    record: Callable[[], MavlinkMessage]


def control_step(
    obs: Observation, ref: Reference | None, *, controller: TrackingController, armed: bool,
    sticks: np.ndarray | None, full_scale: np.ndarray, state: IntegralState, dt_us: int,
    status: Mapping[str, float], psi_unwrapped_rad: float, on_fault: Callable[[str], None],
) -> StepOutput:
    """The step for `obs` (see the module's docstring); `sticks` are MANUAL's normalised
    inputs (None in any other mode), `status` the record's status fields."""
    ctrl = controller
    f, control, next_state = np.zeros(2), None, state
    if armed and sticks is not None:
        f = np.clip(sticks * full_scale, -ctrl.cfg.limits, ctrl.cfg.limits)
    elif armed and ref is not None:
        # the law on plain floats; its arrays (ControlOutput) only for the per-step record
        result = ctrl.step_result(obs.eta, obs.nu_r, ref, state, dt_us * 1e-6)
        f, control = np.array(result.f), (ref, result)
        next_state = IntegralState(np.array(result.E_next))
        trouble = force_trouble(result.f)
        if trouble is not None:
            on_fault(f"{trouble} at step {obs.step}")
            f, control, next_state = np.zeros(2), None, state

    def record() -> MavlinkMessage:
        ran = None if control is None else (control[0], output_of(control[1])[0])
        return telemetry_message(
            obs, psi_unwrapped_rad=psi_unwrapped_rad,
            hand_m=hand_point(obs.eta, ctrl.cfg.hand_point_l_m), f=f, s_f=ctrl.cfg.s_f,
            diag=ctrl.diagnostics(obs.eta[2], obs.nu_r), control=ran, status=status)

    return StepOutput(f, next_state, record)
