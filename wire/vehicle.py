"""The vehicle file: one vehicle's 3-DOF model and its controller settings, loaded and checked once.

A vehicle file (``wire/vehicles/<name>.toml``) holds the inertia matrix M (rigid body plus added
mass, at the body origin O), the linear damping matrix D, the actuator limits and the start pose
(the physical ``Vehicle``, what the plant needs), and in ``[control]`` the hand-point distance l
and scaling factor s_f of the seed paper (``ControlSettings``, the defaults of the autopilot's
parameters CTRL_HAND_L and CTRL_SF), and optionally in ``[thrusters]`` the thrusters' lag, rate
limit and deadband (``ThrusterSpec``; absent: ideal thrusters). The structure of M and D is the
seed's eq. (3): port-starboard symmetric, so surge is decoupled from sway and yaw. A value the
autopilot's parameter table (or the SITL's SIM_* table) would refuse is refused here, by the same
ranges and the same check.

Frames: body FRD at O, NED inertial, yaw psi from north, clockwise seen from above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wire.errors import VehicleFileError
from wire.text_file import bundled_names, read_toml, resolve_bundled

VEHICLE_DIR = Path(__file__).parent / "vehicles"

# Actuation: a surge force and a yaw moment at O, no sway force (b22 = 0): columns of B act on
# f = [T_u, T_r]. This is what makes the vehicle underactuated.
B_UNDERACTUATED = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])


@dataclass(frozen=True)
class ControlKey:
    """A ``[control]`` key: the autopilot parameter it is the default of, and that one's range."""

    key: str
    param: str
    min: float
    max: float
    unit: str
    description: str


HAND_POINT_L = ControlKey("hand_point_l_m", "CTRL_HAND_L", 1e-3, 100.0, "m",
                          "hand-point distance l ahead of the body origin")
SCALING_S_F = ControlKey("s_f", "CTRL_SF", 1e-9, 1e6, "", "scaling factor s_f of eq. (43)")
CONTROL_KEYS = (HAND_POINT_L, SCALING_S_F)


def hand_point_problem(l_m: float, m22: float, m23: float) -> str | None:
    """Why hand point l cannot be used with this model (None if it can): it must lie ahead of
    the pivot point x = m23/m22, or the linearisation of eqs. (12)/(41) is singular."""
    lever = l_m - m23 / m22  # l + Y23
    if lever > 0.0:
        return None
    return (f"hand point l = {l_m:g} m lies at or behind the pivot point (l + Y23 = {lever:.4g} m):"
            " the linearisation is singular")


@dataclass(frozen=True)
class ControlSettings:
    """The ``[control]`` section: defaults of the autopilot's CTRL_HAND_L and CTRL_SF."""

    hand_point_l_m: float
    s_f: float


THRUSTER_TAU_MAX_S = 60.0  # a lag time constant's range, [0, this]: the SIM_THR_TAU_* range
THRUSTER_RATE_MAX = 1e9  # a rate limit's range per s, [0, this]: the SIM_THR_RATE_* range


@dataclass(frozen=True)
class ThrusterSpec:
    """The optional ``[thrusters]`` table: each channel's lag time constant, rate limit and
    deadband (0 = none; absent, every one is 0: ideal thrusters, the seed's). What they mean:
    `sitl.thrusters`; the SIM_THR_* parameters take them as defaults (`wire.sim_params`)."""

    surge_time_constant_s: float = 0.0
    yaw_time_constant_s: float = 0.0
    surge_rate_N_s: float = 0.0
    yaw_rate_Nm_s: float = 0.0
    surge_deadband_N: float = 0.0
    yaw_deadband_Nm: float = 0.0

    def channel(self, index: int) -> tuple[float, float, float]:
        """(time constant s, rate limit per s, deadband) of channel 0 (surge) or 1 (yaw)."""
        return tuple(getattr(self, key) for key in THRUSTER_KEYS[index])  # type: ignore[return-value]


THRUSTER_KEYS = (("surge_time_constant_s", "surge_rate_N_s", "surge_deadband_N"),
                 ("yaw_time_constant_s", "yaw_rate_Nm_s", "yaw_deadband_Nm"))
"""The ``[thrusters]`` keys of each channel: time constant, rate limit, deadband."""


IDEAL_THRUSTERS = ThrusterSpec()


