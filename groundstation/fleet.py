"""Several vehicles at once, each flying its own mission, recorded into one `.rrd` file.

Each vehicle has its own `VehicleConnection` (its own port, and only its system id is heard
there), its own `MissionRun` and its own entity tree in the file (`vehicle_K/...`, K its system
id, written exactly as a single vehicle's recording). The connections are polled in one loop, so
no vehicle's telemetry can reach another's run. Every step of the single-vehicle run is the
same (`groundstation.session`): the settings learnt, the mission uploaded, AUTO and arm, the
samples committed in step order, the same watch for a stall or a lost vehicle. Whatever ends the
run early, every vehicle still flying is disarmed on the way out and the file is closed complete.

`fly_fleet` flies vehicles that are already running (`groundstation run M1 M2 ... --instance
N`); `fly_local_fleet` starts a SITL and an autopilot for each one first, on free ports, vehicle
i as `--instance i` (`groundstation demo --vehicles N`, `--fleet VEHICLE:MISSION:CONTROLLER`).
"""

from __future__ import annotations

import select
import sys
import time
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

from groundstation.client import GroundStationError, VehicleConnection
from groundstation.interrupts import RunInterrupted, interruptible, uninterrupted
from groundstation.missions import mission_from_argument
from groundstation.processes import Children, sitl_and_autopilot
from groundstation.recording import Recorder
from groundstation.recording.fleet_file import FleetRecording
from groundstation.recording.signal_table import vehicle_tree
from groundstation.session import (
    FlightWatch,
    MissionRun,
    VehicleLostError,
    _disarm_on_the_way_out,
    _stop_listening,
    arm_for_mission,
    finish_recording,
    prepare_mission,
    report_lost_telemetry,
    start_recording,
)
from wire.cli import instance_api_port, instance_system_id
from wire.mission_items import MissionItem
from wire.modes import CONTROLLERS
from wire.planner import MissionPlan
from wire.signing import Signing

# `demo --vehicles N`: the seed's scenarios in turn (vehicle, mission, controller)
DEMO_SCENARIOS: tuple[tuple[str, str, str], ...] = (
    ("ropos", "sine", "qv"), ("xx-auv", "sine", "cl"), ("ropos", "linear", "cl"),
    ("xx-auv", "linear", "qv"), ("ropos", "sine", "cl"), ("xx-auv", "sine", "qv"),
    ("ropos", "linear", "qv"), ("xx-auv", "linear", "cl"),
)


@dataclass(frozen=True)
class FleetMember:
    """One vehicle of a fleet: its connection, its mission, its labels in the summary."""

    conn: VehicleConnection
    items: list[MissionItem]
    labels: dict[str, str]
    with_truth: bool = False


@dataclass
class _Flight:
    member: FleetMember
    run: MissionRun
    plan: MissionPlan | None
    info: dict[str, object]
    tree: str
    recorder: Recorder | None = None
    watch: FlightWatch | None = None
    wall_time_s: float | None = None
    finished: bool = False
    said: list[str] = field(default_factory=list)

    @property
    def conn(self) -> VehicleConnection:
        return self.member.conn

    @property
    def title(self) -> str:
        return f"{self.tree}: {' '.join(self.member.labels.values())}"


def parse_fleet_spec(text: str) -> tuple[str, str, str]:
    """`VEHICLE:MISSION:CONTROLLER` (MISSION may hold colons: a file's path)."""
    vehicle, _, rest = text.partition(":")
    mission, _, controller = rest.rpartition(":")
    if not (vehicle and mission and controller):
        raise ValueError(f"--fleet wants VEHICLE:MISSION:CONTROLLER, got {text!r}")
    return vehicle, mission, controller


