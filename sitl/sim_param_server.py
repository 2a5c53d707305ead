"""The SITL's SIM_* parameters served over MAVLink (component 191), sans-IO, and what each
change does: the thrusters' parameters are rebuilt from the table (`sitl.thrusters`); a sensor
parameter (with --sensors only) gives the sensor suite a new profile (`sitl.sensors`,
`wire.sensor_sim_params`), or is refused, naming it, when the profile cannot take the value.

The SITL handles a message between two steps, never within one, so a change is in force from
the next step it computes: `handle(msg, k)` is given the lockstep's step k (the state of step k
is out, the command for it not yet taken) and says `SIM_X = V from step K` as a STATUSTEXT: K = k
for a thruster (step k's force is not yet computed), the sensors' next step to measure for a
sensor (k, or k + 1 once step k's samples went out: they are not measured again), for
the autopilot (which relays it to its ground stations, whose recordings keep it as an event)
and for the truth listeners. The same sets at the same steps give the same run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from sitl.thrusters import ThrusterBank, thruster_params
from wire.codec import MavlinkMessage, mavlink
from wire.params import ParamServer, ParamStore
from wire.sim_params import change_text, sim_param_specs
from wire.statustext import statustext_message
from wire.vehicle import Vehicle

if TYPE_CHECKING:  # a SITL without sensors imports nothing of them
    from sitl.sensors import SensorSuite

PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})


@dataclass
class Answer:
    """What one parameter message came to: replies for the autopilot, the change's text (also
    for the truth listeners), a line for stderr."""

    replies: list[MavlinkMessage] = field(default_factory=list)
    events: list[MavlinkMessage] = field(default_factory=list)
    said: list[str] = field(default_factory=list)


class SimParams:
    """The SIM_* table's values and the thrusters and sensors they describe."""

    def __init__(self, vehicle: Vehicle, dt_s: float, *, system_id: int,
                 component_id: int, sensors: SensorSuite | None = None) -> None:
        self.vehicle = vehicle
        self.dt_s = dt_s
        self.sensors = sensors
        self.store = ParamStore(sim_param_specs(
            vehicle, None if sensors is None else sensors.profile))
        self.thrusters = ThrusterBank(thruster_params(self.store.values(), vehicle), dt_s)
        self.server = ParamServer(self.store, self._on_change, system_id=system_id,
                                  component_id=component_id)
        self._step = 0
        self._changed: list[tuple[str, float, int]] = []  # name, value, the step in force

    def handle(self, msg: MavlinkMessage, step: int) -> Answer:
        """One parameter message, at lockstep step `step`."""
        self._step, self._changed = step, []
        answer = Answer(replies=self.server.handle(msg, 0.0))
        for name, value, in_force in self._changed:
            text = change_text(name, value, in_force)
            answer.events += statustext_message(mavlink.MAV_SEVERITY_NOTICE, text)
            answer.said.append(text)
        return answer

    def _on_change(self, name: str, value: float) -> None:
        if self.sensors is not None:
            from wire.sensor_sim_params import KNOB_OF, profile_after_set
            if name in KNOB_OF:  # raises ParamRejected: the server restores the value
                # the sensors measure step k when it is first sent: the step the change is
                # measured from is the suite's next, k or k + 1
                first = self.sensors.next_step
                self.sensors.set_profile(profile_after_set(
                    self.sensors.profile, name, value, first * self.dt_s))
                self._changed.append((name, value, first))
                return
        self.thrusters.params = thruster_params(self.store.values(), self.vehicle)
        self._changed.append((name, value, self._step))
