"""The SITL's SIM_* parameters served over MAVLink (component 191), sans-IO, and what each
change does: the thrusters' parameters are rebuilt from the table (`sitl.thrusters`).

The SITL handles a message between two steps, never within one, so a change is in force from
the next step it computes: `handle(msg, k)` is given the lockstep's step k (the state of step k
is out, the command for it not yet taken) and says `SIM_X = V from step k` as a STATUSTEXT, for
the autopilot (which relays it to its ground stations, whose recordings keep it as an event)
and for the truth listeners. The same sets at the same steps give the same run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sitl.thrusters import ThrusterBank, thruster_params
from wire.codec import MavlinkMessage, mavlink
from wire.params import ParamServer, ParamStore
from wire.sim_params import sim_param_specs
from wire.statustext import statustext_message
from wire.vehicle import Vehicle

PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})


@dataclass
class Answer:
    """What one parameter message came to: replies for the autopilot, the change's text (also
    for the truth listeners), a line for stderr."""

    replies: list[MavlinkMessage] = field(default_factory=list)
    events: list[MavlinkMessage] = field(default_factory=list)
    said: list[str] = field(default_factory=list)


class SimParams:
    """The SIM_* table's values and the thrusters they describe."""

    def __init__(self, vehicle: Vehicle, dt_s: float, *, system_id: int,
                 component_id: int) -> None:
        self.vehicle = vehicle
        self.store = ParamStore(sim_param_specs(vehicle))
        self.thrusters = ThrusterBank(thruster_params(self.store.values(), vehicle), dt_s)
        self.server = ParamServer(self.store, self._on_change, system_id=system_id,
                                  component_id=component_id)
        self._step = 0
        self._changed: list[tuple[str, float]] = []

    def handle(self, msg: MavlinkMessage, step: int) -> Answer:
        """One parameter message, at lockstep step `step`."""
        self._step, self._changed = step, []
        answer = Answer(replies=self.server.handle(msg, 0.0))
        for name, value in self._changed:
            text = f"SITL: {name} = {value:g} from step {step}"
            answer.events += statustext_message(mavlink.MAV_SEVERITY_NOTICE, text)
            answer.said.append(text)
        return answer

    def _on_change(self, name: str, value: float) -> None:
        self.thrusters.params = thruster_params(self.store.values(), self.vehicle)
        self._changed.append((name, value))
