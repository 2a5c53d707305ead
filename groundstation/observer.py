"""`groundstation record`: a flight another ground station flies (MAVProxy, QGroundControl)
recorded by the one flight loop (`groundstation.flight`) exactly as a flight of its own: the
same run, rows, recorder, signal table and blueprint, from the vehicle's arming to its
disarming (`run_bounds.FlightBounds`, the steps the onboard log holds), or until a signal or
`--max-seconds`.

`Watching` is the loop's pilot for it (`groundstation.pilot`), and sends nothing that changes
the vehicle. What goes out are reads, as a passive ground station's: COMMAND_LONG
MAV_CMD_REQUEST_MESSAGE (GPS_GLOBAL_ORIGIN) and MAV_CMD_SET_MESSAGE_INTERVAL (the per-step
record, on this link only: the autopilot keeps an interval per link, docs/protocol.md),
PARAM_REQUEST_READ (CTRL_TYPE, WP_SPEED) and, once the vehicle flies in AUTO, the mission's
download (MISSION_REQUEST_LIST, MISSION_REQUEST_INT, MISSION_ACK) for its path on the map. No
HEARTBEAT: the vehicle's ground-station-loss failsafe must hear the ground station that flies
it, and a second system 255 beating beside MAVProxy's would keep it quiet when MAVProxy is gone.
Each wait is said on stderr: the HEARTBEAT, the SITL, the arming.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from groundstation.client import GroundStationError, VehicleConnection
from groundstation.flight import (
    FleetMember,
    Flight,
    fly_and_summarise,
    log_desired_path,
    prepare_flights,
)
from groundstation.mission_run import MissionRun
from groundstation.run_bounds import FlightBounds, StepBounds
from groundstation.session import OwnFile
from wire.codec import MavlinkMessage, mavlink
from wire.console_log import process_logger
from wire.errors import WireError
from wire.modes import LAW_NAMES, MODE_AUTO, MODE_NAMES
from wire.planner import MissionPlan, plan_mission

LOG = process_logger("groundstation")

STALL_TIMEOUT_S = 30.0  # armed, no new control step this long: the flight cannot go on
TRAJECTORY_LABEL = "observed"  # the summary's trajectory: this station did not choose it


def say(text: str) -> None:
    LOG.info(f"groundstation: {text}")


def _armed(hb: MavlinkMessage | None) -> bool:
    return hb is not None and bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def _state_of(hb: MavlinkMessage) -> str:
    mode = MODE_NAMES.get(hb.custom_mode, f"mode {hb.custom_mode}")
    return f"{'armed' if _armed(hb) else 'disarmed'} in {mode}"


class Watching:
    """Another ground station flies the vehicle; this one records (the module's docstring).
    `max_seconds`: of wall time from now, whatever is being waited for."""

    steps_from_take_off = False

    def __init__(self, max_seconds: float | None = None) -> None:
        self.max_seconds = max_seconds
        self.deadline_s = None if max_seconds is None else time.monotonic() + max_seconds
        self.started = False  # the flight's first step is known
        self.mission_read = False
        self.stopped_by_clock = False
        self.line_open = False  # a progress line is on stderr, to be ended before a new one

    def _left_s(self) -> float:
        if self.deadline_s is None:
            return math.inf
        return max(0.0, self.deadline_s - time.monotonic())

    def bounds(self) -> StepBounds:
        return FlightBounds()

    def wait_vehicle(self, conn: VehicleConnection) -> None:
        conn.send_heartbeats = False  # before anything is polled (the module's docstring)
        if conn.vehicle_ready():
            return
        if conn.target is None:
            which = "" if conn.system_id is None else f" of system id {conn.system_id}"
            say(f"observing: waiting for the vehicle's HEARTBEAT{which} (nothing that changes "
                "the vehicle is sent)")
            self._wait(conn, "the vehicle's HEARTBEAT", ready=False)
            assert conn.target is not None and conn.last_heartbeat is not None
            say(f"heard vehicle {conn.target[0]}: {_state_of(conn.last_heartbeat)}")
        if not conn.vehicle_ready():
            say("waiting for the vehicle's SITL (its HEARTBEAT says it is not ready)")
            self._wait(conn, "the vehicle's SITL", ready=True)

    def _wait(self, conn: VehicleConnection, what: str, ready: bool) -> None:
        """Until the vehicle is heard (ready), however long, or until --max-seconds."""
        try:
            conn.wait_vehicle(self._left_s(), ready=ready)
        except GroundStationError:
            if self.deadline_s is None:
                raise
            raise GroundStationError(f"--max-seconds {self.max_seconds:g} passed waiting for "
                                     f"{what}") from None

    def prepare(self, member: FleetMember, run: MissionRun, wp_speed_m_s: float
                ) -> MissionPlan | None:
        return None  # the mission flown is the one in force when the vehicle goes AUTO

    def take_off(self, flight: Flight) -> None:
        if flight.run.bounds.start_step is None:
            say("waiting for the vehicle to arm (another ground station flies it)")

    def serve(self, flight: Flight) -> bool:
        run, bounds = flight.run, flight.run.bounds
        if not self.started and bounds.start_step is not None:
            self.started = True
            run.critical.watching = True  # from the arming on, its trouble is this flight's
            assert isinstance(bounds, FlightBounds)
            to = f"recording to {flight.info['rrd']}"
            self._say(f"armed at step {bounds.start_step}: {to}" if bounds.resting_step is not
                      None else f"armed before it was heard: {to} from step {bounds.start_step}")
        hb = flight.conn.last_heartbeat
        if self.started and not self.mission_read and hb is not None and (
                hb.custom_mode == MODE_AUTO and _armed(hb)):
            self.mission_read = True
            self._draw_mission(flight)
        if self.deadline_s is None or time.monotonic() < self.deadline_s:
            return False
        if not self.started:
            raise GroundStationError(f"--max-seconds {self.max_seconds:g} passed and the "
                                     "vehicle never armed: no flight recorded")
        self.stopped_by_clock = True
        return True

    def _draw_mission(self, flight: Flight) -> None:
        """The mission in force, read from the vehicle and planned as it plans it, drawn as
        the desired path (a mission that cannot be read is said, and the flight recorded)."""
        conn, origin = flight.conn, flight.run.facts.origin
        assert origin is not None and flight.recorder is not None
        try:
            items = list(conn.download())
            plan = plan_mission(items, origin, conn.read_param("WP_SPEED")) if items else None
        except (WireError, ValueError) as exc:
            self._say(f"the mission in force could not be read ({exc}): no desired path drawn")
            return
        if plan is None:
            self._say("AUTO with no mission stored: no desired path drawn")
            return
        flight.plan = plan
        log_desired_path(flight.recorder, plan, float(flight.info["dt_s"]))
        self._say(f"the mission in force: {len(items)} items, {plan.duration_s:.1f} s, drawn")

    def land(self, flight: Flight) -> None:
        bounds = flight.run.bounds
        if self.stopped_by_clock:
            self._say(f"--max-seconds {self.max_seconds:g} reached: the flight recorded so far")
        else:
            assert bounds.end_step is not None
            self._say(f"disarmed at step {bounds.end_step - 1}: the flight is recorded")

    def abandon(self, conn: VehicleConnection) -> None:
        pass  # the vehicle is left as the ground station that flies it has it

    def _say(self, text: str) -> None:
        """A line of its own, after the progress line if one is open."""
        if self.line_open:
            print(file=sys.stderr)
            self.line_open = False
        say(text)


def record_flight(conn: VehicleConnection, out_path: Path, *, vehicle: str = "unknown",
                  max_seconds: float | None = None, live_url: str | None = None,
                  progress: bool = True) -> dict[str, object]:
    """Join the vehicle on `conn`, record its next flight (or the rest of the one under way)
    to `out_path` as `groundstation run` records its own, and return the summary."""
    pilot = Watching(max_seconds)
    pilot.wait_vehicle(conn)
    labels = {"vehicle": vehicle, "trajectory": TRAJECTORY_LABEL,
              "controller": LAW_NAMES[round(conn.read_param("CTRL_TYPE"))]}
    member = FleetMember(conn, [], labels, pilot=pilot)
    flights = prepare_flights([member], out_path, in_trees=False)

    def open_file(flights: Sequence[Flight]) -> OwnFile:
        return OwnFile(out_path, f"observed: {vehicle} {labels['controller']}", live_url)

    def tell(flights: Sequence[Flight]) -> bool:
        (flight,) = flights
        if not progress or not flight.run.recorded.t_s:
            return False
        print(f"\r  flight time {flight.mission_time_s:7.1f} s", end="", file=sys.stderr,
              flush=True)
        pilot.line_open = True
        return True

    (summary,) = fly_and_summarise(flights, open_file, stall_timeout_s=STALL_TIMEOUT_S,
                                   progress=tell)
    return summary
