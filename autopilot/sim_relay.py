"""The SITL's SIM_* parameters in the autopilot's own parameter protocol, relayed.

A ground station talks to the autopilot only (system N, component 1); the SITL is component 191
of the same system on the autopilot's SITL link, which no ground station reaches. So the
autopilot lists the SIM_* table (`wire.sim_params`, the SITL's own declaration) after its own
parameters, as ArduPilot's SITL builds list their SIM_* parameters, and relays:
- a ground station's PARAM_SET of a SIM_* name, once its spec accepts the value, goes on to the
  SITL as a PARAM_SET to component 191; the ground station gets no PARAM_VALUE yet;
- the SITL's PARAM_VALUE (its confirmation, or its unchanged value after a refusal) updates the
  mirror and goes to every ground station as the autopilot's PARAM_VALUE (its index and count);
- the SITL's STATUSTEXT (the change and the step it is in force from, or why it refused) goes to
  every ground station as it came.
Before the SITL's table has been heard (asked for with PARAM_REQUEST_LIST when the SITL's step
is learnt) a SIM_* set is refused at once, with a STATUSTEXT saying why.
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
        self.heard = False  # a PARAM_VALUE of the SITL's table has come

    def forward(self, name: str, value: float) -> str | None:
        if not self.heard:
            return "the SITL's SIM_* parameters not heard yet"
        self._to_sitl(mavlink.MAVLink_param_set_message(
            self.system_id, SITL_COMPONENT_ID,
            encode_char_field(name, PARAM_ID_LEN, field="PARAM_SET.param_id"), value,
            mavlink.MAV_PARAM_TYPE_REAL32))
        return None

    def request_list(self) -> MavlinkMessage:
        """PARAM_REQUEST_LIST to the SITL: its values fill the mirror."""
        return mavlink.MAVLink_param_request_list_message(self.system_id, SITL_COMPONENT_ID)

    def from_sitl(self, msg: MavlinkMessage, server: ParamServer) -> list[MavlinkMessage]:
        """The SITL's PARAM_VALUE or STATUSTEXT: what every ground station is to get."""
        if msg.get_type() == "STATUSTEXT":
            return [msg]
        if msg.get_type() != "PARAM_VALUE":
            return []
        self.heard = True
        return server.confirmed(decode_char_field(msg.param_id), float(msg.param_value))