def fly_fleet(members: Sequence[FleetMember], out_path: Path, *, live_url: str | None = None,
              stall_timeout_s: float = 30.0, progress: bool = True) -> list[dict[str, object]]:
    """Fly every member's mission at once, recorded into `out_path` (one tree per vehicle);
    the summaries, in the members' order."""
    flights: list[_Flight] = []
    try:
        for member in members:
            run, plan, info = prepare_mission(member.conn, member.items, out_path,
                                              member.labels, member.with_truth)
            assert member.conn.target is not None
            system_id = member.conn.target[0]
            info["system_id"] = system_id
            flights.append(_Flight(member, run, plan, info, vehicle_tree(system_id)))
            if [f.tree for f in flights].count(flights[-1].tree) > 1:
                raise GroundStationError(
                    f"two vehicles answer as system id {system_id}: start each with its own "
                    "--instance")
    except BaseException:
        for flight in flights:
            _stop_listening(flight.conn, flight.run)
        raise
    with interruptible():
        _fly_and_record(flights, out_path, live_url, stall_timeout_s, progress)
    for flight in flights:
        report_lost_telemetry(flight.run, out_path)
    return [flight.run.summary(flight.info) for flight in flights]


def _fly_and_record(flights: list[_Flight], out_path: Path, live_url: str | None,
                    stall_timeout_s: float, progress: bool) -> None:
    wall_start = time.monotonic()
    recording: FleetRecording | None = None
    current: _Flight | None = None  # the vehicle being served when something went wrong
    try:
        with uninterrupted():  # the file is made and known, or not made
            recording = FleetRecording(
                out_path, [(f.tree, f.title) for f in flights], live_url=live_url,
                recording_name=f"{len(flights)} vehicles: "
                               + ", ".join(" ".join(f.member.labels.values()) for f in flights))
            for flight in flights:
                flight.recorder = recording.vehicle(flight.tree)
        for flight in flights:
            assert flight.recorder is not None
            start_recording(flight.recorder, flight.info, flight.plan)
        for flight in flights:
            current = flight
            arm_for_mission(flight.conn, flight.run)
            flight.watch = FlightWatch(flight.run, stall_timeout_s)
        current = None
        next_progress = 0.0
        while not all(f.finished for f in flights):
            for flight in flights:
                if flight.finished:
                    continue
                current = flight
                assert flight.recorder is not None and flight.watch is not None
                flight.run.commit(flight.recorder, float(flight.info["dt_s"]))
                if flight.run.done:
                    _land(flight, wall_start)
                else:
                    flight.watch.check(flight.conn)
            current = None
            _poll([f.conn for f in flights if not f.finished], 0.05)
            if progress and time.monotonic() >= next_progress:
                _print_progress(flights)
                next_progress = time.monotonic() + 1.0
        if progress:
            _print_progress(flights)
            print(file=sys.stderr)
    except BaseException as exc:
        if isinstance(exc, RunInterrupted):
            exc.recording = None if recording is None else recording.path
        flying = [f for f in flights if not f.finished]
        for flight in flying:
            _stop_listening(flight.conn, flight.run)
        for flight in flying:
            if not (flight is current and isinstance(exc, VehicleLostError)):
                _disarm_on_the_way_out(flight.conn)
        if isinstance(exc, GroundStationError):
            where = "" if current is None else f"{current.tree}: "
            kept = "" if recording is None else f"; {recording.path} is complete up to there"
            raise type(exc)(f"{where}{exc}{kept}") from exc
        raise
    finally:
        with uninterrupted():  # a second signal must not cut the closing of the file short
            for flight in flights:
                if not flight.finished:
                    _stop_listening(flight.conn, flight.run)
                    if flight.recorder is not None:
                        finish_recording(flight.conn, flight.run, flight.recorder, flight.info,
                                         wall_start, flight.wall_time_s)
            if recording is not None:
                recording.close()


def _land(flight: _Flight, wall_start: float) -> None:
    """The mission is complete and recorded: disarm, and close the vehicle's tree."""
    flight.wall_time_s = time.monotonic() - wall_start
    flight.conn.arm(False)
    _stop_listening(flight.conn, flight.run)
    assert flight.recorder is not None
    finish_recording(flight.conn, flight.run, flight.recorder, flight.info, wall_start,
                     flight.wall_time_s)
    flight.finished = True


def _poll(conns: Sequence[VehicleConnection], timeout_s: float) -> None:
    """Wait up to `timeout_s` for any of the connections, then let each take what it has."""
    socks = [link.sock for conn in conns for link in (conn.link, *conn.extra.values())]
    if socks:
        select.select(socks, [], [], timeout_s)
    for conn in conns:
        conn.poll(0.0)


