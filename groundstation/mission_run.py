"""One mission's (or one flight's) recording as the vehicle's messages arrive: which samples
are the mission's, and each, in step order, a row of the recording.

`MissionRun` only routes a message to the part whose job it is:

- `VehicleFacts`: what the vehicle says of itself (model constants, NED origin, RX counters).
- `CriticalWatch`: whether it says it cannot fly on (HEARTBEAT CRITICAL), and why (STATUSTEXT).
- every STATUSTEXT an event of the recording, at the newest telemetry's time; a SITL's SIM_*
  change (`SITL: NAME = V from step K`, relayed by the autopilot) at step K's.
- its bounds (`groundstation.run_bounds`): which steps are the mission's (from its arming to
  its completion, `MissionBounds`), or the flight's (from the arming to the disarming, as the
  onboard log holds them, `FlightBounds`: a flight another ground station flies).
- `ReorderBuffer`: the samples not yet recorded, put in step order; a gap is given up once the
  newest sample is REORDER_WINDOW_STEPS on, never filled in.
- `SummaryInputs`: what the summary needs of every recorded step.

A sample that never arrives is a gap: the recording's run/info says how many
(`telemetry_lost`); duplicates are recorded once, the step's last record up to the run's end
(the one a reader of the onboard log, which writes each, keeps). A record that cannot be one
of the vehicle's steps (its step not a whole number in 0 .. 2^24, float32's exact integers, or
its time_usec not step x DT_US, as the lockstep stamps every record, or beyond the recording's
timeline) is refused (`SampleError`) before it touches the run: one garbled or forged frame
must not move the reorder window and lose the recording.
"""

from __future__ import annotations

import time
from array import array
from collections.abc import Iterator, Mapping

import numpy as np

from analysis.summary import INPUTS, summarize
from groundstation.interrupts import uninterrupted
from groundstation.recording import Recorder
from groundstation.run_bounds import MissionBounds, StepBounds
from groundstation.statustext import TextJoiner
from wire.codec import MavlinkMessage, decode_char_field, mavlink
from wire.geo import DEGE7, GeoOrigin
from wire.messages import DT_NAME
from wire.planner import ARRIVAL_TOLERANCE_S, MissionPlan
from wire.records import MODEL_CONSTANT_NAMES, RX_BAD, RX_DROP, RX_SIGN, TELEMETRY, TRUTH
from wire.sim_params import change_step

MODEL_CONSTANTS = (*MODEL_CONSTANT_NAMES, DT_NAME)
# a sample missing while later ones arrive is given up once the newest is this many steps on
REORDER_WINDOW_STEPS = 20
VEHICLE_RX_NAMES = (RX_BAD, RX_DROP, RX_SIGN)
# the message each fact comes in, as the autopilot sends it (autopilot.message_builders)
_SENT_AS = {**dict.fromkeys(MODEL_CONSTANT_NAMES, "NAMED_VALUE_FLOAT"),
            **dict.fromkeys((DT_NAME, *VEHICLE_RX_NAMES), "NAMED_VALUE_INT")}
CRITICAL_TEXT_WAIT_S = 0.5  # after a CRITICAL HEARTBEAT, for the STATUSTEXT that says why
STEP_MAX = 2**24  # a record's step travels as float32: whole numbers are exact up to here
# the latest record time the recording can hold: its timeline counts int64 nanoseconds, and 2^53
# us (285 years) is within them whatever the rounding
TIME_USEC_MAX = 2**53


class SampleError(ValueError):
    """A per-step record that cannot be the vehicle's step (the module's docstring)."""


def sample_step(values: Mapping[str, float], dt_us: float | None) -> int:
    """The step of a decoded record, checked; SampleError says why it is not one."""
    raw = values["step"]
    if not (0 <= raw < STEP_MAX and raw == int(raw)):  # also refuses NaN
        raise SampleError(f"step {raw!r} is not a whole number in 0 .. 2^24")
    step = int(raw)
    if dt_us and values["time_usec"] != round(step * dt_us):
        raise SampleError(f"time_usec {values['time_usec']} is not step {step} x DT_US "
                          f"{dt_us:g}")
    if values["time_usec"] > TIME_USEC_MAX:  # e.g. step 2^23 of a 2^31 us step
        raise SampleError(f"time_usec {values['time_usec']} is beyond the recording's "
                          f"timeline (2^53 us)")
    return step


def planned_steps(plan: MissionPlan | None, dt_us: int) -> int:
    """Control steps from the mission's start to the step that completes it, as the autopilot's
    mission engine counts them (complete when the last departure is within ARRIVAL_TOLERANCE_S)."""
    if plan is None:
        return 0
    last_s = plan.duration_s  # the last departure: arrival plus its hold
    n = max(0, int((last_s - ARRIVAL_TOLERANCE_S) / (dt_us * 1e-6)) - 1)
    while not last_s <= n * dt_us * 1e-6 + ARRIVAL_TOLERANCE_S:
        n += 1
    return n


