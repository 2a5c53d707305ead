"""The per-step record QVTLM (DEBUG_FLOAT_ARRAY 350, `wire.records.TELEMETRY`) of one control
step: what the node measured, commanded and computed, in the layout the ground station decodes.
Built after the step's command has gone (`AutopilotNode.take_records`), so it never delays the
lockstep."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from autopilot.controller import Diagnostics
from autopilot.tracking import ControlOutput
from wire.codec import MavlinkMessage
from wire.messages import Observation
from wire.planner import Reference
from wire.records import TELEMETRY


def telemetry_message(
    obs: Observation, *, psi_unwrapped_rad: float, hand_m: np.ndarray, f: np.ndarray,
    s_f: float, diag: Diagnostics, control: tuple[Reference, ControlOutput] | None,
    status: Mapping[str, float],
) -> MavlinkMessage:
    """The per-step record QVTLM of one control step: the measurement, the command `f` [N, N m],
    the QV diagnostics, the reference and errors of the tracking controller when one ran
    (`control`; else the desired hand point is the hand point and the errors are 0), and the
    `status` fields (mission_time_s, mission_seq, mission_state, controller, mode, armed)."""
    values = {
        "step": obs.step,
        "x_m": obs.eta[0], "y_m": obs.eta[1], "psi_rad": psi_unwrapped_rad,
        "u_r_m_s": obs.nu_r[0], "v_r_m_s": obs.nu_r[1], "r_rad_s": obs.nu_r[2],
        "hand_x_m": hand_m[0], "hand_y_m": hand_m[1],
        "hand_d_x_m": hand_m[0], "hand_d_y_m": hand_m[1],
        "tau_u_N": f[0], "tau_r_Nm": f[1], "tau_u_sf": s_f * f[0], "tau_r_sf": s_f * f[1],
        "K1_J": diag.K_J[0], "K2_J": diag.K_J[1], "K3_J": diag.K_J[2],
        "K_J": diag.K_total_J, "delta_zeta2_m_s": diag.delta_zeta2_m_s,
        "K1_ned_J": diag.K_ned_J[0], "K2_ned_J": diag.K_ned_J[1],
        "zeta1_m_s": diag.zeta[0], "zeta2_m_s": diag.zeta[1], "zeta3_rad_s": diag.zeta[2],
        **status,
    }
    if control is not None:
        ref, result = control
        values |= {
            "hand_d_x_m": ref.p[0], "hand_d_y_m": ref.p[1],
            "dxi1_m": result.errors[0], "dxi2_m": result.errors[1],
            "dxi3_m_s": result.errors[2], "dxi4_m_s": result.errors[3],
            "current_est_x_m_s": result.current_estimate[0],
            "current_est_y_m_s": result.current_estimate[1],
            "saturated": float(result.saturated),
        }
    return TELEMETRY.message(obs.time_usec, values)
