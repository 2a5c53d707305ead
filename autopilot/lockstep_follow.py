"""The autopilot's side of the lockstep with the SITL, sans-IO: what an observation is to the
control loop, and when the SITL's silence means it is lost.

The command for step k is computed once: a repeated observation of step k (its answer was lost)
gets the same command again, and the integral state moves on only when step k+1 is observed. An
older step is a late duplicate, already answered; any other step means the SITL restarted.
The SITL is lost after FS_SITL_TMO of silence, longer by 1/speed for a SITL slower than real
time, never shorter for a faster one (a scheduling hiccup of this process must not trip it).
Time is passed in (wall-clock seconds); nothing here reads a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, auto

from autopilot.tracking import IntegralState
from wire.codec import MavlinkMessage


class Step(Enum):
    COMPUTE = auto()  # nothing answered yet, or the same step after a change: compute it
    NEXT = auto()  # the step after the one answered: the integral state moves on, then compute
    REPEAT = auto()  # the step answered, armed then and now: its answer was lost, send it again
    LATE = auto()  # an older step: already answered
    JUMP = auto()  # any other step: the SITL restarted


@dataclass(frozen=True)
class Answer:
    """The command computed for one step, and the integral state the next step starts from."""

    step: int
    armed: bool
    actuator: MavlinkMessage
    next_state: IntegralState


def classify(last: Answer | None, step: int, armed: bool) -> Step:
    if last is None:
        return Step.COMPUTE
    if step == last.step:
        return Step.REPEAT if last.armed and armed else Step.COMPUTE
    if step == last.step + 1:
        return Step.NEXT
    if 0 < step < last.step:
        return Step.LATE
    return Step.JUMP


def unwrapped(previous: float | None, psi: float) -> float:
    """psi continued from `previous` by the shorter turn (the telemetry's continuous yaw)."""
    if previous is None:
        return psi
    return previous + (psi - previous + math.pi) % (2 * math.pi) - math.pi


class SitlWatch:
    """When the SITL was last heard, how fast it runs, and whether it is lost."""

    def __init__(self) -> None:
        self.speed = 1.0  # the SITL's announced pace (SIM_SPEED)
        self.heard_s: float | None = None
        self.lost = False

    def set_speed(self, speed: float) -> None:
        if not (math.isfinite(speed) and speed >= 0):
            raise ValueError(f"SITL speed must be >= 0, got {speed}")
        self.speed = speed

    def timeout_s(self, fs_timeout_s: float) -> float:
        """Wall seconds of silence that mean the SITL is lost."""
        return fs_timeout_s / (self.speed if 0 < self.speed < 1 else 1.0)

    def deadline_s(self, fs_timeout_s: float) -> float:
        if self.lost or self.heard_s is None:
            return math.inf
        return self.heard_s + self.timeout_s(fs_timeout_s)

    def heard(self, now_s: float) -> bool:
        """The SITL spoke; True if it had been lost (it is back)."""
        back, self.lost, self.heard_s = self.lost, False, now_s
        return back

    def check(self, now_s: float, fs_timeout_s: float) -> float | None:
        """How long the SITL has been silent, if that has just made it lost; else None."""
        if now_s < self.deadline_s(fs_timeout_s):
            return None
        self.lost = True
        assert self.heard_s is not None
        return now_s - self.heard_s
