"""The autopilot's navigation, sans-IO: the SITL's sensor messages in, the step's observation
(the filter's estimate) out, and what the ground stations are told of it.

With sensors the SITL's lockstep tick is HIL_SENSOR (one per step k, time_usec = k dt, with the
AHRS sample when it measured); the DVL's ODOMETRY and the fixes' GPS_INPUT come beside it
(`wire.sensor_messages`). Those are kept until the next tick, which steps the filter to the
tick's time under the force the node commanded for the step before (`commanded`) and fuses them
each at the time it is valid (`autopilot.navigation.history`): a sample that came after its
step's tick, or a fix a second late, is fused as old, not as fresh. A repeated tick (the node's
answer was lost; or the SITL waits, disarmed) gets the same observation again, without a new
filter step; a tick earlier than the last is a restarted SITL: the filter starts again.

The filter starts at the first tick from the vehicle file's start position, at rest in still
water, with the first heading's yaw if the tick has one, and the tuning's start sigmas: the
first fix then pulls the position in. The DVL's sigma is the one its messages carry (the larger
of the two axes: the filter takes one for both), the fixes carry their own.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from autopilot.navigation.health import NavWatch, position_sd_m
from autopilot.navigation.history import NavFilter
from autopilot.navigation.measurements import wrap_pi
from autopilot.navigation.model import PSI, R, U, V, X, Y
from autopilot.navigation.tuning import NavTuning, start_covariance, start_state
from wire.codec import MavlinkMessage
from wire.dynamics import plant_constants
from wire.errors import MessageError
from wire.geo import GeoOrigin
from wire.messages import Observation
from wire.sensor_messages import decode_dvl, decode_fix, decode_sensor_tick, is_dvl_odometry
from wire.sensor_samples import HeadingSample, SensorSample
from wire.vehicle import Vehicle


class NavReport(NamedTuple):
    """The estimate at one step, as the streams report it."""

    time_usec: int
    s: np.ndarray  # the filter's state (autopilot.navigation.model's layout)
    P: np.ndarray
    position_sd_m: float
    ratios: dict[str, float]  # per sensor kind: the last NIS over its gate (> 1: refused)
    fix_refused: bool  # the last fix was refused by the gate
    good: bool | None  # the failsafe's verdict (None: not yet good once)
    rejected: dict[str, int]


def is_sensor_message(msg: MavlinkMessage) -> bool:
    """One of the SITL's sensor messages (HIL_SENSOR, a DVL's ODOMETRY, GPS_INPUT)."""
    kind = msg.get_type()
    return kind in ("HIL_SENSOR", "GPS_INPUT") or is_dvl_odometry(msg)


class Navigation:
    """The filter fed from the SITL's sensor messages (see the module's docstring)."""

    def __init__(self, model: Vehicle, origin: GeoOrigin, tuning: NavTuning | None = None
                 ) -> None:
        self._model, self._origin = model, origin
        self.filter = NavFilter(plant_constants(model), NavTuning() if tuning is None else tuning)
        self.watch = NavWatch()
        self._waiting: list[SensorSample] = []
        self._f = np.zeros(2)
        self._last: Observation | None = None

    @property
    def active(self) -> bool:
        """The SITL sends sensors (the filter runs), not its exact state."""
        return self.filter.started

    def retune(self, tuning: NavTuning) -> None:
        """A new tuning (the sensor profile's figures), from the next fusion on."""
        self.filter.tuning = tuning

    def commanded(self, f: np.ndarray) -> None:
        """The force [N, N m] commanded for the step just answered: the plant applies it until
        the next step."""
        self._f = np.array(f, dtype=float)

    def take(self, msg: MavlinkMessage, dt_us: int) -> Observation | None:
        """A sensor message: the step's observation for a new HIL_SENSOR tick, else None (the
        sample kept for the next tick). MessageError for one that is not of its form."""
        if msg.get_type() == "GPS_INPUT":
            self._waiting.append(decode_fix(msg, self._origin))
            return None
        if is_dvl_odometry(msg):
            reading = decode_dvl(msg)
            sigma = max(reading.sigma_u_m_s, reading.sigma_v_m_s)
            if sigma != self.filter.tuning.sigma_dvl_m_s:
                self.filter.tuning = replace(self.filter.tuning, sigma_dvl_m_s=sigma)
            self._waiting.append(reading.sample)
            return None
        return self._tick(msg, dt_us)

    def _tick(self, msg: MavlinkMessage, dt_us: int) -> Observation:
        tick = decode_sensor_tick(msg)
        step, rest = divmod(tick.time_usec, dt_us)
        if rest:
            raise MessageError(f"HIL_SENSOR time_usec {tick.time_usec} is not a multiple of "
                               f"{dt_us}")
        samples = self._waiting + ([] if tick.heading is None else [tick.heading])
        self._waiting = []
        t_s = tick.time_usec * 1e-6
        last = self._last
        if last is None or tick.time_usec < last.time_usec:  # the first, or a restarted SITL
            self._start(t_s, samples)
        elif tick.time_usec == last.time_usec:
            self.filter.add(samples)
        else:
            self.filter.tick(t_s, samples, self._f)
        s = self.filter.estimate()[0]
        self._last = Observation(step=step, time_usec=tick.time_usec,
                                 eta=np.array([s[X], s[Y], wrap_pi(float(s[PSI]))]),
                                 nu_r=np.array([s[U], s[V], s[R]]))
        return self._last

    def _start(self, t_s: float, samples: list[SensorSample]) -> None:
        eta = self._model.start_eta.copy()
        headings = [x for x in samples if isinstance(x, HeadingSample)]
        if headings:
            eta[2] = headings[-1].yaw_rad
        self.filter = NavFilter(self.filter.consts, self.filter.tuning)
        self.watch.reset()
        self.filter.start(t_s, start_state(eta), start_covariance(self.filter.tuning), samples)

    def report(self) -> NavReport | None:
        """The estimate now, for the streams; None before the first sensor tick."""
        if self._last is None:
            return None
        s, P, _ = self.filter.estimate()
        nis = self.filter.last_nis
        ratios = {kind: value / self.filter.gate_for(2) for kind, value in nis.items()}
        return NavReport(self._last.time_usec, s, P, position_sd_m(P), ratios,
                         self.filter.last_refused.get("fix", False), self.watch.good,
                         dict(self.filter.rejected()))

    def position_sd_m(self) -> float:
        return position_sd_m(self.filter.estimate()[1]) if self.active else math.inf
