"""Who flies a vehicle the flight loop (`groundstation.flight`) records: the one thing that
differs between a flight this ground station flies and one it only watches.

`Flying` is this ground station at the controls: it uploads the mission, puts the vehicle in
AUTO and arms it, records the mission (arming to completion) and disarms at its end or when the
run ends early. `groundstation.observer.Watching` is another ground station's flight (MAVProxy,
QGroundControl) watched: it sends nothing that changes the vehicle and records the flight from
its arming to its disarming. Everything else (the connection, the facts, the recording, its rows
and their order, the watch for a stall or a lost vehicle) is the loop's, the same for both.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from groundstation.client import GroundStationError
from groundstation.mission_run import planned_steps
from groundstation.run_bounds import MissionBounds, StepBounds
from wire.codec import mavlink
from wire.messages import DT_NAME
from wire.modes import MODE_AUTO
from wire.planner import MissionPlan, plan_mission

if TYPE_CHECKING:
    from groundstation.client import VehicleConnection
    from groundstation.flight import FleetMember, Flight
    from groundstation.mission_run import MissionRun

_DISARM_TIMEOUT_S = 0.5  # per try, on the way out: an unanswered vehicle must not hold us long


class Pilot(Protocol):
    """The loop's hooks, in the order it calls them (the module's docstring)."""

    # whether the control steps run from `take_off` on; False: a disarmed vehicle's step stands
    # still until someone else arms it, and that is no stall
    steps_from_take_off: bool

    def bounds(self) -> StepBounds:
        """Which steps the run records."""
        ...

    def wait_vehicle(self, conn: VehicleConnection) -> None:
        """Until the vehicle is heard (and what the pilot needs of it is known)."""
        ...

    def prepare(self, member: FleetMember, run: MissionRun, wp_speed_m_s: float
                ) -> MissionPlan | None:
        """Before the recording opens: the mission's plan, if one is known already."""
        ...

    def take_off(self, flight: Flight) -> None:
        """The recording is open: the flight begins (or is waited for)."""
        ...

    def serve(self, flight: Flight) -> bool:
        """Each turn of the loop, the flight under way: True when the pilot ends it."""
        ...

    def land(self, flight: Flight) -> None:
        """The flight is over and recorded (before its recording is closed)."""
        ...

    def abandon(self, conn: VehicleConnection) -> None:
        """The run ended early (a signal, an error): the vehicle as it should be left."""
        ...


class Flying:
    """This ground station flies the vehicle (the module's docstring)."""

    steps_from_take_off = True

    def bounds(self) -> StepBounds:
        return MissionBounds()

    def wait_vehicle(self, conn: VehicleConnection) -> None:
        conn.wait_vehicle()

    def prepare(self, member: FleetMember, run: MissionRun, wp_speed_m_s: float
                ) -> MissionPlan | None:
        member.conn.upload(member.items)
        facts, bounds = run.facts, run.bounds
        assert facts.origin is not None and isinstance(bounds, MissionBounds)
        plan = plan_mission(member.items, facts.origin, wp_speed_m_s)
        bounds.mission_steps = planned_steps(plan, round(facts.constants[DT_NAME]))
        return plan

    def take_off(self, flight: Flight) -> None:
        """AUTO, then arm, which starts the mission at a known step (a vehicle left armed is
        disarmed first); from here on the run takes this mission's samples only."""
        conn, run = flight.conn, flight.run
        assert isinstance(run.bounds, MissionBounds)
        hb = conn.last_heartbeat
        if hb is not None and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            conn.arm(False)  # arming in AUTO is what starts the mission at a known step
        conn.set_mode(MODE_AUTO)
        run.bounds.earliest_start = run.newest_step
        run.critical.watching = True
        conn.arm(True)

    def serve(self, flight: Flight) -> bool:
        return False  # the mission's end is the run's (`MissionRun.done`)

    def land(self, flight: Flight) -> None:
        flight.conn.arm(False)

    def abandon(self, conn: VehicleConnection) -> None:
        """Disarm after whatever ended the run; a vehicle that does not answer is left as it is
        (nothing more can be done from here), and the first error is the one reported."""
        try:
            conn.arm(False, timeout_s=_DISARM_TIMEOUT_S)
        except (GroundStationError, OSError):
            pass
