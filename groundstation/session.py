"""One recorded mission: upload, AUTO, arm, record every control step until the mission ends.

Only MAVLink reaches the vehicle. The per-step telemetry (wire.records) becomes one row per
control step of the recording, by the recording's signal table; ground truth from the SITL's
truth link, when given, is recorded beside the autopilot's estimate. A mission's steps are those
from the arming step up to the step at which the autopilot reports the mission complete. A
sample that never arrives is a gap, never invented: the recording's run/info says how many
(`telemetry_lost`); duplicates are recorded once, and a sample that comes late (reordered) is
put in its place if it comes within REORDER_WINDOW_STEPS. Whatever ends a run early (a signal,
a stall, the vehicle or its SITL lost, a refused command), the vehicle is disarmed on the way
out when it can still hear, and the recording is closed complete.
"""

from __future__ import annotations

import sys
import time
from array import array
from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path

import numpy as np

from analysis.summary import INPUTS, summarize
from groundstation.client import GroundStationError, VehicleConnection
from groundstation.interrupts import RunInterrupted, interruptible, uninterrupted
from groundstation.recording import Recorder
from groundstation.recording.signal_table import (
    DESIRED_PATH_PATH,
    HAND_ACTUAL,
    HAND_DESIRED,
    VEHICLE,
    scalar_values,
)
from groundstation.statustext import TextJoiner
from wire.codec import MavlinkMessage, decode_char_field, mavlink
from wire.geo import DEGE7, GeoOrigin
from wire.messages import DT_NAME
from wire.mission_items import MissionItem
from wire.modes import MODE_AUTO
from wire.planner import ARRIVAL_TOLERANCE_S, MissionPlan, plan_mission
from wire.records import MODEL_CONSTANT_NAMES, RX_BAD, RX_DROP, RX_SIGN, TELEMETRY, TRUTH

MODEL_CONSTANTS = (*MODEL_CONSTANT_NAMES, DT_NAME)
_DISARM_TIMEOUT_S = 0.5  # per try, on the way out: an unanswered vehicle must not hold us long
# a sample missing while later ones arrive is given up once the newest is this many steps on
REORDER_WINDOW_STEPS = 20
VEHICLE_LOST_S = 3.0  # nothing from the vehicle (HEARTBEAT is 1 Hz) this long: it is gone
VEHICLE_RX_NAMES = (RX_BAD, RX_DROP, RX_SIGN)
_CRITICAL_TEXT_WAIT_S = 0.5  # after a CRITICAL HEARTBEAT, for the STATUSTEXT that says why


class VehicleLostError(GroundStationError):
    """Nothing comes from the vehicle any more: the run cannot go on (nor a disarm be heard)."""


class VehicleCriticalError(GroundStationError):
    """The vehicle says it cannot fly on (HEARTBEAT CRITICAL: its SITL is lost), and why."""


def planned_steps(plan: MissionPlan | None, dt_us: int) -> int:
    """Control steps from the mission's start to the step that completes it, as the autopilot's
    mission engine counts them (complete when the last arrival is within ARRIVAL_TOLERANCE_S)."""
    if plan is None:
        return 0
    last_s = float(plan.times_s[-1])
    n = max(0, int((last_s - ARRIVAL_TOLERANCE_S) / (dt_us * 1e-6)) - 1)
    while not last_s <= n * dt_us * 1e-6 + ARRIVAL_TOLERANCE_S:
        n += 1
    return n


