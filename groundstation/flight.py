"""The ground station's one flight loop: a run is a fleet (of one, or of several vehicles).

Each vehicle has its own `VehicleConnection` (only its system id is heard there) and its own
`MissionRun`, so no vehicle's telemetry can reach another's run. For every vehicle: the settings
learnt, the per-step telemetry asked for, the mission uploaded (`prepare_flights`); then the
recording opened, AUTO and arm, and the connections polled in one loop, each vehicle's samples
committed in step order until its mission is complete, each watched for a stall, a vehicle
that cannot fly on or one lost (`FlightWatch`). Whatever ends the run early (a signal, a stall,
a vehicle or its SITL lost, a refused command), every vehicle still flying is disarmed on the
way out when it can still hear, and the recording is closed complete.

The upload, the arming and the disarming are the member's pilot's (`groundstation.pilot`): this
ground station's (`Flying`, the default), or another's, whose flight this one only records
(`groundstation.observer.Watching`: nothing sent that changes the vehicle, arm to disarm).

Where the rows go is the caller's (`RunRecording`): a single vehicle's own file
(`groundstation.session`), or one tree per vehicle of a fleet's file (`groundstation.fleet`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from groundstation.client import GroundStationError, VehicleConnection, poll_connections
from groundstation.interrupts import RunInterrupted, interruptible, uninterrupted
from groundstation.mission_run import MissionRun
from groundstation.pilot import Flying, Pilot
from groundstation.recording import Recorder
from wire.codec import mavlink
from wire.console_log import process_logger
from wire.messages import DT_NAME
from wire.mission_items import MissionItem
from wire.planner import MissionPlan
from wire.recording.signal_table import DESIRED_PATH_PATH, vehicle_tree
from wire.records import MODEL_CONSTANT_NAMES

LOG = process_logger("groundstation")

VEHICLE_LOST_S = 3.0  # nothing from the vehicle (HEARTBEAT is 1 Hz) this long: it is gone
_POLL_S = 0.05  # the longest the loop waits for the vehicles before it looks again
_PROGRESS_EVERY_S = 1.0


class VehicleLostError(GroundStationError):
    """Nothing comes from the vehicle any more: the run cannot go on (nor a disarm be heard)."""


class VehicleCriticalError(GroundStationError):
    """The vehicle says it cannot fly on (HEARTBEAT CRITICAL: its SITL is lost), and why."""


@dataclass(frozen=True)
class FleetMember:
    """One vehicle of a run: its connection, its mission, its labels in the summary, who
    flies it."""

    conn: VehicleConnection
    items: list[MissionItem]
    labels: dict[str, str]
    with_truth: bool = False
    pilot: Pilot = field(default_factory=Flying)


@dataclass
class Flight:
    """One vehicle's flight: what it records, into which tree ("" for a file of its own)."""

    member: FleetMember
    run: MissionRun
    plan: MissionPlan | None
    info: dict[str, object]
    tree: str = ""
    recorder: Recorder | None = None
    watch: FlightWatch | None = None
    wall_time_s: float | None = None
    finished: bool = False

    @property
    def conn(self) -> VehicleConnection:
        return self.member.conn

    @property
    def title(self) -> str:
        return f"{self.tree}: {' '.join(self.member.labels.values())}"

    @property
    def mission_time_s(self) -> float:
        """The newest recorded step's mission time (0 before the first)."""
        t_s = self.run.recorded.t_s
        return t_s[-1] if t_s else 0.0

    @property
    def duration_s(self) -> float:
        return 0.0 if self.plan is None else self.plan.duration_s


class RunRecording(Protocol):
    """Where a run's rows go: one `Recorder` per flight, by its tree; closed at the end (after
    each flight's recorder)."""

    path: Path

    def vehicle(self, tree: str) -> Recorder: ...

    def close(self) -> None: ...


# reports how far the flights are; True when it said something (then again a second later)
Progress = Callable[[Sequence[Flight]], bool]


def prepare_flight(member: FleetMember, out_path: Path) -> Flight:
    """Everything before the arming: the vehicle's settings learnt, the per-step telemetry
    asked for, the mission uploaded (by its pilot); the run that will record it, its plan and
    its run/info."""
    conn, pilot = member.conn, member.pilot
    pilot.wait_vehicle(conn)
    run = MissionRun(member.with_truth, pilot.bounds())
    conn.on_message(run.on_vehicle)
    conn.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
    if member.with_truth:
        conn.on_message(run.on_truth, "truth")
    facts = run.facts
    try:
        if not facts.known:  # they may have come with the answer to the request
            conn.wait_for(lambda m: facts.known, 10.0,
                          "the model constants (NAMED_VALUE_FLOAT QV_*, NAMED_VALUE_INT DT_US) "
                          "and GPS_GLOBAL_ORIGIN")
        assert facts.origin is not None
        wp_speed = conn.read_param("WP_SPEED")
        conn.request_step_telemetry()
        plan = pilot.prepare(member, run, wp_speed)
    except BaseException:
        stop_listening(conn, run)
        raise
    dt_s = facts.constants[DT_NAME] * 1e-6
    n1, n2, n3, y23, yinv = (facts.constants[name] for name in MODEL_CONSTANT_NAMES)
    info: dict[str, object] = {
        **member.labels, "dt_s": dt_s, "N": [n1, n2, n3], "Y23": y23, "Yinv_norm": yinv,
        "rrd": str(out_path), "steps": 0, "telemetry_lost": 0, "wall_time_s": 0.0,
    }
    return Flight(member, run, plan, info)


