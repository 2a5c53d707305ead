"""The SITL's messages decoded, sans-IO: its announcements (the actuator full scale SIM_FS_U and
SIM_FS_R, the step DT_US, the pace SIM_SPEED, SIM_FAULT for a step it could not integrate), its
answers about its SIM_* parameters (relayed to the ground stations, `autopilot.sim_relay`) and
the ODOMETRY the control step takes, once the step and the full scale are known.

`SitlIntake.feed` turns one message into what the node does with it; the UDP shell only sends
what comes back and prints what is to be said. A SITL of another actuator scale is refused
(`SitlRefused`): its commands would be scaled wrongly. A message that cannot be taken (a step
DT_US <= 0, a pace that is no speed, an ODOMETRY of the wrong form) is refused with a text: the
node contains it (counted in ERR_MSG, said once per cause on stderr and in a STATUSTEXT).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from autopilot.node import AutopilotNode
from autopilot.outbox import Outbox
from wire.codec import MavlinkMessage
from wire.errors import MessageError
from wire.faults import MESSAGE
from wire.messages import (
    Observation,
    decode_odometry,
    full_scale_index,
    full_scale_mismatch,
    is_dt_message,
    is_fault_message,
    is_speed_message,
)


class SitlRefused(Exception):
    """The SITL is not one this autopilot may drive (its actuator scale differs)."""


@dataclass
class Fed:
    """What one SITL message came to: the observation to control (the shell steps the node on
    it, so that the command goes before the per-step record is built), replies to send, and a
    line for stderr."""

    obs: Observation | None = None
    out: Outbox = field(default_factory=Outbox)
    said: str | None = None


class SitlIntake:
    """The SITL's announcements so far, and the node they go to."""

    def __init__(self, node: AutopilotNode) -> None:
        self._node = node
        self.dt_us: int | None = None  # the SITL's step, learnt from its DT_US announcement
        self._full_scale: list[float | None] = [None, None]  # its SIM_FS_U, SIM_FS_R

    @property
    def ready(self) -> bool:
        """The step and the actuator scale are known: states may be controlled."""
        return self.dt_us is not None and None not in self._full_scale

    def feed(self, msg: MavlinkMessage) -> Fed:
        """One message from the SITL; raises SitlRefused for another actuator scale."""
        index = full_scale_index(msg)
        if index is not None:
            self._full_scale[index] = float(msg.value)
            if None not in self._full_scale:
                mismatch = full_scale_mismatch(np.array(self._full_scale), self._node.full_scale)
                if mismatch is not None:
                    raise SitlRefused(mismatch)
            return Fed()
        if msg.get_type() in ("PARAM_VALUE", "STATUSTEXT"):  # the SIM_* parameters' (relayed)
            node = self._node
            return Fed(out=Outbox(broadcast=node.sim_params.from_sitl(msg, node.param_server)))
        if is_fault_message(msg):
            return Fed(out=self._node.on_sitl_fault(int(msg.value)))
        if is_dt_message(msg):
            if msg.value == self.dt_us:
                return Fed()
            if msg.value <= 0:  # a step that is no step: the step known (if any) stands
                return self._refused("DT_US", f"step {msg.value} us refused: it must be > 0")
            self.dt_us = int(msg.value)
            self._node.set_dt_us(self.dt_us)
            # a SITL (new or restarted) is known: its SIM_* values, for the relayed list
            return Fed(out=Outbox(to_sitl=[self._node.sim_params.request_list()]),
                       said=f"SITL step {self.dt_us * 1e-6:g} s")
        if is_speed_message(msg):
            try:
                self._node.sitl.set_speed(float(msg.value))
            except ValueError as exc:
                return self._refused("SIM_SPEED", str(exc))
            return Fed()
        if msg.get_type() != "ODOMETRY" or not self.ready:
            return Fed()  # not before the step and the actuator scale are known
        assert self.dt_us is not None
        try:
            return Fed(obs=decode_odometry(msg, self.dt_us))
        except MessageError as exc:
            return self._refused("ODOMETRY", str(exc))

    def _refused(self, what: str, why: str) -> Fed:
        return Fed(out=self._node.contain(MESSAGE, f"SITL {what}", why))