class MissionRun:
    """What one mission's recording knows as the vehicle's messages arrive: the model constants
    and origin, which steps are the mission's, the samples not yet recorded, and the summary's
    inputs of those that are."""

    def __init__(self, with_truth: bool) -> None:
        self.with_truth = with_truth
        self.constants: dict[str, float] = {}
        self.origin: GeoOrigin | None = None
        self.start_step: int | None = None
        self.end_step: int | None = None
        # steps from start to end by the mission's plan: the end when its first COMPLETE sample
        # was lost (a later one is what arrives)
        self.mission_steps: int | None = None
        self.last_active = -1  # the newest step seen with the mission running
        self.next_step = 0  # the next step to record; older ones are recorded or given up
        self.newest_step = -1
        # a mission start is only taken at or after the last step seen before our own arm
        # command: samples of an earlier mission may still be in flight
        self.earliest_start: int | None = None
        self.t_now_s = 0.0  # the newest telemetry's simulation time, for the vehicle's texts
        self.pending: dict[int, dict[str, float]] = {}
        self.truth: dict[int, dict[str, float]] = {}
        self.events: list[tuple[float, str, str]] = []
        self._texts = TextJoiner()  # STATUSTEXT chunks into whole texts
        # what the summary needs of every recorded step, 8 bytes a value (a list of floats would
        # hold 32): a long mission's memory grows with it no faster than it must
        self.t_s = array("d")  # mission time of each recorded step
        self.steps = array("q")
        self.inputs: dict[str, array] = {path: array("d") for path in INPUTS}
        # why the vehicle cannot fly on (SITL lost): its CRITICAL text, and when its HEARTBEAT
        # first said MAV_STATE_CRITICAL (the text may come just after it)
        self.critical: str | None = None
        self.critical_since_s: float | None = None
        self.watch_critical = False  # from our arm command on
        self.vehicle_rx: dict[str, int] = {}  # the vehicle's RX_* receive counters, latest

    @property
    def knows_vehicle(self) -> bool:
        return len(self.constants) == len(MODEL_CONSTANTS) and self.origin is not None

    def on_vehicle(self, msg: MavlinkMessage) -> None:
        msg_type = msg.get_type()
        if msg_type in ("NAMED_VALUE_FLOAT", "NAMED_VALUE_INT"):
            name = decode_char_field(msg.name)
            if name in VEHICLE_RX_NAMES:
                self.vehicle_rx[name] = int(msg.value)
            if name in MODEL_CONSTANTS:
                self.constants[name] = float(msg.value)
        elif msg_type == "GPS_GLOBAL_ORIGIN":
            self.origin = GeoOrigin(msg.latitude / DEGE7, msg.longitude / DEGE7,
                                    msg.altitude / 1e3)
        elif msg_type == "STATUSTEXT":
            for severity, text in self._texts.add(msg):
                level = "WARN" if severity <= mavlink.MAV_SEVERITY_WARNING else "INFO"
                self.events.append((self.t_now_s, text, level))
                if self.watch_critical and severity <= mavlink.MAV_SEVERITY_CRITICAL:
                    self.critical = text
        elif msg_type == "HEARTBEAT" and self.watch_critical and (
                msg.system_status == mavlink.MAV_STATE_CRITICAL):
            self.critical_since_s = self.critical_since_s or time.monotonic()
        elif TELEMETRY.matches(msg):
            self._on_telemetry(msg, TELEMETRY.decode(msg))

    def _on_telemetry(self, msg: MavlinkMessage, sample: dict[str, float]) -> None:
        step = round(sample["step"])
        self.t_now_s = msg.time_usec * 1e-6
        self.newest_step = max(self.newest_step, step)
        if self.start_step is None:
            if self.earliest_start is None or step < self.earliest_start:
                return
            if not (sample["armed"] and sample["mode"] == MODE_AUTO and sample["mission_state"]
                    in (mavlink.MISSION_STATE_ACTIVE, mavlink.MISSION_STATE_COMPLETE)):
                return
            # the mission's first sample may be lost: its step is in every later one
            start = step - self._steps_in(sample["mission_time_s"], msg.time_usec, step)
            if start < self.earliest_start:
                return
            self.start_step = self.next_step = start
        if step < self.next_step:
            return  # recorded already (a duplicate), or given up (too late)
        if sample["mission_state"] == mavlink.MISSION_STATE_COMPLETE:
            self._complete_at(step)
        else:
            self.last_active = max(self.last_active, step)
            self.pending[step] = sample
        if self.end_step is not None:
            for late in [k for k in self.pending if k >= self.end_step]:
                del self.pending[late]

    def _steps_in(self, mission_time_s: float, time_usec: int, step: int) -> int:
        """Mission time as whole control steps (dt from DT_US, else from the sample's own time)."""
        dt_us = self.constants.get(DT_NAME) or (time_usec / step if step else 0.0)
        return round(mission_time_s * 1e6 / dt_us) if dt_us else 0

    def _complete_at(self, step: int) -> None:
        """A sample of the complete mission: the end is at it or, when that sample is not the
        first complete one (lost), where the plan puts the end, after every running one."""
        assert self.start_step is not None
        end = step if self.end_step is None else min(self.end_step, step)
        if self.mission_steps is not None:
            end = min(end, max(self.start_step + self.mission_steps, self.last_active + 1))
        self.end_step = end

    def on_truth(self, msg: MavlinkMessage) -> None:
        if TRUTH.matches(msg):
            values = TRUTH.decode(msg)
            self.truth[round(values["step"])] = values

    @property
    def done(self) -> bool:
        """The end is known and every step before it recorded or given up."""
        if self.end_step is None or self.pending:
            return False
        return self.next_step >= self.end_step or self._give_up(self.next_step)

    def _give_up(self, step: int) -> bool:
        return self.newest_step - step >= REORDER_WINDOW_STEPS

    @property
    def expected_steps(self) -> int:
        """The mission's steps: to its end, or (a run ended early) to the newest recorded."""
        if self.start_step is None:
            return 0
        end = self.end_step if self.end_step is not None else (
            self.steps[-1] + 1 if self.steps else self.start_step)
        return end - self.start_step

    @property
    def telemetry_lost(self) -> int:
        """The mission's steps whose sample never arrived (none is invented in their place)."""
        return self.expected_steps - len(self.steps)

    def commit(self, recorder: Recorder, dt_s: float, final: bool = False) -> None:
        """Log the events, and the samples that are complete (with their truth, when truth is
        recorded) in step order: a missing step is waited for until REORDER_WINDOW_STEPS later
        ones arrived (or the run ends), then left out. Samples are only pending once the start
        step is known."""
        with uninterrupted():  # a sample leaves the queue only into the recording
            while self.events:
                t, text, level = self.events.pop(0)
                recorder.log_event(t, text, level)
            for step in sorted(self.pending):
                if step != self.next_step and not (final or self._give_up(self.next_step)):
                    return
                if self.with_truth and step not in self.truth and not final:
                    return
                assert self.start_step is not None
                self.next_step = step + 1
                sample = self.pending.pop(step)
                scalars = scalar_values(sample, self.truth.pop(step, None))
                recorder.log_step(
                    step, sample["time_usec"] * 1e-6, scalars,
                    hand_actual_xy=HAND_ACTUAL.value(sample),
                    hand_desired_xy=HAND_DESIRED.value(sample),
                    pose_xy_psi=VEHICLE.value(sample),
                )
                self.t_s.append((step - self.start_step) * dt_s)
                self.steps.append(step)
                for path, values in self.inputs.items():
                    values.append(scalars[path])

    def summary(self, info: Mapping[str, object]) -> dict[str, object]:
        return summarize(info, np.array(self.t_s),
                         {path: np.array(v) for path, v in self.inputs.items()})


