"""The plant's dynamics: `wire.dynamics` (moved there so that the autopilot's navigation filter
predicts with the very same equations), named here for the plant's modules and the batch path."""

from wire.dynamics import (
    STATE_SIZE,
    Inputs,
    PlantConsts,
    derivative,
    kinetic_energy_J,
    plant_constants,
)

__all__ = ["STATE_SIZE", "Inputs", "PlantConsts", "derivative", "kinetic_energy_J",
           "plant_constants"]