def _print_progress(flights: Sequence[_Flight]) -> None:
    parts = []
    for f in flights:
        total = 0.0 if f.plan is None else f.plan.duration_s
        t = f.run.t_s[-1] if f.run.t_s else 0.0
        parts.append(f"{f.tree} {t:6.1f}/{total:.0f} s")
    print("\r  " + "  ".join(parts), end="", file=sys.stderr, flush=True)


def fly_local_fleet(
    scenarios: Sequence[tuple[str, str, str]], out_path: Path, *, speed: float = 0.0,
    live_url: str | None = None, signing: Signing | None = None,
) -> list[dict[str, object]]:
    """Start a SITL and an autopilot for each (vehicle, mission, controller) on free ports,
    vehicle i as `--instance i` (system id i + 1), and fly them all at once (`fly_fleet`)."""
    if signing is not None and signing.key_file is None:
        raise ValueError("fly_local_fleet(): signing must come from a key file, for the children")
    key_file = None if signing is None else signing.key_file
    missions = [mission_from_argument(mission) for _, mission, _ in scenarios]
    with ExitStack() as stack:
        members: list[FleetMember] = []
        children: list[Children] = []
        for i, ((vehicle, mission, controller), items) in enumerate(
                zip(scenarios, missions, strict=True)):
            conn = VehicleConnection(("127.0.0.1", 0), {"truth": ("127.0.0.1", 0)},
                                     signing=signing, system_id=i + 1)
            stack.callback(conn.close)
            children.append(stack.enter_context(sitl_and_autopilot(
                vehicle, controller, conn.port, conn.extra_port("truth"), speed=speed,
                signing_key_file=key_file, instance=i)))
            members.append(FleetMember(conn, items, {
                "vehicle": vehicle, "trajectory": Path(mission).stem, "controller": controller},
                with_truth=True))
        print(f"{len(members)} vehicles: " + ", ".join(
            " ".join(s) for s in scenarios), file=sys.stderr)
        try:
            return fly_fleet(members, out_path, live_url=live_url)
        except GroundStationError as exc:
            logs = "\n".join(c.logs() for c in children)
            raise GroundStationError(f"{exc}\n{logs}") from exc


def run_fleet(
    missions: Sequence[str], out_path: Path, *, instance: int | None = None,
    listens: Sequence[tuple[str, int]] | None = None, labels: Sequence[str] | None = None,
    truths: Sequence[tuple[str, int]] | None = None, signing: Signing | None = None,
    live_url: str | None = None,
) -> list[dict[str, object]]:
    """`groundstation run M1 M2 ...`: vehicle i flies mission i. It is instance N + i (N =
    `instance`, default 0): heard on its API port 14540 + N + i, or on `listens[i]`, and only
    as system id N + i + 1. `labels`: one vehicle label per mission, or one for all; `truths`:
    one ground-truth port per mission (each SITL's --truth), or none."""
    n = len(missions)
    for what, given in (("--listen", listens), ("--truth", truths)):
        if given and len(given) != n:
            raise ValueError(f"{n} missions: give {what} once per mission ({len(given)} given)")
    if labels and len(labels) not in (1, n):
        raise ValueError(f"{n} missions: give --vehicle once, or once per mission")
    first = 0 if instance is None else instance
    items = [mission_from_argument(m) for m in missions]
    with ExitStack() as stack:
        members = []
        for i, mission in enumerate(missions):
            listen = listens[i] if listens else ("127.0.0.1", instance_api_port(first + i))
            extra = {"truth": truths[i]} if truths else None
            conn = VehicleConnection(listen, extra, signing=signing,
                                     system_id=instance_system_id(first + i))
            stack.callback(conn.close)
            host, port = conn.sock.getsockname()
            print(f"groundstation: listening on {host}:{port} for system id "
                  f"{instance_system_id(first + i)}", file=sys.stderr, flush=True)
            members.append((conn, mission, items[i]))
        fleet = []
        for i, (conn, mission, mission_items) in enumerate(members):
            conn.wait_vehicle()
            controller = CONTROLLERS[round(conn.read_param("CTRL_TYPE"))]
            label = labels[i if len(labels) == n else 0] if labels else "unknown"
            fleet.append(FleetMember(conn, mission_items, {
                "vehicle": label, "trajectory": Path(mission).stem, "controller": controller},
                with_truth=bool(truths)))
        return fly_fleet(fleet, out_path, live_url=live_url)