class VehicleFacts:
    """What the vehicle tells of itself: its model constants (NAMED_VALUE_FLOAT QV_*) and
    control step (NAMED_VALUE_INT DT_US, whole microseconds), its NED origin
    (GPS_GLOBAL_ORIGIN), its latest RX_* receive counters (NAMED_VALUE_INT). Each name is taken
    only in the message the vehicle sends it in: a NAMED_VALUE_FLOAT DT_US of 30000.004 would
    make a record stamped 7,500,001 us pass for step 250 (found by tests/test_fuzz_telemetry).
    The step is the first positive DT_US told, for the whole run: a later one (a forged frame,
    or a SITL restarted with another step, whose steps are another simulation's) would stamp
    later steps earlier than earlier ones, and no step is 0 us or less."""

    def __init__(self) -> None:
        self.constants: dict[str, float] = {}
        self.origin: GeoOrigin | None = None
        self.vehicle_rx: dict[str, int] = {}

    @property
    def known(self) -> bool:
        return len(self.constants) == len(MODEL_CONSTANTS) and self.origin is not None

    def take(self, msg: MavlinkMessage) -> None:
        msg_type = msg.get_type()
        if msg_type in ("NAMED_VALUE_FLOAT", "NAMED_VALUE_INT"):
            name = decode_char_field(msg.name)
            if _SENT_AS.get(name) != msg_type:
                return
            if name in VEHICLE_RX_NAMES:
                self.vehicle_rx[name] = int(msg.value)
            if name == DT_NAME and (msg.value <= 0 or DT_NAME in self.constants):
                return  # the run's step is the first one told (see the class docstring)
            if name in MODEL_CONSTANTS:
                self.constants[name] = float(msg.value)
        elif msg_type == "GPS_GLOBAL_ORIGIN":
            self.origin = GeoOrigin(msg.latitude / DEGE7, msg.longitude / DEGE7,
                                    msg.altitude / 1e3)


class CriticalWatch:
    """Whether the vehicle says it cannot fly on (its SITL lost): its CRITICAL text, or its
    HEARTBEAT's MAV_STATE_CRITICAL when no text follows within CRITICAL_TEXT_WAIT_S. Watched
    only from our arm command on (`watching`): an earlier mission's trouble is not ours."""

    def __init__(self) -> None:
        self.watching = False
        self.text: str | None = None
        self.since_s: float | None = None  # when the HEARTBEAT first said CRITICAL

    def on_text(self, severity: int, text: str) -> None:
        if self.watching and severity <= mavlink.MAV_SEVERITY_CRITICAL:
            self.text = text

    def on_heartbeat(self, msg: MavlinkMessage) -> None:
        if self.watching and msg.system_status == mavlink.MAV_STATE_CRITICAL:
            self.since_s = self.since_s or time.monotonic()

    def reason(self) -> str | None:
        """Why the vehicle cannot fly on, once that is known; None while it can."""
        if self.text is None and self.since_s is not None and (
                time.monotonic() - self.since_s > CRITICAL_TEXT_WAIT_S):
            self.text = "its HEARTBEAT says MAV_STATE_CRITICAL"
        return self.text


class ReorderBuffer:
    """The mission's samples not yet recorded (and their truth, when recorded), released in
    step order: a missing step is waited for until REORDER_WINDOW_STEPS later ones arrived (or
    the run ends), then left out."""

    def __init__(self, with_truth: bool) -> None:
        self.with_truth = with_truth
        self.next_step = 0  # the next step to record; older ones are recorded or given up
        self.newest_step = -1
        self.pending: dict[int, dict[str, float]] = {}
        self.truth: dict[int, dict[str, float]] = {}

    def gave_up(self, step: int) -> bool:
        return self.newest_step - step >= REORDER_WINDOW_STEPS

    def drop_from(self, end_step: int) -> None:
        """Samples at or after the mission's end are not the mission's."""
        for late in [k for k in self.pending if k >= end_step]:
            del self.pending[late]

    def release(self, final: bool, held: int | None = None) -> Iterator[
            tuple[int, dict[str, float], dict[str, float] | None]]:
        """(step, sample, truth) of each sample ready to record, in step order; `final`: the
        run ends, wait for nothing; `held`: from this step on, wait. A step leaves the buffer
        as it is handed out."""
        for step in sorted(self.pending):
            if held is not None and step >= held:
                return
            if step != self.next_step and not (final or self.gave_up(self.next_step)):
                return
            if self.with_truth and step not in self.truth and not final:
                return
            self.next_step = step + 1
            yield step, self.pending.pop(step), self.truth.pop(step, None)


class SummaryInputs:
    """What the summary needs of every recorded step, 8 bytes a value (a list of floats would
    hold 32): a long mission's memory grows with it no faster than it must."""

    def __init__(self) -> None:
        self.t_s = array("d")  # mission time of each recorded step
        self.steps = array("q")
        self.inputs: dict[str, array] = {path: array("d") for path in INPUTS}

    def add(self, step: int, t_s: float, scalars: Mapping[str, float]) -> None:
        self.t_s.append(t_s)
        self.steps.append(step)
        for path, values in self.inputs.items():
            values.append(scalars[path])

    def summary(self, info: Mapping[str, object]) -> dict[str, object]:
        return summarize(info, np.array(self.t_s),
                         {path: np.array(v) for path, v in self.inputs.items()})


