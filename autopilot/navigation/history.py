"""The filter run over time, with delayed samples fused at the time they were valid.

A position fix valid at t_s arrives about a second later; fused as if fresh it would pull the
estimate towards where the vehicle was, not where it is. So the filter keeps a short history,
one slot per control step: the prior (s, P) at that step, the samples valid then, and the force
commanded for the step after it. A sample valid at an earlier step goes into that step's slot,
and the filter runs again from there: fuse that slot's samples, predict with the force it
stored, fuse the next slot's, ... up to now. The result is the estimate the filter would have
had with the sample on time (tests/test_navigation_delay.py holds it to 1e-9). Within a slot the
samples are fused in one fixed order (kind, then time, then value), so the order they arrived in
does not matter. The history spans `NavTuning.history_s`; an older sample is not fused and is
counted (`stale`), as is one stamped after the newest step (`future`).

Gated samples are counted per kind by their latest verdict: a sample fused again after a
rollback is gated again against the new prior, and its count follows that verdict.
"""

from __future__ import annotations

import bisect
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from autopilot.navigation.ekf import chi2_quantile, predict, update
from autopilot.navigation.measurements import KINDS, kind_of, measurement
from autopilot.navigation.tuning import NavTuning, process_noise
from wire.dynamics import PlantConsts
from wire.sensor_samples import SensorSample


@dataclass
class _Slot:
    t_s: float
    s_prior: np.ndarray
    P_prior: np.ndarray
    samples: list[SensorSample] = field(default_factory=list)
    f: np.ndarray = field(default_factory=lambda: np.zeros(2))  # force until the next slot
    s_post: np.ndarray | None = None
    P_post: np.ndarray | None = None
    rejected: Counter[str] = field(default_factory=Counter)


def _fuse_order(sample: SensorSample) -> tuple[int, tuple[float, ...]]:
    return KINDS.index(kind_of(sample)), tuple(sample)


class NavFilter:
    """The EKF over a sliding history of control steps (see the module's docstring)."""

    def __init__(self, consts: PlantConsts, tuning: NavTuning) -> None:
        self.consts = consts
        self._Q: dict[float, np.ndarray] = {}  # Q per step length, for the tuning in force
        self.tuning = tuning
        self._slots: list[_Slot] = []
        self._rejected: Counter[str] = Counter()
        self.taken: Counter[str] = Counter()  # samples placed in the history, per kind
        self.stale = 0
        self.future = 0
        self.rollbacks = 0
        self.last_nis: dict[str, float] = {}  # per kind, of the newest sample fused
        self.last_refused: dict[str, bool] = {}  # per kind: the newest sample was refused

    @property
    def tuning(self) -> NavTuning:
        return self._tuning

    @tuning.setter
    def tuning(self, tuning: NavTuning) -> None:
        """A new tuning (the DVL's sigma as its messages say it), from the next fusion on."""
        self._tuning = tuning
        self._gate = {2: chi2_quantile(2, tuning.gate_probability)}
        self._Q = {}

    @property
    def started(self) -> bool:
        return bool(self._slots)

    def start(
        self, t_s: float, s: np.ndarray, P: np.ndarray, samples: Iterable[SensorSample] = (),
    ) -> None:
        """Begin at t_s from the prior (s, P) and fuse `samples`, forgetting any history."""
        self._slots = [_Slot(float(t_s), np.array(s, dtype=float), np.array(P, dtype=float))]
        self._rerun_from(self._take(samples))

    def tick(self, t_s: float, samples: Iterable[SensorSample], f_prev: np.ndarray) -> None:
        """Step to t_s under f_prev (the force commanded since the last step), then fuse the
        samples that came with this step, each at the step it is valid at."""
        if not self._slots:
            raise RuntimeError("NavFilter.tick before start")
        last = self._slots[-1]
        if not t_s > last.t_s:
            raise ValueError(f"NavFilter.tick at t = {t_s} s, not after {last.t_s} s")
        last.f = np.array(f_prev, dtype=float)
        s, P = self._predicted(last, t_s)
        self._slots.append(_Slot(float(t_s), s, P))
        self._trim()
        self.add(samples)

    def add(self, samples: Iterable[SensorSample]) -> None:
        """Fuse samples at their steps, without a new step (they came with a repeated tick)."""
        if not self._slots:
            raise RuntimeError("NavFilter.add before start")
        earliest = self._take(samples)
        if earliest < len(self._slots) - 1:
            self.rollbacks += 1
        self._rerun_from(earliest)

    def _take(self, samples: Iterable[SensorSample]) -> int:
        """Each sample into the slot of its time; the earliest slot that took one."""
        earliest = len(self._slots) - 1
        for sample in samples:
            index = self._slot_index(sample.t_s)
            if index is None:
                continue
            self._slots[index].samples.append(sample)
            self.taken[kind_of(sample)] += 1
            earliest = min(earliest, index)
        return earliest

    def estimate(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(s, P, t_s) now: the newest step's posterior (copies)."""
        last = self._slots[-1]
        assert last.s_post is not None and last.P_post is not None
        return last.s_post.copy(), last.P_post.copy(), last.t_s

    def rejected(self) -> Counter[str]:
        """Samples refused by the gate, per kind (the latest verdict of those still in the
        history, plus those that left it)."""
        return +self._rejected

    def _predicted(self, slot: _Slot, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        assert slot.s_post is not None and slot.P_post is not None
        dt_s = t_s - slot.t_s
        Q = self._Q.get(dt_s)
        if Q is None:
            Q = self._Q[dt_s] = process_noise(self.tuning, dt_s)
        return predict(slot.s_post, slot.P_post, slot.f, dt_s, self.consts, Q)

    def _slot_index(self, t_s: float) -> int | None:
        """The slot nearest t_s, or None (counted) if t_s is outside the history."""
        times = [slot.t_s for slot in self._slots]
        half_step = 0.5 * (times[-1] - times[-2]) if len(times) > 1 else 0.0
        if t_s > times[-1] + half_step:
            self.future += 1
            return None
        if t_s < times[0] - half_step:
            self.stale += 1
            return None
        i = bisect.bisect_left(times, t_s)
        if i == len(times) or (i > 0 and t_s - times[i - 1] <= times[i] - t_s):
            i -= 1
        return i

    def _rerun_from(self, index: int) -> None:
        for i in range(index, len(self._slots)):
            slot = self._slots[i]
            if i > index:
                slot.s_prior, slot.P_prior = self._predicted(self._slots[i - 1], slot.t_s)
            s, P = slot.s_prior, slot.P_prior
            self._rejected.subtract(slot.rejected)
            slot.rejected = Counter()
            for sample in sorted(slot.samples, key=_fuse_order):
                m = measurement(sample, s, self.tuning)
                result = update(s, P, m, self.gate_for(len(m.innovation)))
                s, P = result.s, result.P
                self.last_nis[m.kind], self.last_refused[m.kind] = result.nis, not result.accepted
                if not result.accepted:
                    slot.rejected[m.kind] += 1
            slot.s_post, slot.P_post = s, P
            self._rejected.update(slot.rejected)

    def gate_for(self, dof: int) -> float:
        """The gate's NIS bound for a sample of `dof` components."""
        if dof not in self._gate:
            self._gate[dof] = chi2_quantile(dof, self.tuning.gate_probability)
        return self._gate[dof]

    def _trim(self) -> None:
        horizon = self._slots[-1].t_s - self.tuning.history_s
        drop = 0
        while drop < len(self._slots) - 1 and self._slots[drop].t_s < horizon:
            drop += 1
        if drop:
            del self._slots[:drop]