def prepare_flights(members: Sequence[FleetMember], out_path: Path, *,
                    in_trees: bool) -> list[Flight]:
    """Every member prepared; `in_trees`: each vehicle's tree of one file is its system id's
    (and run/info says which), so two vehicles answering as one are refused."""
    flights: list[Flight] = []
    try:
        for member in members:
            flight = prepare_flight(member, out_path)
            flights.append(flight)
            if in_trees:
                assert member.conn.target is not None
                system_id = member.conn.target[0]
                flight.info["system_id"] = system_id
                flight.tree = vehicle_tree(system_id)
                if [f.tree for f in flights].count(flight.tree) > 1:
                    raise GroundStationError(
                        f"two vehicles answer as system id {system_id}: start each with its "
                        "own --instance")
    except BaseException:
        for flight in flights:
            stop_listening(flight.conn, flight.run)
        raise
    return flights


def fly_and_summarise(flights: list[Flight],
                      open_recording: Callable[[Sequence[Flight]], RunRecording], *,
                      stall_timeout_s: float, progress: Progress | None,
                      landed: Callable[[Sequence[Flight]], None] | None = None,
                      ) -> list[dict[str, object]]:
    """Fly every flight at once (`fly`), signals stopping the run cleanly; `landed` is told
    when all have; the summaries, in the flights' order."""
    with interruptible():
        fly(flights, open_recording, stall_timeout_s=stall_timeout_s, progress=progress)
        if landed is not None:
            landed(flights)
    out: list[dict[str, object]] = []
    for flight in flights:
        report_lost_telemetry(flight.run, Path(str(flight.info["rrd"])))
        out.append(flight.run.summary(flight.info))
    return out


def fly(flights: Sequence[Flight], open_recording: Callable[[Sequence[Flight]], RunRecording],
        *, stall_timeout_s: float, progress: Progress | None) -> None:
    """Arm each in AUTO and record until every mission is complete; disarm and close the
    recording whatever happens."""
    wall_start = time.monotonic()
    recording: RunRecording | None = None
    current: Flight | None = None  # the vehicle being served when something went wrong
    try:
        with uninterrupted():  # the file is made and known, or not made
            recording = open_recording(flights)
            for flight in flights:
                flight.recorder = recording.vehicle(flight.tree)
        for flight in flights:
            assert flight.recorder is not None
            start_recording(flight.recorder, flight.info, flight.plan)
        for flight in flights:
            current = flight
            flight.member.pilot.take_off(flight)
            flight.watch = FlightWatch(flight.run, stall_timeout_s,
                                       flight.member.pilot.steps_from_take_off)
        current = None
        next_progress = 0.0
        while not all(f.finished for f in flights):
            for flight in flights:
                if not flight.finished:
                    current = flight
                    _serve(flight, wall_start)
            current = None
            poll_connections([f.conn for f in flights if not f.finished], _POLL_S)
            if progress is not None and time.monotonic() >= next_progress and progress(flights):
                next_progress = time.monotonic() + _PROGRESS_EVERY_S
    except BaseException as exc:
        _on_the_way_out(exc, flights, current, recording)
        raise
    finally:
        with uninterrupted():  # a second signal must not cut the closing of the file short
            for flight in flights:
                if not flight.finished:
                    stop_listening(flight.conn, flight.run)
                    if flight.recorder is not None:
                        finish_recording(flight, wall_start)
            if recording is not None:
                recording.close()


def _serve(flight: Flight, wall_start: float) -> None:
    """What has come is recorded; a complete mission lands, any other is watched."""
    assert flight.recorder is not None and flight.watch is not None
    flight.run.commit(flight.recorder, float(flight.info["dt_s"]))
    if flight.run.done or flight.member.pilot.serve(flight):
        _land(flight, wall_start)
    else:
        flight.watch.check(flight.conn)


def _on_the_way_out(exc: BaseException, flights: Sequence[Flight], current: Flight | None,
                    recording: RunRecording | None) -> None:
    """Whatever ended the run: every vehicle still flying stops being listened to and is
    disarmed (but a vehicle that is gone would not answer); a ground-station error says which
    vehicle (of a fleet's file) and that the recording is complete up to there."""
    if isinstance(exc, RunInterrupted):
        exc.recording = None if recording is None else recording.path
    flying = [f for f in flights if not f.finished]
    # the sample being handled when a signal came may be lost: take no later one, though the
    # disarm below still reads the link, or the recording would have a hole
    for flight in flying:
        stop_listening(flight.conn, flight.run)
    for flight in flying:
        if not (flight is current and isinstance(exc, VehicleLostError)):
            flight.member.pilot.abandon(flight.conn)
    if isinstance(exc, GroundStationError):
        where = "" if current is None or not current.tree else f"{current.tree}: "
        kept = "" if recording is None else f"; {recording.path} is complete up to there"
        if where or kept:
            raise type(exc)(f"{where}{exc}{kept}") from exc


