"""The vehicle's status record (PX4's uORB `vehicle_status`): one frozen value, built by keyword,
that whoever shows the vehicle reads (the streamed messages, the mission server's MISSION_CURRENT)
instead of reaching into the node.

The node builds a fresh one when a reader asks (`AutopilotNode.status`); nothing in it changes
after it is built, so a reader sees one consistent moment.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.laws.qv import QVModel
from autopilot.navigation.intake import NavReport
from wire.geo import GeoOrigin
from wire.links import RxCounters
from wire.messages import Observation

NO_COUNTS = RxCounters()


@dataclass(frozen=True, kw_only=True)
class VehicleStatus:
    """The vehicle as its messages show it: mode and arming (the commander's), the SITL's last
    observation and step, the failsafes' verdicts, and whether a mission runs."""

    mode: int  # ArduSub custom_mode (wire.modes)
    armed: bool
    origin: GeoOrigin
    qv: QVModel  # the controller's model
    dt_us: int
    obs: Observation | None = None  # the last SITL observation; None until the SITL has spoken
    sitl_lost: bool = False  # the SITL-loss failsafe has tripped and the SITL not come back
    rx: RxCounters = NO_COUNTS  # what every link received and threw away
    fault: str | None = None  # numerical trouble that disarmed the vehicle, until re-armed
    mission_items: int = 0  # items of the stored mission (0: none; MISSION_CURRENT not streamed)
    mission_seq: int = 0  # its current item
    mission_running: bool = False  # a mission engine runs the stored mission
    mission_complete: bool = False  # ... and has reached its end
    faults: tuple[tuple[str, int], ...] = ()  # (kind, count) of the faults contained so far
    nav: NavReport | None = None  # the navigation filter's estimate, when the SITL sends sensors
