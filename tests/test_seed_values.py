"""The seed paper's simulation conditions, typed here from its text, against the code's values.

Every number below is copied from the seed (`../shared/seed/000_a8fddb6d59f0b205.txt`), not from
the code; the comment beside it says where. Where the seed is ambiguous, the reading of
`../shared/notes/model-notes.md` (Secs. 3-4) is followed and the comment says so. Each value is
checked twice: raw (each law's `paper_gains` in `autopilot.laws.LAWS`, the vehicle files as
`load_vehicle_file` reads them) and where the autopilot uses it (the parameter table's defaults,
the controller `controller_for` builds from them, one step of that controller against a hand
computation, and the start state of the plant).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.laws import LAWS as REGISTRY
from autopilot.param_table import controller_for, param_specs
from autopilot.tracking import IntegralState
from sitl.plant import initial_state
from wire.modes import LAW_NAMES
from wire.planner import Reference
from wire.vehicle import load_vehicle, load_vehicle_file

LAWS = ("qv", "cl")
VEHICLES = ("ropos", "xx-auv")

# (k_v, k_p, k_I), the same on both axes (k_vx = k_vy, k_px = k_py, k_Ix = k_Iy):
SEED_GAINS = {
    "qv": (4.0, 1.0, 0.25),  # eq. (50), Sec. 4.1; used for both vehicles (Sec. 4.2)
    "cl": (50.0, 5.0, 0.5),  # eq. (51), Sec. 4.1 ("the same as in [56]"); both vehicles (Sec. 4.2)
}

# The seed limits "|tau_u| <= 5 N, |tau_r| <= 5 Nm" (Sec. 4, first paragraph). Read, as
# model-notes Sec. 4 says, in the s_f-scaled units of eq. (43): the physical limit is 5 / s_f.
SEED_SCALED_LIMIT = 5.0


SEED_VEHICLE = {
    "ropos": {
        "l_m": 1.3,  # Sec. 4.1: "For the point h value l = 1.3 m was chosen"
        "s_f": 1e-3,  # Sec. 4.1, after eq. (50): "s_f = 10^-3"
        "beta": (6.648, 7.348),  # Sec. 4.1: "s_f N1 = 6.648, and s_f N3 = 7.348"
        "p0_m": (-2.0, 6.0),  # Sec. 4, after eq. (49): "p0 = [-2, 6]^T (for ROPOS)"
        # the physical limits 5 / s_f = 5 kN and 5 kN m (model-notes Sec. 4)
        "limits": (5000.0, 5000.0),
        # Table 1; m23 from the text of Sec. 4.1 ("m23 = m x_g = -1134 kg m"); m33 = 7457 as in
        # Table 1 (the 7459 of Sec. 4.1's text is the misprint: N3 = 7348 follows from 7457,
        # model-notes Sec. 3); d23 = d32 = 0 (Table 1 lists none, model-notes Sec. 4)
        "mass": {"m11": 6648.0, "m22": 11786.0, "m23": -1134.0, "m33": 7457.0},
        "damping": {"d11": 725.0, "d22": 1240.0, "d23": 0.0, "d32": 0.0, "d33": 1804.0},
    },
    "xx-auv": {
        "l_m": 1.5,  # Sec. 4.2: "For the point h, value l = 1.5 m was assumed"
        "s_f": 0.1,  # Sec. 4.2: "s_f = 10^-1"
        "beta": (4.75, 1.33),  # Sec. 4.2: "s_f N1 = 4.75, and s_f N3 = 1.33"
        "p0_m": (-4.0, 8.0),  # Sec. 4, after eq. (49): "p0 = [-4, 8]^T (for XX AUV)"
        "limits": (50.0, 50.0),  # 5 / s_f = 50 N and 50 N m (model-notes Sec. 4)
        "mass": {"m11": 47.5, "m22": 94.1, "m23": 5.2, "m33": 13.6},  # Table 2
        "damping": {"d11": 13.5, "d22": 50.2, "d23": 41.4, "d32": 17.3, "d33": 27.2},  # Table 2
    },
}
# The start heading is not stated in the seed; model-notes Sec. 4 reads it as psi0 = 0, with the
# vehicle at rest relative to the water (nu_r = 0).
SEED_PSI0_RAD = 0.0


def seed_limits(vehicle: str) -> tuple[float, float]:
    s_f = SEED_VEHICLE[vehicle]["s_f"]
    return (SEED_SCALED_LIMIT / s_f, SEED_SCALED_LIMIT / s_f)


# --- the seed's own consistency, independent of the code -------------------------------------


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_the_typed_values_agree_with_each_other(vehicle: str) -> None:
    """Guards against a typing slip here: 5 / s_f is the limit written out, and s_f N1, s_f N3
    (N1 = m11, N3 = m33 - m23^2 / m22, Sec. 3) give the seed's printed beta values."""
    seed = SEED_VEHICLE[vehicle]
    assert seed_limits(vehicle) == pytest.approx(seed["limits"], rel=1e-12)
    m = seed["mass"]
    n3 = m["m33"] - m["m23"] ** 2 / m["m22"]
    decimals = (3, 2)[VEHICLES.index(vehicle)]  # as many as the seed prints
    assert round(seed["s_f"] * m["m11"], decimals) == seed["beta"][0]
    assert round(seed["s_f"] * n3, decimals) == seed["beta"][1]


# --- raw values --------------------------------------------------------------------------------