def run_mission(
    conn: VehicleConnection,
    items: list[MissionItem],
    out_path: Path,
    labels: Mapping[str, str],
    with_truth: bool = False,
    progress: Callable[[float, float], None] | None = None,
    stall_timeout_s: float = 30.0,
    live_url: str | None = None,
) -> dict[str, object]:
    """Fly `items` and record them to `out_path` (and live to the Rerun viewer at `live_url`);
    returns the summary. The control step, the NED origin and the default mission speed are
    the vehicle's, learnt over MAVLink. A run may take as long as the mission does at the
    SITL's pace; it fails only when the control steps stop coming for `stall_timeout_s` of wall
    time."""
    run, plan, info = prepare_mission(conn, items, out_path, labels, with_truth)
    open_recorder = partial(Recorder, out_path, recording_name=" ".join(labels.values()),
                            live_url=live_url)
    with interruptible():
        _fly_and_record(conn, run, plan, info, open_recorder, progress=progress,
                        stall_timeout_s=stall_timeout_s)
    report_lost_telemetry(run, out_path)
    return run.summary(info)


def prepare_mission(
    conn: VehicleConnection, items: list[MissionItem], out_path: Path,
    labels: Mapping[str, str], with_truth: bool = False,
) -> tuple[MissionRun, MissionPlan | None, dict[str, object]]:
    """Everything before the arming: the vehicle's settings learnt, the per-step telemetry
    asked for, the mission uploaded; the run that will record it, its plan and its run/info."""
    conn.wait_vehicle()
    run = MissionRun(with_truth)
    conn.on_message(run.on_vehicle)
    conn.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
    if with_truth:
        conn.on_message(run.on_truth, "truth")
    try:
        conn.wait_for(lambda m: run.knows_vehicle, 10.0,
                      "the model constants (NAMED_VALUE_FLOAT QV_*, NAMED_VALUE_INT DT_US) "
                      "and GPS_GLOBAL_ORIGIN")
        assert run.origin is not None
        wp_speed = conn.read_param("WP_SPEED")
        conn.request_step_telemetry()
        conn.upload(items)
    except BaseException:
        _stop_listening(conn, run)
        raise
    plan = plan_mission(items, run.origin, wp_speed)
    dt_s = run.constants[DT_NAME] * 1e-6
    run.mission_steps = planned_steps(plan, round(run.constants[DT_NAME]))
    n1, n2, n3, y23, yinv = (run.constants[name] for name in MODEL_CONSTANT_NAMES)
    info: dict[str, object] = {
        **labels, "dt_s": dt_s, "N": [n1, n2, n3], "Y23": y23, "Yinv_norm": yinv,
        "rrd": str(out_path), "steps": 0, "telemetry_lost": 0, "wall_time_s": 0.0,
    }
    return run, plan, info


