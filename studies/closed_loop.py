"""In-process coupling of plant and controller, no network: for tests and batch studies.

Lockstep as in the SITL: at step k (t_k = k dt) the controller reads the state, the command is
held over [t_k, t_k+1] together with the current, and the plant integrates one step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from analysis.trajectories import ReferenceFn
from autopilot.controller import TrackingController
from autopilot.laws.diagnostics import diagnostics
from autopilot.tracking import ref_floats
from sitl.current import CurrentField
from sitl.plant import Plant


@dataclass(frozen=True)
class ClosedLoopResult:
    """Per-step logs, row k at t_k (k = 0..steps-1); `x_final` is the state at t_steps."""

    t_s: np.ndarray
    x: np.ndarray  # (steps, 6) plant state
    f: np.ndarray  # (steps, 2) applied [T_u N, T_r N m]
    xi: np.ndarray  # (steps, 4)
    errors: np.ndarray  # (steps, 4) dxi1..4
    ref_p: np.ndarray  # (steps, 2)
    current_estimate: np.ndarray  # (steps, 2)
    current_true: np.ndarray  # (steps, 2)
    K_J: np.ndarray  # (steps, 3), eq. (44)
    K_total_J: np.ndarray  # (steps,)
    K_ned_J: np.ndarray  # (steps, 3), the seed's NED reading
    delta_zeta2_m_s: np.ndarray  # (steps,)
    saturated: np.ndarray  # (steps,) bool
    x_final: np.ndarray

    @property
    def hand_error_m(self) -> np.ndarray:
        return np.hypot(self.errors[:, 0], self.errors[:, 1])


def simulate_closed_loop(
    plant: Plant,
    controller: TrackingController,
    reference: ReferenceFn,
    x0: np.ndarray,
    duration_s: float,
    dt_s: float = 0.03,
    current: CurrentField | None = None,
    reference_table: Callable[[np.ndarray], np.ndarray] | None = None,
) -> ClosedLoopResult:
    """The loop runs on plain floats (`TrackingController.step_floats`, `Plant.step_floats`):
    the very functions the autopilot and the SITL run; the diagnostics
    (`autopilot.laws.diagnostics`) are computed from the logged states afterwards.
    `reference_table`, when given, is `reference` at many times at once (rows p, v, a), e.g.
    a `PaperTrajectory.table`."""
    steps = round(duration_s / dt_s)
    current = CurrentField((0.0, 0.0)) if current is None else current
    t_s = np.arange(steps) * dt_s
    if reference_table is None:
        refs = [ref_floats(reference(float(t))) for t in t_s]
    else:
        refs = [tuple(row) for row in np.asarray(reference_table(t_s), dtype=float).tolist()]
    constant = current.gauss_markov is None  # then one value for every step
    v_now = current.value()
    vx, vy = float(v_now[0]), float(v_now[1])
    x = tuple(float(v) for v in x0)
    E = (0.0, 0.0)
    rows: list[tuple] = []
    step_law, step_plant = controller.step_floats, plant.step_floats
    for k in range(steps):
        if not constant:
            v_now = current.value()
            vx, vy = float(v_now[0]), float(v_now[1])
        out = step_law(x[0], x[1], x[2], x[3], x[4], x[5], refs[k], E, dt_s)
        rows.append((x, out, vx, vy))
        E = out.E_next
        x = step_plant(k * dt_s, x, out.f[0], out.f[1], vx, vy, dt_s)
        if not constant:
            current.advance(dt_s)
    xs = np.array([row[0] for row in rows]).reshape(steps, 6)
    diags = [diagnostics(x[2], x[3], x[4], x[5], controller.diag_consts) for x, *_ in rows]
    return ClosedLoopResult(
        t_s=t_s, x=xs,
        f=np.array([row[1].f for row in rows]).reshape(steps, 2),
        xi=np.array([row[1].xi for row in rows]).reshape(steps, 4),
        errors=np.array([row[1].errors for row in rows]).reshape(steps, 4),
        ref_p=np.array([ref[0:2] for ref in refs]).reshape(steps, 2),
        current_estimate=np.array([row[1].current_estimate for row in rows]).reshape(steps, 2),
        current_true=np.array([(row[2], row[3]) for row in rows]).reshape(steps, 2),
        K_J=np.array([d.K_J for d in diags]).reshape(steps, 3),
        K_total_J=np.array([d.K_total_J for d in diags]),
        K_ned_J=np.array([d.K_ned_J for d in diags]).reshape(steps, 3),
        delta_zeta2_m_s=np.array([d.delta_zeta2_m_s for d in diags]),
        saturated=np.array([row[1].saturated for row in rows], dtype=bool),
        x_final=np.array(x),
    )
