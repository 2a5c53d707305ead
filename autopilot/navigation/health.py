"""Whether the estimate is good enough to steer by, and the failsafe's verdicts over time.

The measure is the horizontal position's 1-sigma along its worst direction, the square root of
the largest eigenvalue of P's (x, y) block: it grows while the filter coasts (no fix, dead
reckoning on the model, the DVL and the heading) and falls at each fix fused. The bound is the
parameter NAV_POS_SD_MAX. The watch reports transitions only: good -> bad once (the failsafe's
reaction, NAV_FS_ACTION, is the commander's), bad -> good once (said). Before the estimate has
first been good (the start, before the first fix) nothing is reported: the failsafe is for an
estimate that is no longer good enough, and a vehicle waiting for its first fix is not that.
"""

from __future__ import annotations

import enum
import math

import numpy as np


def position_sd_m(P: np.ndarray) -> float:
    """The horizontal position's 1-sigma along its worst direction (m)."""
    a, b, c = float(P[0, 0]), float(P[0, 1]), float(P[1, 1])
    return math.sqrt(max(0.5 * (a + c) + math.hypot(0.5 * (a - c), b), 0.0))


class Verdict(enum.Enum):
    BAD = "bad"  # was good, now over the bound
    GOOD_AGAIN = "good again"


class NavWatch:
    """good / bad of the estimate over time; `check` returns a transition or None."""

    def __init__(self) -> None:
        self.good: bool | None = None  # None: not yet good once

    def check(self, sd_m: float, bound_m: float) -> Verdict | None:
        now_good = sd_m <= bound_m
        if self.good is None:
            if now_good:
                self.good = True
            return None
        if self.good and not now_good:
            self.good = False
            return Verdict.BAD
        if not self.good and now_good:
            self.good = True
            return Verdict.GOOD_AGAIN
        return None

    def reset(self) -> None:
        self.good = None