def _land(flight: Flight, wall_start: float) -> None:
    """The flight is over and recorded: its pilot lands it (this one's disarms), and the
    vehicle's recording is closed."""
    flight.wall_time_s = time.monotonic() - wall_start
    flight.member.pilot.land(flight)
    with uninterrupted():
        stop_listening(flight.conn, flight.run)
        finish_recording(flight, wall_start)
        flight.finished = True


def start_recording(recorder: Recorder, info: dict[str, object],
                    plan: MissionPlan | None) -> None:
    """What a recording holds before its first step: run/info and the desired path."""
    recorder.log_run_info(info)
    if plan is not None:
        log_desired_path(recorder, plan, float(info["dt_s"]))


def log_desired_path(recorder: Recorder, plan: MissionPlan, dt_s: float) -> None:
    """The plan's path of the hand point, a point every ten control steps."""
    if plan.spline is not None:
        duration_s = plan.duration_s
        ts = np.linspace(0.0, duration_s, max(2, int(duration_s / dt_s) // 10))
        recorder.log_static_path(DESIRED_PATH_PATH, plan.spline(ts))


class FlightWatch:
    """What ends a flight early: no new control step for `stall_timeout_s` of wall time (with
    `from_start` False, only once the flight has started: before, another ground station has
    not armed the vehicle yet), the vehicle saying it cannot fly on, its autopilot stopping, or
    nothing heard from it."""

    def __init__(self, run: MissionRun, stall_timeout_s: float, from_start: bool = True) -> None:
        self.run = run
        self.stall_timeout_s = stall_timeout_s
        self.from_start = from_start
        self.last_seen, self.last_progress_s = run.newest_step, time.monotonic()

    def check(self, conn: VehicleConnection) -> None:
        run, stall_timeout_s = self.run, self.stall_timeout_s
        waiting = not self.from_start and run.bounds.start_step is None
        if run.newest_step != self.last_seen or waiting:
            self.last_seen, self.last_progress_s = run.newest_step, time.monotonic()
        elif time.monotonic() - self.last_progress_s > stall_timeout_s:
            raise GroundStationError(
                f"no new control step for {stall_timeout_s:g} s (last step {self.last_seen}): "
                "is the SITL running and the vehicle armed?")
        critical = run.critical.reason()
        if critical is not None:
            raise VehicleCriticalError(f"the vehicle cannot fly on: {critical} "
                                       f"(last step {run.newest_step})")
        hb = conn.last_heartbeat
        if hb is not None and hb.system_status == mavlink.MAV_STATE_POWEROFF:
            raise VehicleLostError(f"vehicle lost: the autopilot stopped (HEARTBEAT "
                                   f"MAV_STATE_POWEROFF, last step {run.newest_step})")
        silent_s = time.monotonic() - conn.heard_s
        if silent_s > VEHICLE_LOST_S:
            raise VehicleLostError(f"vehicle lost: nothing heard from it for "
                                   f"{silent_s:.1f} s (last step {run.newest_step})")


def finish_recording(flight: Flight, wall_start: float) -> None:
    """The last samples, the final run/info (steps, telemetry lost, what the links threw away,
    wall time), the vehicle's recording closed."""
    run, info, recorder = flight.run, flight.info, flight.recorder
    assert recorder is not None
    run.commit(recorder, float(info["dt_s"]), final=True)
    info["steps"] = run.expected_steps
    info["telemetry_lost"] = run.telemetry_lost
    # what the links threw away: the vehicle's (its last RX_* report) and ours
    info["vehicle_rx"] = dict(run.facts.vehicle_rx)
    info["groundstation_rx"] = flight.conn.rx_counts()
    info["groundstation_faults"] = flight.conn.fault_counts()  # messages it could not take
    info["wall_time_s"] = (time.monotonic() - wall_start if flight.wall_time_s is None
                           else flight.wall_time_s)
    recorder.log_run_info(info)
    recorder.close()


def report_lost_telemetry(run: MissionRun, out_path: Path) -> None:
    if run.telemetry_lost:
        LOG.warning(f"groundstation: telemetry lost: {run.telemetry_lost} of {run.expected_steps} "
                    f"control steps never arrived; {out_path} leaves them out (run/info "
                    "telemetry_lost)")


def stop_listening(conn: VehicleConnection, run: MissionRun) -> None:
    conn.remove_listener(run.on_vehicle)
    conn.remove_listener(run.on_truth)