@pytest.mark.parametrize("law", LAWS)
def test_paper_gains_are_eqs_50_and_51(law: str) -> None:
    kv, kp, ki = SEED_GAINS[law]
    g = REGISTRY[law].paper_gains
    assert (g.kv_x, g.kp_x, g.ki_x) == (kv, kp, ki)
    assert (g.kv_y, g.kp_y, g.ki_y) == (kv, kp, ki)
    assert set(REGISTRY) == set(LAWS)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_vehicle_file_holds_the_seed_values(vehicle: str) -> None:
    seed = SEED_VEHICLE[vehicle]
    file = load_vehicle_file(vehicle)
    v = file.model
    assert file.control.hand_point_l_m == seed["l_m"]
    assert file.control.s_f == seed["s_f"]
    assert (v.max_surge_force_N, v.max_yaw_moment_Nm) == seed["limits"]
    assert (v.start_x_m, v.start_y_m) == seed["p0_m"]
    assert v.start_psi_rad == SEED_PSI0_RAD
    for name, value in (seed["mass"] | seed["damping"]).items():
        assert getattr(v, name) == value, name


# --- what the autopilot and the plant run ------------------------------------------------------


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("law", LAWS)
def test_parameter_table_defaults_are_the_seed_values(vehicle: str, law: str) -> None:
    kv, kp, ki = SEED_GAINS[law]
    seed = SEED_VEHICLE[vehicle]
    specs = {s.name: s for s in param_specs(law, load_vehicle_file(vehicle))}
    defaults = {name: s.default for name, s in specs.items()}
    assert defaults["CTRL_TYPE"] == LAW_NAMES.index(law)
    for axis in ("X", "Y"):
        assert (defaults[f"CTRL_KV_{axis}"], defaults[f"CTRL_KP_{axis}"],
                defaults[f"CTRL_KI_{axis}"]) == (kv, kp, ki)
    assert defaults["CTRL_HAND_L"] == seed["l_m"]
    assert defaults["CTRL_SF"] == seed["s_f"]
    assert (defaults["LIM_SURGE_N"], defaults["LIM_YAW_NM"]) == seed_limits(vehicle)
    # the limits cannot be raised above the seed's over the parameter protocol
    assert (specs["LIM_SURGE_N"].max, specs["LIM_YAW_NM"].max) == seed_limits(vehicle)
    assert defaults["CTRL_EQ42"] == 1.0  # eq. (42) as printed (model-notes Sec. 2)


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("law", LAWS)
def test_controller_is_built_with_the_seed_values(vehicle: str, law: str) -> None:
    kv, kp, ki = SEED_GAINS[law]
    seed = SEED_VEHICLE[vehicle]
    c = controller_for(law, load_vehicle_file(vehicle))
    assert c.law == law
    g = c.cfg.gains
    assert (g.kv_x, g.kp_x, g.ki_x, g.kv_y, g.kp_y, g.ki_y) == (kv, kp, ki, kv, kp, ki)
    assert c.cfg.hand_point_l_m == seed["l_m"]
    assert c.cfg.s_f == seed["s_f"]
    assert tuple(c.cfg.limits) == seed_limits(vehicle)


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("law", LAWS)
def test_one_step_applies_the_seed_gains_and_hand_point(vehicle: str, law: str) -> None:
    """mu of eqs. (14)-(15) (CL) or (14), (42) (QV), computed here by hand from the seed's numbers,
    against the controller's; then a far reference saturates both commands at 5 / s_f."""
    kv, kp, ki = SEED_GAINS[law]
    seed = SEED_VEHICLE[vehicle]
    l_m = seed["l_m"]
    m = seed["mass"]
    y23 = -m["m23"] / m["m22"]  # eq. (20)
    c = controller_for(law, load_vehicle_file(vehicle))
    x, y, psi = 1.0, -2.0, 0.3
    u_r, v_r, r = 0.2, -0.1, 0.05
    E = np.array([0.4, -0.3])
    ref = Reference(p=np.array([3.0, -1.0]), v=np.array([0.7, 0.7]), a=np.array([0.01, -0.02]))
    out, _ = c.step(np.array([x, y, psi]), np.array([u_r, v_r, r]), ref, IntegralState(E), 0.03)
    # hand point, eqs. (32)-(33); its water-relative velocity R(psi) [u_r, v_r + l r] (eqs. (34)-
    # (35) as model-notes Sec. 3 reads them)
    pos = np.array([x + l_m * math.cos(psi), y + l_m * math.sin(psi)])
    lateral = v_r + l_m * r
    vel = np.array([u_r * math.cos(psi) - lateral * math.sin(psi),
                    u_r * math.sin(psi) + lateral * math.cos(psi)])
    kv_y = kv * (l_m + y23) if law == "qv" else kv  # eq. (42) vs eq. (15)
    mu = (-np.array([kv, kv_y]) * (vel - ref.v) - kp * (pos - ref.p) - ki * E + ref.a)
    np.testing.assert_allclose(out.xi, np.concatenate((pos, vel)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.mu, mu, rtol=1e-12, atol=1e-12)

    far = Reference(p=np.array([300.0, -300.0]), v=np.zeros(2), a=np.zeros(2))
    out, _ = c.step(np.array([x, y, psi]), np.zeros(3), far, IntegralState(), 0.03)
    assert np.all(np.abs(out.f_unsat) > seed_limits(vehicle))  # both commands saturate
    np.testing.assert_array_equal(np.abs(out.f), seed_limits(vehicle))


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_plant_starts_at_the_seed_pose_at_rest(vehicle: str) -> None:
    seed = SEED_VEHICLE[vehicle]
    v = load_vehicle(vehicle)  # what `python -m sitl` loads
    np.testing.assert_array_equal(initial_state(v), [*seed["p0_m"], SEED_PSI0_RAD, 0, 0, 0])
    # the SITL's full-scale actuator output (HIL_ACTUATOR_CONTROLS = +-1) is these limits
    assert tuple(v.limits) == seed_limits(vehicle)
