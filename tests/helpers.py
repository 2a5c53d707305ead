"""Helpers the test files share: controllers built as the autopilot builds them, and the seed's
in-process runs."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from analysis.trajectories import PAPER_TRAJECTORIES
from autopilot.controller import TrackingController
from autopilot.laws.settings import Gains
from autopilot.param_table import controller_for, gain_values
from sitl.current import CurrentField
from sitl.plant import Plant, initial_state
from studies.closed_loop import ClosedLoopResult, simulate_closed_loop
from wire.vehicle import Vehicle, load_vehicle_file

SEED_CURRENT = (0.05, -0.08)


def controller(
    law: str, vehicle: str = "ropos", *, model: Vehicle | None = None, gains: Gains | None = None,
    eq42_factor: bool = True, anti_windup: bool = True,
    values: Mapping[str, float] | None = None,
) -> TrackingController:
    """The controller the autopilot runs for `law` on `vehicle`'s file (through its parameter
    table), with `gains` and parameter `values` in place of the defaults."""
    merged = dict(values or {})
    if gains is not None:
        merged |= gain_values(gains)
    return controller_for(law, load_vehicle_file(vehicle), model=model, eq42_factor=eq42_factor,
                          anti_windup=anti_windup, values=merged)


def in_process(
    vehicle: str, trajectory: str, law: str | TrackingController, *, integrator: str = "bs3",
    start: tuple[float, float, float] | None = None, dt_s: float = 0.03,
    current: CurrentField | None = None, plant_vehicle: Vehicle | None = None,
    x0: np.ndarray | None = None, duration_s: float | None = None,
) -> ClosedLoopResult:
    """A seed scenario in one process: the seed's conditions unless told otherwise (a law given
    by name gets the vehicle file's own model and the table's defaults, the seed's gains)."""
    v = load_vehicle_file(vehicle).model
    tr = PAPER_TRAJECTORIES[trajectory]
    ctrl = controller(law, vehicle) if isinstance(law, str) else law
    plant = Plant.from_vehicle(v if plant_vehicle is None else plant_vehicle, integrator)
    return simulate_closed_loop(
        plant, ctrl, tr.reference, initial_state(v, start) if x0 is None else x0,
        tr.duration_s if duration_s is None else duration_s, dt_s,
        CurrentField(SEED_CURRENT) if current is None else current,
    )
