"""The sensor profile: what the vehicle's sensors are, how fast, how noisy, late and unreliable.

A profile (``wire/sensor_profiles/<name>.toml``, or a user's file) is read by both processes, as
the vehicle file is: the SITL's sensor models (`sitl.sensors`) draw from it, the autopilot's
navigation filter takes its noise figures from it. Sections, each optional (a sensor the vehicle
does not carry is left out): ``[ahrs]`` heading and yaw rate, ``[dvl]`` bottom-track velocity,
``[fix]`` position fixes (USBL or surface GNSS). Units are in the key names. Rates are in Hz, as
data sheets give them: the SITL samples a sensor at the steps where its own clock ticks
(`sitl.sensors.SampleClock`), so its mean rate is exactly `rate_hz` up to one a step. Latencies are
in s, sent a whole number of steps late: round(latency_s / dt). Sigmas are 1-sigma per axis.

Checked once, where the values are defined (``__post_init__``): so a profile changed while the
SITL runs (`dataclasses.replace`, the hook of the SITL's fault parameters) is checked as a file
is. Unknown keys are errors; every error names the file, the section and the key.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields, replace
from pathlib import Path
from typing import Any, ClassVar

from wire.errors import SensorProfileError
from wire.text_file import bundled_names, read_toml, resolve_bundled

PROFILE_DIR = Path(__file__).parent / "sensor_profiles"
MAX_RATE_HZ = 1000.0  # above any navigation sensor here; keeps the sample clock's integers small
MAX_LATENCY_S = 60.0
MAX_NOISE_SCALE = 1e3
MAX_GYRO_BIAS_RAD_S = 1.0
MAX_OUTAGE_END_S = 1e9


def _number(where: str, value: object, lo: float, hi: float, *, open_lo: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SensorProfileError(f"{where} must be a finite number, got {value!r}")
    if value < lo or value > hi or (open_lo and value == lo):
        low = "(" if open_lo else "["
        raise SensorProfileError(f"{where} = {value:g} outside {low}{lo:g}, {hi:g}]")


def _probability(where: str, value: object) -> None:
    _number(where, value, 0.0, 1.0)
    if value == 1.0:
        raise SensorProfileError(f"{where} = 1 means the sensor never works: say failed = true")


def _flag(where: str, value: object) -> None:
    if not isinstance(value, bool):
        raise SensorProfileError(f"{where} must be true or false, got {value!r}")


@dataclass(frozen=True)
class AhrsProfile:
    """AHRS/compass: heading (with a constant bias: a misalignment or a declination error) and a
    gyro yaw rate whose bias drifts as a random walk, b' = w, E[w(t) w(s)] = q^2 delta(t - s)
    with q = `gyro_bias_walk_rad_s_sqrt_s`: the bias's variance grows by q^2 per second. A new
    `gyro_bias_rad_s` while running steps the drifting bias by the difference (a bias step)."""

    SECTION: ClassVar[str] = "ahrs"
    rate_hz: float
    heading_sigma_rad: float
    yaw_rate_sigma_rad_s: float
    heading_bias_rad: float = 0.0
    gyro_bias_rad_s: float = 0.0
    gyro_bias_walk_rad_s_sqrt_s: float = 0.0
    dropout_probability: float = 0.0
    failed: bool = False

    def __post_init__(self) -> None:
        s = self.SECTION
        _number(f"{s}.rate_hz", self.rate_hz, 0.0, MAX_RATE_HZ, open_lo=True)
        _number(f"{s}.heading_sigma_rad", self.heading_sigma_rad, 0.0, math.pi)
        _number(f"{s}.yaw_rate_sigma_rad_s", self.yaw_rate_sigma_rad_s, 0.0, 10.0)
        _number(f"{s}.heading_bias_rad", self.heading_bias_rad, -math.pi, math.pi)
        _number(f"{s}.gyro_bias_rad_s", self.gyro_bias_rad_s, -MAX_GYRO_BIAS_RAD_S,
                MAX_GYRO_BIAS_RAD_S)
        _number(f"{s}.gyro_bias_walk_rad_s_sqrt_s", self.gyro_bias_walk_rad_s_sqrt_s, 0.0, 0.1)
        _probability(f"{s}.dropout_probability", self.dropout_probability)
        _flag(f"{s}.failed", self.failed)


@dataclass(frozen=True)
class DvlProfile:
    """DVL bottom track: body-frame velocity over ground, white noise per axis, a sample lost
    (no bottom lock) with `dropout_probability`. Sigmas > 0: the message carries the variance."""

    SECTION: ClassVar[str] = "dvl"
    rate_hz: float
    sigma_u_m_s: float
    sigma_v_m_s: float
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    failed: bool = False

    def __post_init__(self) -> None:
        s = self.SECTION
        _number(f"{s}.rate_hz", self.rate_hz, 0.0, MAX_RATE_HZ, open_lo=True)
        _number(f"{s}.sigma_u_m_s", self.sigma_u_m_s, 0.0, 10.0, open_lo=True)
        _number(f"{s}.sigma_v_m_s", self.sigma_v_m_s, 0.0, 10.0, open_lo=True)
        _number(f"{s}.latency_s", self.latency_s, 0.0, MAX_LATENCY_S)
        _probability(f"{s}.dropout_probability", self.dropout_probability)
        _flag(f"{s}.failed", self.failed)


@dataclass(frozen=True)
class FixProfile:
    """Position fixes of the body origin: white noise per axis, an outlier (with
    `outlier_probability`) displaced by `outlier_m` more in a uniformly random direction and
    reporting the same sigma, a fix lost with `dropout_probability`, none measured inside an
    outage [start_s, end_s) of simulated time, each sent `latency_s` after it is valid."""

    SECTION: ClassVar[str] = "fix"
    rate_hz: float
    sigma_m: float
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    outlier_probability: float = 0.0
    outlier_m: float = 0.0
    outages_s: tuple[tuple[float, float], ...] = ()
    failed: bool = False

    def __post_init__(self) -> None:
        s = self.SECTION
        _number(f"{s}.rate_hz", self.rate_hz, 0.0, MAX_RATE_HZ, open_lo=True)
        _number(f"{s}.sigma_m", self.sigma_m, 0.0, 1e4, open_lo=True)
        _number(f"{s}.latency_s", self.latency_s, 0.0, MAX_LATENCY_S)
        _probability(f"{s}.dropout_probability", self.dropout_probability)
        _probability(f"{s}.outlier_probability", self.outlier_probability)
        _number(f"{s}.outlier_m", self.outlier_m, 0.0, 1e5)
        _flag(f"{s}.failed", self.failed)
        if not isinstance(self.outages_s, tuple):
            raise SensorProfileError(f"{s}.outages_s must be a list of [start_s, end_s]")
        for i, outage in enumerate(self.outages_s):
            where = f"{s}.outages_s[{i}]"
            if not (isinstance(outage, tuple) and len(outage) == 2):
                raise SensorProfileError(f"{where} must be [start_s, end_s], got {outage!r}")
            _number(f"{where} start", outage[0], 0.0, MAX_OUTAGE_END_S)
            _number(f"{where} end", outage[1], 0.0, MAX_OUTAGE_END_S)
            if not outage[0] < outage[1]:
                raise SensorProfileError(f"{where} = [{outage[0]:g}, {outage[1]:g}] ends before "
                                         "it starts")

    def in_outage(self, t_s: float) -> bool:
        return any(start <= t_s < end for start, end in self.outages_s)


@dataclass(frozen=True)
class SensorProfile:
    """One vehicle's sensors; `noise_scale` multiplies every noise sigma (a runtime knob)."""

    name: str
    description: str
    ahrs: AhrsProfile | None = None
    dvl: DvlProfile | None = None
    fix: FixProfile | None = None
    noise_scale: float = 1.0
    source: str = "<built in code>"

    def __post_init__(self) -> None:
        _number("noise_scale", self.noise_scale, 0.0, MAX_NOISE_SCALE, open_lo=True)