@dataclass(frozen=True)
class Vehicle:
    """One vehicle. Mass in kg, kg m, kg m^2; damping in kg/s, kg m/s, kg m^2/s; limits N, N m."""

    name: str
    description: str
    m11: float
    m22: float
    m23: float
    m33: float
    d11: float
    d22: float
    d23: float
    d32: float
    d33: float
    max_surge_force_N: float
    max_yaw_moment_Nm: float
    start_x_m: float
    start_y_m: float
    start_psi_rad: float
    source: str = "<built in code>"
    thrusters: ThrusterSpec = IDEAL_THRUSTERS

    @property
    def M(self) -> np.ndarray:
        """Inertia matrix including added mass, seed eq. (3)."""
        return np.array(
            [[self.m11, 0.0, 0.0], [0.0, self.m22, self.m23], [0.0, self.m23, self.m33]]
        )

    @property
    def D(self) -> np.ndarray:
        """Linear damping matrix, seed eq. (3)."""
        return np.array(
            [[self.d11, 0.0, 0.0], [0.0, self.d22, self.d23], [0.0, self.d32, self.d33]]
        )

    @property
    def B(self) -> np.ndarray:
        return B_UNDERACTUATED

    @property
    def limits(self) -> np.ndarray:
        """[max |T_u| in N, max |T_r| in N m]."""
        return np.array([self.max_surge_force_N, self.max_yaw_moment_Nm])

    def top_speed_m_s(self, surge_force_N: float) -> float:
        """The steady surge speed at `surge_force_N`: T / d11 (linear damping; no limit when
        d11 = 0)."""
        return surge_force_N / self.d11 if self.d11 > 0 else math.inf

    @property
    def start_eta(self) -> np.ndarray:
        return np.array([self.start_x_m, self.start_y_m, self.start_psi_rad])


# section -> {key in file: field name}
_SCHEMA: dict[str, dict[str, str]] = {
    "mass": {"m11": "m11", "m22": "m22", "m23": "m23", "m33": "m33"},
    "damping": {"d11": "d11", "d22": "d22", "d23": "d23", "d32": "d32", "d33": "d33"},
    "actuators": {
        "max_surge_force_N": "max_surge_force_N",
        "max_yaw_moment_Nm": "max_yaw_moment_Nm",
    },
    "control": {c.key: c.key for c in CONTROL_KEYS},
    "start": {"x_m": "start_x_m", "y_m": "start_y_m", "psi_rad": "start_psi_rad"},
}
_TOP_LEVEL = {"name", "description"}
_THRUSTERS = "thrusters"  # the one optional section: absent, ideal thrusters
# m32 may be written out (tables often list it); M must be symmetric, so it has to equal m23.
_OPTIONAL: dict[str, set[str]] = {"mass": {"m32"}}


def resolve_vehicle_path(name_or_path: str | Path) -> Path:
    """A bundled vehicle's name (``ropos``) or a path to the user's own file."""
    return resolve_bundled(name_or_path, VEHICLE_DIR, VehicleFileError, "vehicle")


def bundled_vehicle_names() -> list[str]:
    return bundled_names(VEHICLE_DIR)


@dataclass(frozen=True)
class VehicleFile:
    """A loaded vehicle file: the physical model and the controller settings."""

    model: Vehicle
    control: ControlSettings


def load_vehicle(name_or_path: str | Path) -> Vehicle:
    """The physical model of a vehicle file (the whole file is checked)."""
    return load_vehicle_file(name_or_path).model


def load_vehicle_file(name_or_path: str | Path) -> VehicleFile:
    path = resolve_vehicle_path(name_or_path)
    data = read_toml(path, VehicleFileError, "vehicle file")
    return vehicle_from_dict(data, source=str(path))


def vehicle_from_dict(data: dict[str, Any], source: str = "<dict>") -> VehicleFile:
    """Check every key, then build and validate the Vehicle; errors name the source and key."""
    unknown = sorted(set(data) - set(_SCHEMA) - _TOP_LEVEL - {_THRUSTERS})
    if unknown:
        raise VehicleFileError(f"{source}: unknown key(s) {', '.join(unknown)}")
    fields: dict[str, Any] = {}
    for key in sorted(_TOP_LEVEL):
        if key not in data:
            raise VehicleFileError(f"{source}: missing key {key!r}")
        if not isinstance(data[key], str):
            raise VehicleFileError(f"{source}: {key!r} must be a string")
        fields[key] = data[key]
    for section, keys in _SCHEMA.items():
        table = data.get(section)
        if table is None:
            raise VehicleFileError(f"{source}: missing section [{section}]")
        if not isinstance(table, dict):
            raise VehicleFileError(f"{source}: [{section}] must be a table")
        optional = _OPTIONAL.get(section, set())
        extra = sorted(set(table) - set(keys) - optional)
        if extra:
            raise VehicleFileError(
                f"{source}: unknown key(s) in [{section}]: {', '.join(extra)}"
            )
        for key, field_name in keys.items():
            if key not in table:
                raise VehicleFileError(f"{source}: missing key {section}.{key}")
            value = table[key]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise VehicleFileError(
                    f"{source}: {section}.{key} must be a number, got {value!r}"
                )
            if not math.isfinite(value):
                raise VehicleFileError(f"{source}: {section}.{key} must be finite, got {value}")
            fields[field_name] = float(value)
    mass = data["mass"]
    if "m32" in mass:
        m32 = mass["m32"]
        if isinstance(m32, bool) or not isinstance(m32, int | float):
            raise VehicleFileError(f"{source}: mass.m32 must be a number, got {m32!r}")
        if float(m32) != fields["m23"]:
            raise VehicleFileError(
                f"{source}: [mass] M is not symmetric: m32 = {m32} but m23 = {fields['m23']}"
            )
    control = ControlSettings(**{c.key: fields.pop(c.key) for c in CONTROL_KEYS})
    thrusters = _thrusters(data.get(_THRUSTERS), source)
    vehicle = Vehicle(**fields, source=source, thrusters=thrusters)
    validate_vehicle(vehicle)
    validate_control(control, vehicle)
    return VehicleFile(vehicle, control)


