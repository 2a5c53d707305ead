"""A latency histogram of bounded size: log-spaced bins 1 % wide from 1 us to 100 s, so that a
run of any length keeps the same memory and a percentile is good to 1 %."""

from __future__ import annotations

import math

LOW_S = 1e-6
RATIO = 1.01
_LOG_RATIO = math.log(RATIO)
BINS = math.ceil(math.log(100.0 / LOW_S) / _LOG_RATIO) + 1


class LatencyHistogram:
    def __init__(self) -> None:
        self.counts = [0] * BINS
        self.n = 0

    def add(self, seconds: float) -> None:
        i = 0 if seconds <= LOW_S else min(BINS - 1, int(math.log(seconds / LOW_S) / _LOG_RATIO))
        self.counts[i] += 1
        self.n += 1

    def percentile_s(self, q: float) -> float | None:
        """The q-th percentile (0..100): the upper edge of the bin it falls in; None if empty."""
        if self.n == 0:
            return None
        rank = max(1, math.ceil(q / 100.0 * self.n))
        seen = 0
        for i, count in enumerate(self.counts):
            seen += count
            if seen >= rank:
                return LOW_S * RATIO ** (i + 1)
        return LOW_S * RATIO ** BINS