_SECTIONS: dict[str, type[AhrsProfile] | type[DvlProfile] | type[FixProfile]] = {
    "ahrs": AhrsProfile, "dvl": DvlProfile, "fix": FixProfile}
_TOP_LEVEL = {"name", "description", "noise_scale"}


def bundled_profile_names() -> list[str]:
    return bundled_names(PROFILE_DIR)


def resolve_profile_path(name_or_path: str | Path) -> Path:
    """A bundled profile's name (``ropos-usbl``) or a path to the user's own file."""
    return resolve_bundled(name_or_path, PROFILE_DIR, SensorProfileError, "sensor profile")


def load_sensor_profile(name_or_path: str | Path) -> SensorProfile:
    path = resolve_profile_path(name_or_path)
    data = read_toml(path, SensorProfileError, "sensor profile")
    return profile_from_dict(data, source=str(path))


def profile_from_dict(data: dict[str, Any], source: str = "<dict>") -> SensorProfile:
    """Check every key and build the profile; errors name the source, the section and the key."""
    unknown = sorted(set(data) - set(_SECTIONS) - _TOP_LEVEL)
    if unknown:
        raise SensorProfileError(f"{source}: unknown key(s) {', '.join(unknown)} (known: "
                                 f"{', '.join(sorted(_TOP_LEVEL | set(_SECTIONS)))})")
    for key in ("name", "description"):
        if not isinstance(data.get(key), str):
            raise SensorProfileError(f"{source}: {key!r} must be a string"
                                     + ("" if key in data else " (missing)"))
    try:
        sections = {name: _section(cls, data[name]) for name, cls in _SECTIONS.items()
                    if name in data}
        return SensorProfile(data["name"], data["description"], **sections,
                             noise_scale=data.get("noise_scale", 1.0), source=source)
    except SensorProfileError as exc:
        raise SensorProfileError(f"{source}: {exc}") from None


