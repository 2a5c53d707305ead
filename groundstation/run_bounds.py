"""Which steps a run records, decided as its samples arrive (`groundstation.mission_run` asks):

- `MissionBounds`: a mission this ground station flies, from its arming in AUTO to the step
  the autopilot reports it complete (`groundstation run`).
- `FlightBounds`: a flight, from the vehicle's arming to its disarming, as the onboard log
  holds it (`groundstation record`, a flight another ground station flies).
"""

from __future__ import annotations

from collections.abc import Mapping

from wire.codec import mavlink
from wire.modes import MODE_AUTO

_RUNNING = (mavlink.MISSION_STATE_ACTIVE, mavlink.MISSION_STATE_COMPLETE)


class StepBounds:
    """Which steps a run records: from `start_step` to `end_step` (not included), each known
    once a sample shows it (`start_of`, `keeps`). With `holds_newest`, the newest step is not
    recorded before a later one or the end has come: its record may yet be made again."""

    holds_newest = False

    def __init__(self) -> None:
        self.start_step: int | None = None
        self.end_step: int | None = None

    def start_of(self, sample: Mapping[str, float], step: int, dt_us: float) -> int | None:
        """The run's first step, if `sample` shows the run under way; else None."""
        raise NotImplementedError

    def keeps(self, sample: Mapping[str, float], step: int) -> bool:
        """Whether a sample at or after the start is one of the run's (it may show the end)."""
        raise NotImplementedError

    def end_at(self, end_step: int) -> None:
        self.end_step = end_step if self.end_step is None else min(self.end_step, end_step)

    def expected_steps(self, last_recorded: int | None) -> int:
        """The run's steps: to its end, or (a run ended early) to the newest recorded."""
        if self.start_step is None:
            return 0
        end = self.end_step if self.end_step is not None else (
            last_recorded + 1 if last_recorded is not None else self.start_step)
        return end - self.start_step


class MissionBounds(StepBounds):
    """Which steps are the mission's: from the arming step in AUTO to the step at which the
    autopilot reports the mission complete."""

    def __init__(self) -> None:
        super().__init__()
        # a start is only taken at or after the last step seen before our own arm command:
        # samples of an earlier mission may still be in flight
        self.earliest_start: int | None = None
        # steps from start to end by the mission's plan: the end when its first COMPLETE sample
        # was lost (a later one is what arrives)
        self.mission_steps: int | None = None
        self.last_active = -1  # the newest step seen with the mission running

    def start_of(self, sample: Mapping[str, float], step: int, dt_us: float) -> int | None:
        """The mission's first step, if `sample` shows our mission running; its own step may be
        later (the first sample lost): the mission time in every sample says where it began."""
        if self.earliest_start is None or step < self.earliest_start:
            return None
        if not (sample["armed"] and sample["mode"] == MODE_AUTO
                and sample["mission_state"] in _RUNNING):
            return None
        start = step - (round(sample["mission_time_s"] * 1e6 / dt_us) if dt_us else 0)
        return None if start < self.earliest_start else start

    def keeps(self, sample: Mapping[str, float], step: int) -> bool:
        """A running mission's sample is one of its steps; the complete mission's is its end."""
        if sample["mission_state"] != mavlink.MISSION_STATE_COMPLETE:
            self.last_active = max(self.last_active, step)
            return True
        self.complete_at(step)
        return False

    def complete_at(self, step: int) -> None:
        """A sample of the complete mission: the end is at it or, when that sample is not the
        first complete one (lost), where the plan puts the end, after every running one."""
        assert self.start_step is not None
        if self.mission_steps is not None:
            step = min(step, max(self.start_step + self.mission_steps, self.last_active + 1))
        self.end_at(step)


class FlightBounds(StepBounds):
    """Which steps are the flight's, as the onboard log holds them: from the first armed record
    to the first disarmed one after it, which it keeps. A disarmed vehicle rests on one step
    (its SITL paused: the record of that step repeats, docs/protocol.md "Lockstep") and arms on
    it, so the flight starts at the step it rested on, even when its first armed record is
    lost. A vehicle armed before it was first heard is recorded from its first record. A mode
    change or a disarm can come as the SITL sends its step's state again: the autopilot then
    computes that step again (`autopilot.lockstep_follow.classify`), and the log holds both
    records, read back as the later; so the newest step is held (`holds_newest`) until a later
    step or the end shows it will not be made again, and the later record is the one kept."""

    holds_newest = True

    def __init__(self) -> None:
        super().__init__()
        self.resting_step: int | None = None  # the newest step seen disarmed before the start

    def start_of(self, sample: Mapping[str, float], step: int, dt_us: float) -> int | None:
        if not sample["armed"]:
            self.resting_step = max(step, self.resting_step or 0)
            return None
        rested = self.resting_step
        return step if rested is None or rested > step else rested

    def keeps(self, sample: Mapping[str, float], step: int) -> bool:
        if not sample["armed"]:
            self.end_at(step + 1)
        return self.end_step is None or step < self.end_step