def report_lost_telemetry(run: MissionRun, out_path: Path) -> None:
    if run.telemetry_lost:
        print(f"groundstation: telemetry lost: {run.telemetry_lost} of {run.expected_steps} "
              f"control steps never arrived; {out_path} leaves them out (run/info "
              "telemetry_lost)", file=sys.stderr, flush=True)


def _fly_and_record(
    conn: VehicleConnection, run: MissionRun, plan: MissionPlan | None, info: dict[str, object],
    open_recorder: Callable[[], Recorder], *, progress: Callable[[float, float], None] | None,
    stall_timeout_s: float,
) -> None:
    """Arm in AUTO and record until the mission is complete; disarm and close the recording
    whatever happens."""
    dt_s = float(info["dt_s"])
    duration_s = 0.0 if plan is None else plan.duration_s
    wall_start = time.monotonic()
    wall_time_s: float | None = None
    recorder: Recorder | None = None
    try:
        with uninterrupted():  # the file is made and known, or not made
            recorder = open_recorder()
        start_recording(recorder, info, plan)
        arm_for_mission(conn, run)
        next_progress = 0.0
        watch = FlightWatch(run, stall_timeout_s)
        while True:
            run.commit(recorder, dt_s)
            if run.done:
                break
            watch.check(conn)
            conn.poll(0.05)
            if progress is not None and time.monotonic() >= next_progress and run.t_s:
                progress(run.t_s[-1], duration_s)
                next_progress = time.monotonic() + 1.0
        wall_time_s = time.monotonic() - wall_start
        conn.arm(False)
    except BaseException as exc:
        if isinstance(exc, RunInterrupted):
            exc.recording = None if recorder is None else recorder.path
        # the sample being handled when a signal came may be lost: take no later one, though
        # the disarm below still reads the link, or the recording would have a hole
        _stop_listening(conn, run)
        if not isinstance(exc, VehicleLostError):  # (a vehicle that is gone would not answer)
            _disarm_on_the_way_out(conn)
        if isinstance(exc, GroundStationError) and recorder is not None:
            raise type(exc)(f"{exc}; {recorder.path} is complete up to there") from exc
        raise
    finally:
        with uninterrupted():  # a second signal must not cut the closing of the file short
            _stop_listening(conn, run)
            if recorder is not None:
                finish_recording(conn, run, recorder, info, wall_start, wall_time_s)