def _section(cls: type[AhrsProfile] | type[DvlProfile] | type[FixProfile],
             table: object) -> AhrsProfile | DvlProfile | FixProfile:
    name = cls.SECTION
    if not isinstance(table, dict):
        raise SensorProfileError(f"[{name}] must be a table")
    known = {f.name: f for f in fields(cls)}
    extra = sorted(set(table) - set(known))
    if extra:
        raise SensorProfileError(f"unknown key(s) in [{name}]: {', '.join(extra)} (known: "
                                 f"{', '.join(known)})")
    required = [f.name for f in known.values() if f.default is MISSING]
    missing = [key for key in required if key not in table]
    if missing:
        raise SensorProfileError(f"missing key(s) in [{name}]: {', '.join(missing)}")
    values = dict(table)
    if "outages_s" in values:
        outages = values["outages_s"]
        if not isinstance(outages, list):
            raise SensorProfileError(f"{name}.outages_s must be a list of [start_s, end_s]")
        values["outages_s"] = tuple(tuple(o) if isinstance(o, list) else o for o in outages)
    return cls(**values)


def with_value(profile: SensorProfile, key: str, value: object) -> SensorProfile:
    """`profile` with one knob changed, named as in the file: ``noise_scale`` or
    ``section.key`` (``fix.failed``, ``ahrs.gyro_bias_rad_s``, ``fix.outages_s``). Checked as a
    file is; what a SITL fault parameter maps to (docs/sensors.md, "Faults while it runs")."""
    if key == "noise_scale":
        return replace(profile, noise_scale=value)
    section, _, field = key.partition(".")
    if section not in _SECTIONS or not field:
        raise SensorProfileError(f"{key!r} is no profile knob: noise_scale or one of "
                                 f"{', '.join(_SECTIONS)} then .key")
    table = getattr(profile, section)
    if table is None:
        raise SensorProfileError(f"{key}: profile {profile.name!r} has no [{section}]")
    if field not in {f.name for f in fields(table)}:
        raise SensorProfileError(f"{key}: no key {field!r} in [{section}]")
    if field == "outages_s" and isinstance(value, list):
        value = tuple(tuple(o) if isinstance(o, list) else o for o in value)
    return replace(profile, **{section: replace(table, **{field: value})})