def _thrusters(table: Any, source: str) -> ThrusterSpec:
    """The ``[thrusters]`` table (None: ideal); every key optional, none unknown."""
    if table is None:
        return IDEAL_THRUSTERS
    if not isinstance(table, dict):
        raise VehicleFileError(f"{source}: [{_THRUSTERS}] must be a table")
    known = ThrusterSpec.__dataclass_fields__
    extra = sorted(set(table) - set(known))
    if extra:
        raise VehicleFileError(f"{source}: unknown key(s) in [{_THRUSTERS}]: {', '.join(extra)} "
                               f"(known: {', '.join(known)})")
    for key, value in table.items():
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise VehicleFileError(
                f"{source}: {_THRUSTERS}.{key} must be a finite number, got {value!r}")
    return ThrusterSpec(**{key: float(value) for key, value in table.items()})


def _check_thrusters(vehicle: Vehicle) -> None:
    """Each value within the range of the SIM_THR_* parameter it is the default of."""
    t = vehicle.thrusters
    for index, limit in enumerate(vehicle.limits.tolist()):
        for key, value, top in zip(THRUSTER_KEYS[index], t.channel(index),
                                   (THRUSTER_TAU_MAX_S, THRUSTER_RATE_MAX, limit), strict=True):
            if not 0.0 <= value <= top:
                raise VehicleFileError(f"{vehicle.source}: {_THRUSTERS}.{key} = {value:g} "
                                       f"outside [0, {top:g}]")


def validate_vehicle(vehicle: Vehicle) -> None:
    """Physical checks: M symmetric positive definite, D dissipative, limits positive."""
    src = vehicle.source
    eig_m = np.linalg.eigvalsh(vehicle.M)
    if eig_m.min() <= 0.0:
        raise VehicleFileError(
            f"{src}: [mass] M is not positive definite (eigenvalues {np.round(eig_m, 6).tolist()})"
        )
    d_sym = 0.5 * (vehicle.D + vehicle.D.T)
    eig_d = np.linalg.eigvalsh(d_sym)
    # Dissipative: nu^T D nu >= 0 for every nu (D = 0 is allowed, it is lossless, not active).
    if eig_d.min() < -1e-12 * max(1.0, float(np.abs(eig_d).max())):
        raise VehicleFileError(
            f"{src}: [damping] D is not dissipative: (D + D^T)/2 has eigenvalues "
            f"{np.round(eig_d, 6).tolist()}"
        )
    for key, value in (
        ("max_surge_force_N", vehicle.max_surge_force_N),
        ("max_yaw_moment_Nm", vehicle.max_yaw_moment_Nm),
    ):
        if value <= 0.0:
            raise VehicleFileError(f"{src}: actuators.{key} must be positive, got {value}")
    _check_thrusters(vehicle)


def validate_control(control: ControlSettings, vehicle: Vehicle) -> None:
    """What the autopilot's parameter table would refuse: out of its parameter's range, or a
    hand point at or behind the pivot point."""
    src = vehicle.source
    for c in CONTROL_KEYS:
        value = getattr(control, c.key)
        if not c.min <= value <= c.max:
            raise VehicleFileError(
                f"{src}: control.{c.key} = {value:g} outside [{c.min:g}, {c.max:g}], the range "
                f"of the autopilot's {c.param}"
            )
    problem = hand_point_problem(control.hand_point_l_m, vehicle.m22, vehicle.m23)
    if problem is not None:
        raise VehicleFileError(f"{src}: control.hand_point_l_m: {problem}")
