"""The SITL's SIM_* parameters in the autopilot's own parameter protocol, relayed.

A ground station talks to the autopilot only (system N, component 1); the SITL is component 191
of the same system on the autopilot's SITL link, which no ground station reaches. So the
autopilot lists the SIM_* table (`wire.sim_params`, the SITL's own declaration) after its own
parameters, as ArduPilot's SITL builds list their SIM_* parameters, and relays:
- a ground station's PARAM_SET of a SIM_* name, once its spec accepts the value, goes on to the
  SITL as a PARAM_SET to component 191; the ground station gets no PARAM_VALUE yet;
- the SITL's PARAM_VALUE (its confirmation, or its unchanged value after a refusal) updates the
  mirror and goes to every ground station as the autopilot's PARAM_VALUE (its index and count),
  when it answers a set or changes a value (the table's values the autopilot asks for at the
  SITL's start are not broadcast: an unasked PARAM_VALUE of an unchanged value would tell a
  ground station's parameter download that a list is under way, MAVProxy's among them);
- the SITL's STATUSTEXT (the change and the step it is in force from, or why it refused) goes to
  every ground station as it came.
Before a SITL has been heard (its step learnt, when its table is asked for with
PARAM_REQUEST_LIST) a SIM_* set is refused at once, with a STATUSTEXT saying why.
"""

from __future__ import annotations

from collections.abc import Callable

from wire.codec import MavlinkMessage, decode_char_field, encode_char_field, mavlink
from wire.params import PARAM_ID_LEN, ParamServer, ParamStore
from wire.sim_params import SITL_COMPONENT_ID, sim_param_specs
from wire.vehicle import Vehicle


class SimParamRelay:
    """The mirror of the SITL's SIM_* values and the forwarding of sets (`RelayedParams`)."""

    def __init__(self, vehicle: Vehicle, system_id: int,
                 to_sitl: Callable[[MavlinkMessage], None]) -> None:
        self.store = ParamStore(sim_param_specs(vehicle))
        self.system_id = system_id
        self._to_sitl = to_sitl
        self.sitl_known = False  # a SITL has announced its step: a set can reach it
        self._asked: set[str] = set()  # names forwarded whose answer has not come

    def forward(self, name: str, value: float) -> str | None:
        if not self.sitl_known:
            return "no SITL heard yet"
        self._asked.add(name)
        self._to_sitl(mavlink.MAVLink_param_set_message(
            self.system_id, SITL_COMPONENT_ID,
            encode_char_field(name, PARAM_ID_LEN, field="PARAM_SET.param_id"), value,
            mavlink.MAV_PARAM_TYPE_REAL32))
        return None

    def request_list(self) -> MavlinkMessage:
        """PARAM_REQUEST_LIST to the SITL, which is now known: its values fill the mirror."""
        self.sitl_known = True
        return mavlink.MAVLink_param_request_list_message(self.system_id, SITL_COMPONENT_ID)

    def from_sitl(self, msg: MavlinkMessage, server: ParamServer) -> list[MavlinkMessage]:
        """The SITL's PARAM_VALUE or STATUSTEXT: what every ground station is to get."""
        if msg.get_type() == "STATUSTEXT":
            return [msg]
        name = decode_char_field(msg.param_id) if msg.get_type() == "PARAM_VALUE" else ""
        if name not in self.store:
            return []
        before = self.store[name]
        out = server.confirmed(name, float(msg.param_value))
        asked = name in self._asked
        self._asked.discard(name)
        return out if asked or self.store[name] != before else []
