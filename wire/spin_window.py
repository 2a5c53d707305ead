"""How long a process in lockstep polls for its peer's answer before it sleeps (sans-IO).

Two processes in lockstep wake each other every step. Waking a sleeping process costs from tens
of microseconds (an idle Xeon VM) to several hundred (an AMD EPYC VM), so a process whose answer
is due soon polls for it instead (`wire.links.spin_for`). A fixed window is right on one machine
only: too short where the peer takes longer than it to answer, and the process sleeps anyway;
too long where nothing is coming. `SpinWindow` measures the answer times (request sent to answer
read, in seconds) and polls for a little more than their recent 90th percentile, so that nine
answers in ten are caught while polling, up to `cap_s`; when even the 90th percentile is beyond
the cap (a paced lockstep, or a peer that is not answering), it does not poll at all.
"""

from __future__ import annotations

import math

SAMPLES = 32  # the answer times the window is taken from (about a second at 30 ms a step)
QUANTILE = 0.9
MARGIN = 1.5  # the window over that quantile: an answer a little later than usual is caught too


class SpinWindow:
    """The polling window, from the answer times seen. `start_s` is used until SAMPLES answers
    have been seen."""

    def __init__(self, start_s: float, cap_s: float) -> None:
        if not 0.0 <= start_s <= cap_s:
            raise ValueError(f"SpinWindow: need 0 <= start_s <= cap_s, got {start_s}, {cap_s}")
        self.cap_s = cap_s
        self.window_s = start_s
        self._times: list[float] = []
        self._sent_s = -math.inf

    def sent(self, now_s: float) -> None:
        """A request went out: its answer is now awaited."""
        self._sent_s = now_s

    def answered(self, now_s: float) -> None:
        """The answer to the last request was read."""
        waited = now_s - self._sent_s
        self._sent_s = -math.inf  # one answer per request
        if not math.isfinite(waited) or waited < 0.0:
            return
        self._times.append(waited)
        if len(self._times) == SAMPLES:
            ranked = sorted(self._times)
            due = MARGIN * ranked[min(SAMPLES - 1, math.ceil(QUANTILE * SAMPLES) - 1)]
            self.window_s = due if due <= self.cap_s else 0.0
            self._times.clear()

    def awaiting(self, now_s: float) -> float:
        """How long to poll now: the window while an answer is awaited and due, else 0."""
        if self._sent_s == -math.inf:
            return 0.0
        return max(0.0, min(self.window_s, self._sent_s + self.window_s - now_s))