def start_recording(recorder: Recorder, info: dict[str, object],
                    plan: MissionPlan | None) -> None:
    """What a recording holds before its first step: run/info and the desired path."""
    recorder.log_run_info(info)
    if plan is not None and plan.spline is not None:
        dt_s, duration_s = float(info["dt_s"]), plan.duration_s
        ts = np.linspace(0.0, duration_s, max(2, int(duration_s / dt_s) // 10))
        recorder.log_static_path(DESIRED_PATH_PATH, plan.spline(ts))


def arm_for_mission(conn: VehicleConnection, run: MissionRun) -> None:
    """AUTO, then arm, which starts the mission at a known step (a vehicle left armed is
    disarmed first); from here on the run takes this mission's samples only."""
    hb = conn.last_heartbeat
    if hb is not None and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
        conn.arm(False)  # arming in AUTO is what starts the mission at a known step
    conn.set_mode(MODE_AUTO)
    run.earliest_start = run.newest_step
    run.watch_critical = True
    conn.arm(True)


class FlightWatch:
    """What ends a flight early: no new control step for `stall_timeout_s` of wall time, the
    vehicle saying it cannot fly on, its autopilot stopping, or nothing heard from it."""

    def __init__(self, run: MissionRun, stall_timeout_s: float) -> None:
        self.run = run
        self.stall_timeout_s = stall_timeout_s
        self.last_seen, self.last_progress_s = run.newest_step, time.monotonic()

    def check(self, conn: VehicleConnection) -> None:
        run, stall_timeout_s = self.run, self.stall_timeout_s
        if run.newest_step != self.last_seen:
            self.last_seen, self.last_progress_s = run.newest_step, time.monotonic()
        elif time.monotonic() - self.last_progress_s > stall_timeout_s:
            raise GroundStationError(
                f"no new control step for {stall_timeout_s:g} s (last step {self.last_seen}): "
                "is the SITL running and the vehicle armed?")
        if run.critical is None and run.critical_since_s is not None and (
                time.monotonic() - run.critical_since_s > _CRITICAL_TEXT_WAIT_S):
            run.critical = "its HEARTBEAT says MAV_STATE_CRITICAL"
        if run.critical is not None:
            raise VehicleCriticalError(f"the vehicle cannot fly on: {run.critical} "
                                       f"(last step {run.newest_step})")
        hb = conn.last_heartbeat
        if hb is not None and hb.system_status == mavlink.MAV_STATE_POWEROFF:
            raise VehicleLostError(f"vehicle lost: the autopilot stopped (HEARTBEAT "
                                   f"MAV_STATE_POWEROFF, last step {run.newest_step})")
        silent_s = time.monotonic() - conn.heard_s
        if silent_s > VEHICLE_LOST_S:
            raise VehicleLostError(f"vehicle lost: nothing heard from it for "
                                   f"{silent_s:.1f} s (last step {run.newest_step})")


def finish_recording(conn: VehicleConnection, run: MissionRun, recorder: Recorder,
                     info: dict[str, object], wall_start: float,
                     wall_time_s: float | None) -> None:
    """The last samples, the final run/info (steps, telemetry lost, wall time), the file (or
    the vehicle's tree of a fleet's file) closed."""
    run.commit(recorder, float(info["dt_s"]), final=True)
    info["steps"] = run.expected_steps
    info["telemetry_lost"] = run.telemetry_lost
    # what the links threw away: the vehicle's (its last RX_* report) and ours
    info["vehicle_rx"] = dict(run.vehicle_rx)
    info["groundstation_rx"] = conn.rx_counts()
    info["wall_time_s"] = (time.monotonic() - wall_start if wall_time_s is None
                           else wall_time_s)
    recorder.log_run_info(info)
    recorder.close()


def _stop_listening(conn: VehicleConnection, run: MissionRun) -> None:
    conn.remove_listener(run.on_vehicle)
    conn.remove_listener(run.on_truth)


def _disarm_on_the_way_out(conn: VehicleConnection) -> None:
    """Disarm after whatever ended the run; a vehicle that does not answer is left as it is
    (nothing more can be done from here), and the first error is the one reported."""
    try:
        conn.arm(False, timeout_s=_DISARM_TIMEOUT_S)
    except (GroundStationError, OSError):
        pass


def print_progress(t_s: float, total_s: float) -> None:
    print(f"\r  mission time {t_s:7.1f} / {total_s:.1f} s", end="", file=sys.stderr, flush=True)
