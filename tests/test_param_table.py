"""One owner per setting: the parameter table holds every check of a value, the vehicle file
loader refuses exactly what the table would, and the in-process controller is built through it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from autopilot.mavlink.params import ParamError, ParamRangeError, ParamSpec, ParamStore
from autopilot.param_table import controller_for, param_specs
from wire.errors import VehicleFileError
from wire.vehicle import load_vehicle_file

ROOT = Path(__file__).resolve().parent.parent
XX_AUV = load_vehicle_file("xx-auv")  # pivot point m23/m22 = 5.2/94.1 = 0.05526 m ahead of O


def table(file=XX_AUV) -> ParamStore:
    return ParamStore(param_specs("qv", file))


@pytest.mark.parametrize("l_m", [1e-4, 1e-3, 0.05, 0.0552, 0.0553, 1.5, 100.0, 100.5])
def test_the_loader_refuses_exactly_what_ctrl_hand_l_refuses(tmp_path: Path, l_m: float) -> None:
    text = (ROOT / "wire" / "vehicles" / "xx-auv.toml").read_text()
    path = tmp_path / "v.toml"
    path.write_text(re.sub(r"(?m)^hand_point_l_m = .*$", f"hand_point_l_m = {l_m!r}", text))
    try:
        table().set("CTRL_HAND_L", l_m)
        table_ok = True
    except ParamRangeError:
        table_ok = False
    try:
        load_vehicle_file(path)
        file_ok = True
    except VehicleFileError:
        file_ok = False
    assert file_ok == table_ok
    # in range [0.001, 100] and ahead of the pivot point 0.05526 m: the two conditions by hand
    assert table_ok == (1e-3 <= l_m <= 100.0 and l_m > 5.2 / 94.1)


@pytest.mark.parametrize(("name", "value"), [("CTRL_TYPE", 0.5), ("CTRL_EQ42", 0.3),
                                             ("CTRL_AW", 0.999)])
def test_switches_and_indexes_take_whole_numbers_only(name: str, value: float) -> None:
    store = table()
    with pytest.raises(ParamRangeError, match=f"{name}: a whole number is needed"):
        store.set(name, value)
    store.set(name, 0.0)  # and a whole one is taken
    assert store[name] == 0.0


def test_a_spec_refuses_a_default_its_own_checks_refuse() -> None:
    with pytest.raises(ParamError, match="ParamSpec X: default a whole number is needed"):
        ParamSpec("X", 0.5, 0.0, 1.0, "", "a switch", whole=True)
    with pytest.raises(ParamError, match="default no"):
        ParamSpec("Y", 1.0, 0.0, 2.0, "", "checked", check=lambda v: "no" if v == 1.0 else None)


def test_the_in_process_controller_comes_through_the_table() -> None:
    c = controller_for("cl", XX_AUV, eq42_factor=False, anti_windup=False,
                       values={"CTRL_KV_Y": 7.0, "LIM_YAW_NM": 10.0})
    assert c.law == "cl" and c.cfg.gains.kv_y == 7.0 and c.cfg.gains.kv_x == 50.0
    np.testing.assert_array_equal(c.cfg.limits, [XX_AUV.model.max_surge_force_N, 10.0])
    assert c.cfg.hand_point_l_m == XX_AUV.control.hand_point_l_m
    assert c.cfg.s_f == XX_AUV.control.s_f
    assert not c.cfg.eq42_factor and not c.cfg.anti_windup
    # a value the autopilot would refuse is refused here too, naming the parameter
    with pytest.raises(ParamRangeError, match="LIM_YAW_NM"):
        controller_for("cl", XX_AUV, values={"LIM_YAW_NM": 2 * XX_AUV.model.max_yaw_moment_Nm})


@pytest.mark.parametrize("law", ["qv", "cl"])
def test_a_law_reads_exactly_the_parameters_its_entry_names(law: str) -> None:
    """`LAWS[law].param_names`: changing one of them changes the law's constants; changing any
    other tunable value of the table leaves them as they were."""
    from autopilot.laws import LAWS

    file = load_vehicle_file("ropos")
    specs = {s.name: s for s in param_specs(law, file)}
    base = controller_for(law, file).consts
    names = set(LAWS[law].param_names)
    assert names <= set(specs)
    for name, spec in specs.items():
        if name == "CTRL_TYPE":
            continue  # chooses the law itself
        if spec.whole:
            # another whole value in range: the switches CTRL_EQ42, CTRL_AW, FS_GCS_ENABLE to
            # their other state, SYSID_MYGCS to another system id
            value = float(spec.min) if spec.default != spec.min else float(spec.max)
        else:
            value = spec.default * 0.5 if spec.default * 0.5 >= spec.min else spec.default * 1.5
        changed = controller_for(law, file, values={name: value}).consts
        assert (changed != base) == (name in names), name
