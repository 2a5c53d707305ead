"""Vehicle files: the seed's structural numbers, and clear errors for bad files."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from autopilot.laws.qv import qv_model
from wire.vehicle import (
    VehicleFileError,
    bundled_vehicle_names,
    load_vehicle,
    load_vehicle_file,
)

ROPOS_TEXT = (Path(__file__).parent.parent / "wire" / "vehicles" / "ropos.toml").read_text()


@pytest.mark.parametrize(
    ("name", "N3", "Yinv_norm"),
    [("ropos", 7347.9, 1.0493), ("xx-auv", 13.31, 1.0280)],  # seed Sec. 4.1 and 4.2
)
def test_seed_structural_numbers(name: str, N3: float, Yinv_norm: float) -> None:
    v = load_vehicle(name)
    model = qv_model(v.M)
    decimals = len(str(N3).split(".")[1])
    assert round(model.N[2], decimals) == N3
    assert round(model.coupling_index, 4) == Yinv_norm
    assert model.N[0] == v.m11 and model.N[1] == v.m22  # N2 = m22, not the printed m11


@pytest.mark.parametrize("name", ["ropos", "xx-auv", "cybership2", "remus100", "lauv"])
def test_bundled_vehicles_load_and_factor_M(name: str) -> None:
    assert name in bundled_vehicle_names()
    v = load_vehicle(name)
    model = qv_model(v.M)
    # M = Y^-T N Y^-1 exactly (seed Sec. 3), Y^-1 = [[1, 0, 0], [0, 1, -Y23], [0, 0, 1]]
    Y_inv = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -model.Y23], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(Y_inv.T @ np.diag(model.N) @ Y_inv, v.M, rtol=1e-12, atol=1e-12)


def test_seed_actuator_limits_are_five_over_sf() -> None:
    for name in ("ropos", "xx-auv"):
        file = load_vehicle_file(name)
        v, s_f = file.model, file.control.s_f
        assert v.max_surge_force_N == pytest.approx(5.0 / s_f)
        assert v.max_yaw_moment_Nm == pytest.approx(5.0 / s_f)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.replace("d11 = 725.0", "d11 = 725.0\nd12 = 1.0"),
         "unknown key(s) in [damping]: d12"),
        (lambda s: s.replace("m22 = 11786.0", ""), "missing key mass.m22"),
        (lambda s: s.replace("m22 = 11786.0", 'm22 = "heavy"'), "mass.m22 must be a number"),
        (lambda s: s.replace("m22 = 11786.0", "m22 = true"), "mass.m22 must be a number"),
        (lambda s: s.replace("m33 = 7457.0", "m33 = 100.0"), "M is not positive definite"),
        (lambda s: s.replace("m23 = -1134.0", "m23 = -1134.0\nm32 = 5.0"), "M is not symmetric"),
        (lambda s: s.replace("d22 = 1240.0", "d22 = -1240.0"), "D is not dissipative"),
        (lambda s: s.replace("d32 = 0.0", "d32 = 9000.0"), "D is not dissipative"),
        (lambda s: s.replace("max_yaw_moment_Nm = 5000.0", "max_yaw_moment_Nm = 0.0"),
         "actuators.max_yaw_moment_Nm must be positive"),
        (lambda s: s.replace("s_f = 1.0e-3", "s_f = -1.0"),
         "control.s_f = -1 outside [1e-09, 1e+06], the range of the autopilot's CTRL_SF"),
        (lambda s: re.sub(r"(?m)^hand_point_l_m = .*$", "hand_point_l_m = 150.0", s),
         "control.hand_point_l_m = 150 outside [0.001, 100], the range of the autopilot's "
         "CTRL_HAND_L"),
        # with m23 = 2000 kg m the pivot point is m23/m22 = 2000/11786 = 0.170 m ahead of O:
        # l = 0.1 m is in CTRL_HAND_L's range but behind it (l + Y23 = -0.070 m)
        (lambda s: re.sub(r"(?m)^m23 = .*$", "m23 = 2000.0", s).replace(
            "hand_point_l_m = 1.3", "hand_point_l_m = 0.1"),
         "hand point l = 0.1 m lies at or behind the pivot point"),
        (lambda s: s + "\n[extra]\nx = 1\n", "unknown key(s) extra"),
        (lambda s: s.replace("[start]", "[begin]"), "unknown key(s) begin"),
        (lambda s: s.replace("m11 = 6648.0", "m11 = nan"), "mass.m11 must be finite"),
        (lambda s: s.replace('name = "ropos"', "name = ["), "not valid TOML"),
    ],
)
def test_bad_vehicle_file_names_file_and_key(tmp_path: Path, edit, message: str) -> None:
    path = write(tmp_path, edit(ROPOS_TEXT))
    with pytest.raises(VehicleFileError) as err:
        load_vehicle(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)


def test_unknown_vehicle_name_lists_bundled_ones() -> None:
    with pytest.raises(VehicleFileError, match=r"bundled ones are .*ropos"):
        load_vehicle("submarine-x")


def test_user_file_is_accepted(tmp_path: Path) -> None:
    path = write(tmp_path, ROPOS_TEXT.replace("d11 = 725.0", "d11 = 700.0"))
    assert load_vehicle(path).d11 == 700.0