class MissionRun:
    """One mission's recording as the vehicle's messages arrive (the module's docstring): each
    message to the part whose job it is, and the samples, in order, into the recording."""

    def __init__(self, with_truth: bool, bounds: StepBounds | None = None) -> None:
        self.facts = VehicleFacts()
        self.critical = CriticalWatch()
        self.bounds = MissionBounds() if bounds is None else bounds
        self.buffer = ReorderBuffer(with_truth)
        self.recorded = SummaryInputs()
        self.t_now_s = 0.0  # the newest telemetry's simulation time, for the vehicle's texts
        self.events: list[tuple[float, str, str]] = []
        self._texts = TextJoiner()  # STATUSTEXT chunks into whole texts

    @property
    def newest_step(self) -> int:
        return self.buffer.newest_step

    def on_vehicle(self, msg: MavlinkMessage) -> None:
        msg_type = msg.get_type()
        if msg_type == "STATUSTEXT":
            for severity, text in self._texts.add(msg):
                level = "WARN" if severity <= mavlink.MAV_SEVERITY_WARNING else "INFO"
                self.events.append((self._text_time_s(text), text, level))
                self.critical.on_text(severity, text)
        elif msg_type == "HEARTBEAT":
            self.critical.on_heartbeat(msg)
        elif TELEMETRY.matches(msg):
            self._on_telemetry(msg, TELEMETRY.decode(msg))
        else:
            self.facts.take(msg)

    def _text_time_s(self, text: str) -> float:
        """When a text is placed on the timeline: a SITL's SIM_* change at the step it names
        (it arrives a step or two later), any other at the newest telemetry's time."""
        step, dt_us = change_step(text), self.facts.constants.get(DT_NAME)
        return self.t_now_s if step is None or not dt_us else step * dt_us * 1e-6

    def _on_telemetry(self, msg: MavlinkMessage, sample: dict[str, float]) -> None:
        step = sample_step(sample, self.facts.constants.get(DT_NAME))
        bounds, buffer = self.bounds, self.buffer
        self.t_now_s = msg.time_usec * 1e-6
        buffer.newest_step = max(buffer.newest_step, step)
        if bounds.start_step is None:
            # dt from DT_US, else from the sample's own time
            dt_us = self.facts.constants.get(DT_NAME) or (msg.time_usec / step if step else 0.0)
            start = bounds.start_of(sample, step, dt_us)
            if start is None:
                return
            bounds.start_step = buffer.next_step = start
        if step < buffer.next_step:
            return  # recorded already (a duplicate), or given up (too late)
        ended = bounds.end_step is not None
        if bounds.keeps(sample, step):
            if ended:  # after the run's last record: a repeat of a step, not the run's
                buffer.pending.setdefault(step, sample)
            else:  # a step made again: its last record, as a reader keeps a step
                buffer.pending[step] = sample
        if bounds.end_step is not None:
            buffer.drop_from(bounds.end_step)

    def on_truth(self, msg: MavlinkMessage) -> None:
        if TRUTH.matches(msg):
            values = TRUTH.decode(msg)
            self.buffer.truth[sample_step(values, self.facts.constants.get(DT_NAME))] = values

    @property
    def done(self) -> bool:
        """The end is known and every step before it recorded or given up."""
        end, buffer = self.bounds.end_step, self.buffer
        if end is None or buffer.pending:
            return False
        return buffer.next_step >= end or buffer.gave_up(buffer.next_step)

    @property
    def expected_steps(self) -> int:
        steps = self.recorded.steps
        return self.bounds.expected_steps(steps[-1] if steps else None)

    @property
    def telemetry_lost(self) -> int:
        """The mission's steps whose sample never arrived (none is invented in their place)."""
        return self.expected_steps - len(self.recorded.steps)

    def commit(self, recorder: Recorder, dt_s: float, final: bool = False) -> None:
        """Log the events, and the samples the buffer releases (with their truth, when truth is
        recorded) in step order. Samples are only pending once the start step is known."""
        bounds = self.bounds
        held = self.newest_step if (bounds.holds_newest and bounds.end_step is None
                                    and not final) else None
        with uninterrupted():  # a sample leaves the queue only into the recording
            while self.events:
                t, text, level = self.events.pop(0)
                recorder.log_event(t, text, level)
            for step, sample, truth in self.buffer.release(final, held):
                assert self.bounds.start_step is not None
                scalars = recorder.log_record(step, sample, truth)
                self.recorded.add(step, (step - self.bounds.start_step) * dt_s, scalars)

    def summary(self, info: Mapping[str, object]) -> dict[str, object]:
        return self.recorded.summary(info)
