"""One plant step: hold the force and the current over dt, integrate.

This is the whole simulator core that the SITL process and the in-process loop share. The force
is applied as given: it was clipped once, where it is commanded (the SITL's lockstep clips
HIL_ACTUATOR_CONTROLS to [-1, 1] of full scale; the controllers clip to their limits, which the
parameter table keeps within the vehicle file's). State layout and frames are those of
`sitl.dynamics`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sitl.dynamics import PlantConsts, derivative, plant_constants
from sitl.integrators import Stepper, get_stepper
from wire.vehicle import Vehicle


@dataclass(frozen=True)
class Plant:
    consts: PlantConsts
    integrator: str = "bs3"

    def __post_init__(self) -> None:
        get_stepper(self.integrator)  # a name it does not know is refused here

    @staticmethod
    def from_vehicle(vehicle: Vehicle, integrator: str = "bs3") -> Plant:
        return Plant(plant_constants(vehicle), integrator)

    @cached_property
    def stepper(self) -> Stepper:
        """Looked up once: `step_floats` runs every control step."""
        return get_stepper(self.integrator)

    def step(
        self, t_s: float, x: np.ndarray, f: np.ndarray, current_ned_m_s: np.ndarray,
        dt_s: float,
    ) -> np.ndarray:
        """The state after one step of dt_s (a new array)."""
        return np.array(self.step_floats(t_s, tuple(map(float, x)), float(f[0]), float(f[1]),
                                         float(current_ned_m_s[0]),
                                         float(current_ned_m_s[1]), dt_s))

    def step_floats(
        self, t_s: float, x: tuple[float, ...], f_u: float, f_r: float, vx: float, vy: float,
        dt_s: float,
    ) -> tuple[float, ...]:
        """`step` on plain floats, for loops that run many steps."""
        return self.stepper(derivative, t_s, x, dt_s, (f_u, f_r, vx, vy), self.consts)


def initial_state(vehicle: Vehicle, start: tuple[float, float, float] | None = None) -> np.ndarray:
    """[x, y, psi] from the vehicle file (or the given start), at rest relative to the water."""
    eta0 = vehicle.start_eta if start is None else np.array(start, dtype=float)
    return np.concatenate((eta0, np.zeros(3)))
