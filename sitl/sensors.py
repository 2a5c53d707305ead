"""The simulated sensors: the plant's true state at step k -> the samples the autopilot receives.

Models (figures from a `wire.sensor_profile.SensorProfile`; s = its noise_scale; n ~ N(0, 1)):
- AHRS: yaw = wrap(psi + heading_bias + s sigma_psi n), yaw rate = r + b_k + s sigma_r n, with
  the gyro bias a random walk advanced every step, b_{k+1} = b_k + q sqrt(dt) n: Var b grows as
  q^2 t whatever the AHRS rate.
- DVL: the velocity over ground in body FRD, nu_r + R(psi)^T V (V the current in NED), plus
  s sigma n per axis.
- Fix: the body origin's NED position plus s sigma n per axis; an outlier adds outlier_m in a
  uniformly random direction and reports the same sigma.
A sensor measures at the steps where its own clock ticks (`SampleClock`); a measurement is lost
with its dropout probability, none is made while the sensor is failed or (fixes) in an outage;
one measured at step k is delivered at step k + L, L = round(latency_s / dt) (`latency_steps`),
stamped with its valid time k dt. Randomness: one seeded numpy Generator per sensor, spawned from
the SITL's --seed apart from the current's stream; each sensor draws the same block whenever it
is due, delivered or not, so a fault on one sensor, or another noise scale, leaves every other
draw as in the clean run. The model functions are pure (the draws are passed in).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import NamedTuple

import numpy as np

from wire.codec import MavlinkMessage
from wire.errors import MessageError
from wire.geo import GeoOrigin
from wire.sensor_messages import dvl_message, fix_message, sensor_tick_message
from wire.sensor_profile import AhrsProfile, DvlProfile, FixProfile, SensorProfile
from wire.sensor_samples import DvlSample, HeadingSample, PositionFix
from wire.trig import cos_sin

SENSOR_STREAM = 15  # spawn key of the sensors' generators (the current draws from the seed's own)
_AHRS, _BIAS, _DVL, _FIX = range(4)


def wrap_rad(angle: float) -> float:
    """`angle` in (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def ahrs_sample(t_s: float, psi_rad: float, r_rad_s: float, gyro_bias_rad_s: float,
                p: AhrsProfile, scale: float, n_psi: float, n_r: float) -> HeadingSample:
    return HeadingSample(t_s, wrap_rad(psi_rad + p.heading_bias_rad
                                       + scale * p.heading_sigma_rad * n_psi),
                         r_rad_s + gyro_bias_rad_s + scale * p.yaw_rate_sigma_rad_s * n_r)


def gyro_bias_next(bias_rad_s: float, walk_rad_s_sqrt_s: float, dt_s: float, n: float) -> float:
    """One step of the bias random walk: its variance grows by walk^2 dt."""
    return bias_rad_s + walk_rad_s_sqrt_s * math.sqrt(dt_s) * n


def ground_velocity_body(psi_rad: float, u_r: float, v_r: float, vx_m_s: float,
                         vy_m_s: float) -> tuple[float, float]:
    """Velocity over ground in body FRD: nu_r + R(psi)^T [V_x, V_y]."""
    c, s = cos_sin(psi_rad)
    return u_r + c * vx_m_s + s * vy_m_s, v_r - s * vx_m_s + c * vy_m_s


def dvl_sample(t_s: float, x: tuple[float, ...], current: tuple[float, float], p: DvlProfile,
               scale: float, n_u: float, n_v: float) -> DvlSample:
    u_g, v_g = ground_velocity_body(x[2], x[3], x[4], current[0], current[1])
    return DvlSample(t_s, u_g + scale * p.sigma_u_m_s * n_u, v_g + scale * p.sigma_v_m_s * n_v)


def fix_sample(t_s: float, x: tuple[float, ...], p: FixProfile, scale: float, n_n: float,
               n_e: float, outlier: bool, direction_rad: float) -> PositionFix:
    sigma = scale * p.sigma_m
    off = p.outlier_m if outlier else 0.0
    c, s = cos_sin(direction_rad)
    return PositionFix(t_s, x[0] + sigma * n_n + off * c, x[1] + sigma * n_e + off * s, sigma)


class SampleClock(NamedTuple):
    """A sensor's clock on the step grid: its tick count at step k is floor(k dt f), f = num/den
    Hz and dt = dt_us microseconds, in integers (exact, whatever the floats)."""

    num: int
    den: int
    dt_us: int

    @staticmethod
    def of(rate_hz: float, dt_us: int) -> SampleClock:
        rate = Fraction(rate_hz).limit_denominator(10**6)
        return SampleClock(rate.numerator, rate.denominator, dt_us)

    def ticks(self, k: int) -> int:
        return (k * self.dt_us * self.num) // (self.den * 1_000_000)

    def due(self, k: int) -> bool:
        """Does the sensor measure at step k? At step 0, then once per tick: at most once a step,
        so a rate above 1/dt samples every step."""
        return k == 0 or self.ticks(k) != self.ticks(k - 1)

    def rate_hz(self) -> float:
        """The mean rate it holds: f, or 1/dt if f is faster than the step."""
        return min(self.num / self.den, 1e6 / self.dt_us)


def latency_steps(latency_s: float, dt_us: int) -> int:
    """A latency as the whole number of steps it is sent late."""
    return round(latency_s * 1e6 / dt_us)


class StepSamples(NamedTuple):
    """What is delivered at one step: the tick's AHRS sample, DVL samples and fixes (late ones
    from earlier steps among them, each with its own valid time)."""

    heading: HeadingSample | None
    dvl: tuple[DvlSample, ...]
    fixes: tuple[PositionFix, ...]


@dataclass(frozen=True)
class _Timing:
    ahrs: SampleClock | None
    dvl: SampleClock | None
    fix: SampleClock | None
    dvl_latency: int
    fix_latency: int


def _timing(profile: SensorProfile, dt_us: int) -> _Timing:
    def clock(p: AhrsProfile | DvlProfile | FixProfile | None) -> SampleClock | None:
        return None if p is None else SampleClock.of(p.rate_hz, dt_us)
    return _Timing(clock(profile.ahrs), clock(profile.dvl), clock(profile.fix),
                   0 if profile.dvl is None else latency_steps(profile.dvl.latency_s, dt_us),
                   0 if profile.fix is None else latency_steps(profile.fix.latency_s, dt_us))


class SensorSuite:
    """The sensors of one SITL: their profile, their clocks, the gyro bias, the samples in flight.

    `measure(k, ...)` is called once per step, in step order (the lockstep asks when it first
    sends step k, and resends what it got). `set_profile` is the runtime hook of the fault knobs.
    """

    def __init__(self, profile: SensorProfile, dt_us: int, seed: int,
                 origin: GeoOrigin | None = None) -> None:
        self.dt_us = dt_us
        self.dt_s = dt_us * 1e-6
        self.origin = GeoOrigin() if origin is None else origin
        streams = np.random.SeedSequence(seed, spawn_key=(SENSOR_STREAM,)).spawn(4)
        self._rng = [np.random.default_rng(s) for s in streams]
        self._profile = profile
        self._timing = _timing(profile, dt_us)
        self.gyro_bias_rad_s = 0.0 if profile.ahrs is None else profile.ahrs.gyro_bias_rad_s
        self._dvl_flight: list[tuple[int, DvlSample]] = []
        self._fix_flight: list[tuple[int, PositionFix]] = []
        self._next_k = 0
        self.fixes_unsendable = 0

    @property
    def profile(self) -> SensorProfile:
        return self._profile

    def set_profile(self, profile: SensorProfile) -> None:
        """Take a new profile from the next step measured on (samples in flight keep their
        delivery step). A changed ahrs.gyro_bias_rad_s steps the drifting bias by the change."""
        old = self._profile.ahrs
        if old is not None and profile.ahrs is not None:
            self.gyro_bias_rad_s += profile.ahrs.gyro_bias_rad_s - old.gyro_bias_rad_s
        elif profile.ahrs is not None:
            self.gyro_bias_rad_s = profile.ahrs.gyro_bias_rad_s
        self._profile = profile
        self._timing = _timing(profile, self.dt_us)

    def describe(self) -> str:
        """The rates and latencies on this step grid, for the SITL's start line."""
        t, p = self._timing, self._profile
        parts = []
        if t.ahrs is not None:
            parts.append(f"AHRS {t.ahrs.rate_hz():.4g} Hz")
        if t.dvl is not None:
            parts.append(f"DVL {t.dvl.rate_hz():.4g} Hz, {t.dvl_latency} steps late")
        if t.fix is not None:
            parts.append(f"fixes {t.fix.rate_hz():.4g} Hz, {t.fix_latency} steps late")
        return f"sensors {p.name} ({'; '.join(parts) or 'none'})"

    def measure(self, k: int, x: tuple[float, ...], current: tuple[float, float]) -> StepSamples:
        """Step k's measurements of state x under current (V_x, V_y), and what is due to go."""
        if k != self._next_k:
            raise ValueError(f"sensors measure each step once, in order: step {self._next_k} "
                             f"expected, got {k}")
        self._next_k = k + 1
        t_s = k * self.dt_us * 1e-6
        heading = self._ahrs(k, t_s, x)
        self._dvl(k, t_s, x, current)
        self._fix(k, t_s, x)
        return StepSamples(heading, _take(self._dvl_flight, k), _take(self._fix_flight, k))

    def messages(self, k: int, x: tuple[float, ...], current: tuple[float, float]
                 ) -> list[MavlinkMessage]:
        """Step k's messages: the DVL samples and fixes due, then the HIL_SENSOR tick, which
        closes the step (a receiver has the step's samples when its tick arrives)."""
        samples = self.measure(k, x, current)
        dvl, scale = self._profile.dvl, self._profile.noise_scale
        out: list[MavlinkMessage] = []
        if dvl is not None:
            out.extend(dvl_message(s, scale * dvl.sigma_u_m_s, scale * dvl.sigma_v_m_s)
                       for s in samples.dvl)
        for fix in samples.fixes:
            try:
                out.append(fix_message(fix, self.origin))
            except MessageError:  # off the globe (a state 10,000 km out): no fix to give
                self.fixes_unsendable += 1
        out.append(sensor_tick_message(k * self.dt_us, samples.heading))
        return out

    def _ahrs(self, k: int, t_s: float, x: tuple[float, ...]) -> HeadingSample | None:
        p, clock = self._profile.ahrs, self._timing.ahrs
        if p is None or clock is None:
            return None
        sample = None
        if clock.due(k):
            drop, n_psi, n_r = self._rng[_AHRS].random(), *self._rng[_AHRS].standard_normal(2)
            if not p.failed and drop >= p.dropout_probability:
                sample = ahrs_sample(t_s, x[2], x[5], self.gyro_bias_rad_s, p,
                                     self._profile.noise_scale, float(n_psi), float(n_r))
        self.gyro_bias_rad_s = gyro_bias_next(self.gyro_bias_rad_s,
                                              p.gyro_bias_walk_rad_s_sqrt_s, self.dt_s,
                                              float(self._rng[_BIAS].standard_normal()))
        return sample

    def _dvl(self, k: int, t_s: float, x: tuple[float, ...],
             current: tuple[float, float]) -> None:
        p, clock = self._profile.dvl, self._timing.dvl
        if p is None or clock is None or not clock.due(k):
            return
        rng = self._rng[_DVL]
        drop, n_u, n_v = rng.random(), *rng.standard_normal(2)
        if not p.failed and drop >= p.dropout_probability:
            self._dvl_flight.append((k + self._timing.dvl_latency, dvl_sample(
                t_s, x, current, p, self._profile.noise_scale, float(n_u), float(n_v))))

    def _fix(self, k: int, t_s: float, x: tuple[float, ...]) -> None:
        p, clock = self._profile.fix, self._timing.fix
        if p is None or clock is None or not clock.due(k):
            return
        rng = self._rng[_FIX]
        drop, out, direction = rng.random(3)
        n_n, n_e = rng.standard_normal(2)
        if p.failed or drop < p.dropout_probability or p.in_outage(t_s):
            return
        self._fix_flight.append((k + self._timing.fix_latency, fix_sample(
            t_s, x, p, self._profile.noise_scale, float(n_n), float(n_e),
            bool(out < p.outlier_probability), 2.0 * math.pi * float(direction))))


def _take(flight: list, k: int) -> tuple:
    """The samples in flight due at step k or before (in the order measured), removed from the
    list (a latency shortened at runtime may make a later one due first: none waits for another)."""
    if not flight:
        return ()
    due = tuple(sample for step, sample in flight if step <= k)
    if due:
        flight[:] = [(step, sample) for step, sample in flight if step > k]
    return due
