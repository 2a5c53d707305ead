"""One closed-loop scenario and the one-at-a-time path that flies it (the batch path's oracle).

A `Scenario` is one run of `studies.closed_loop.simulate_closed_loop`: a plant vehicle file, a
law (`autopilot.laws.LAWS`) built through the autopilot's parameter table (`controller_for`), its
gains and hand point l, the controller's model (the plant's, or `diagonal`: m23 dropped, a model
mismatch), a current (mean, optional Gauss-Markov part with its own seeded generator), a start
pose, and one of the seed's trajectories (optionally run faster by `speed_scale`: p_d(s t), same
duration). `reference_run` is that one-at-a-time path; `reference_summary` its summary, as
`analysis.summary.summarize` makes it of a recording.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from analysis.summary import INPUTS, summarize
from analysis.trajectories import PAPER_TRAJECTORIES, ReferenceFn
from autopilot.controller import TrackingController, diagonal_model
from autopilot.laws import law_named
from autopilot.laws.settings import Gains
from autopilot.param_table import controller_for, gain_values
from sitl.current import CurrentField, GaussMarkovParams
from sitl.plant import Plant, initial_state
from studies.closed_loop import ClosedLoopResult, simulate_closed_loop
from wire.planner import Reference
from wire.vehicle import VehicleFile, load_vehicle_file

DT_S = 0.03
MODELS = ("plant", "diagonal")  # the controller's model: the plant's file, or m23 dropped


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run. None means the default the autopilot would take: the paper's gains
    for the law, the vehicle file's l and start pose."""

    vehicle: str = "ropos"  # bundled name or path of the plant's vehicle file
    law: str = "qv"
    trajectory: str = "sine"
    speed_scale: float = 1.0  # the reference runs at s times its speed: p_d(s t)
    gains: Gains | None = None
    hand_point_l_m: float | None = None
    model: str = "plant"  # the controller's model: "plant" or "diagonal"
    eq42_factor: bool = True
    anti_windup: bool = True
    current_ned_m_s: tuple[float, float] = (0.0, 0.0)  # the mean [V_x, V_y]
    gauss_markov: GaussMarkovParams | None = None
    seed: int = 0  # of the current's generator
    start: tuple[float, float, float] | None = None  # [x_m, y_m, psi_rad]

    def __post_init__(self) -> None:
        if self.trajectory not in PAPER_TRAJECTORIES:
            raise ValueError(f"unknown trajectory {self.trajectory!r}: choose one of "
                             f"{', '.join(PAPER_TRAJECTORIES)}")
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}: choose one of {', '.join(MODELS)}")
        if not (math.isfinite(self.speed_scale) and self.speed_scale > 0.0):
            raise ValueError(f"speed_scale must be a positive number, got {self.speed_scale}")

    @property
    def duration_s(self) -> float:
        return PAPER_TRAJECTORIES[self.trajectory].duration_s


@lru_cache(maxsize=64)
def vehicle_file(name_or_path: str) -> VehicleFile:
    return load_vehicle_file(name_or_path)


def build_controller(sc: Scenario) -> TrackingController:
    """The controller the autopilot would run for `sc`, through the parameter table."""
    file = vehicle_file(sc.vehicle)
    model = diagonal_model(file.model) if sc.model == "diagonal" else file.model
    values = gain_values(sc.gains if sc.gains is not None else law_named(sc.law).paper_gains)
    if sc.hand_point_l_m is not None:
        values["CTRL_HAND_L"] = sc.hand_point_l_m
    return controller_for(sc.law, file, model=model, eq42_factor=sc.eq42_factor,
                          anti_windup=sc.anti_windup, values=values)


def scaled_reference(fn: ReferenceFn, speed_scale: float) -> ReferenceFn:
    """p_d(s t) with its derivatives s p_d'(s t), s^2 p_d''(s t); s = 1 is `fn` itself."""
    if speed_scale == 1.0:
        return fn

    def ref(t_s: float) -> Reference:
        r = fn(speed_scale * t_s)
        return Reference(p=r.p, v=speed_scale * r.v, a=speed_scale * speed_scale * r.a)

    return ref


def reference_run(sc: Scenario, dt_s: float = DT_S) -> tuple[TrackingController,
                                                            ClosedLoopResult]:
    """`sc` on the one-at-a-time path: sitl.plant.Plant, controller_for, simulate_closed_loop."""
    file = vehicle_file(sc.vehicle)
    controller = build_controller(sc)
    current = CurrentField(sc.current_ned_m_s, sc.gauss_markov, sc.seed)
    traj = PAPER_TRAJECTORIES[sc.trajectory]
    result = simulate_closed_loop(
        Plant.from_vehicle(file.model), controller, scaled_reference(traj.reference,
                                                                      sc.speed_scale),
        initial_state(file.model, sc.start), traj.duration_s, dt_s, current)
    return controller, result


def reference_summary(controller: TrackingController, res: ClosedLoopResult,
                      dt_s: float = DT_S) -> dict[str, object]:
    """`analysis.summary.summarize` of a one-at-a-time run (what `groundstation run` would
    print for it, less the float32 rounding of the telemetry link), and its saturation fraction."""
    cols = {
        "errors/position/x": res.errors[:, 0], "errors/position/y": res.errors[:, 1],
        "control/tau_u": res.f[:, 0], "control/tau_r": res.f[:, 1],
        "qv/K1": res.K_J[:, 0], "qv/K2": res.K_J[:, 1], "qv/K3": res.K_J[:, 2],
        "qv/K": res.K_total_J,
        "ned_reading/K1": res.K_ned_J[:, 0], "ned_reading/K2": res.K_ned_J[:, 1],
        "qv/delta_zeta2": res.delta_zeta2_m_s,
        "estimate/current/x": res.current_estimate[:, 0],
        "estimate/current/y": res.current_estimate[:, 1],
    }
    assert set(INPUTS) <= set(cols)
    info = {"vehicle": "", "trajectory": "", "controller": controller.law,
            "steps": len(res.t_s), "dt_s": dt_s, "wall_time_s": 0.0, "N": controller.qv.N,
            "Y23": controller.qv.Y23, "Yinv_norm": controller.qv.coupling_index, "rrd": ""}
    summary = summarize(info, res.t_s, cols)
    summary["saturation_fraction"] = float(np.mean(res.saturated))
    return summary
