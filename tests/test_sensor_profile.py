"""wire.sensor_profile: the bundled profiles load; a bad profile is refused naming the file, the
section and the key; a profile changed at runtime (dataclasses.replace) is checked as a file is."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

from wire.errors import SensorProfileError
from wire.sensor_profile import (
    PROFILE_DIR,
    bundled_profile_names,
    load_sensor_profile,
    profile_from_dict,
    with_value,
)

GOOD = tomllib.loads((PROFILE_DIR / "ropos-usbl.toml").read_text())


def test_the_bundled_profiles_load_by_name_and_by_path() -> None:
    assert bundled_profile_names() == ["ropos-usbl", "xx-auv-gnss"]
    for name in bundled_profile_names():
        by_name = load_sensor_profile(name)
        assert by_name.name == name
        assert replace(by_name, source="") == replace(
            load_sensor_profile(PROFILE_DIR / f"{name}.toml"), source="")
        assert by_name.ahrs and by_name.dvl and by_name.fix


def test_the_rov_and_the_auv_figures_as_the_files_state_them() -> None:
    rov, auv = load_sensor_profile("ropos-usbl"), load_sensor_profile("xx-auv-gnss")
    assert (rov.fix.rate_hz, rov.fix.latency_s, rov.fix.sigma_m) == (1.0, 1.5, 1.5)
    assert (auv.fix.rate_hz, auv.fix.latency_s, auv.fix.sigma_m) == (0.1, 1.0, 3.0)


def changed(section: str | None, key: str, value: object) -> dict:
    data = copy.deepcopy(GOOD)
    (data if section is None else data[section])[key] = value
    return data


def dropped(section: str, key: str) -> dict:
    data = copy.deepcopy(GOOD)
    del data[section][key]
    return data


@pytest.mark.parametrize("data,match", [
    (changed(None, "noise_scael", 1.0), "unknown key.*noise_scael"),
    (changed("fix", "sigma", 1.0), r"unknown key\(s\) in \[fix\]: sigma"),
    (dropped("dvl", "sigma_u_m_s"), r"missing key\(s\) in \[dvl\]: sigma_u_m_s"),
    (changed("fix", "sigma_m", -1.0), r"fix.sigma_m = -1 outside \(0, 10000\]"),
    (changed("dvl", "sigma_v_m_s", 0.0), r"dvl.sigma_v_m_s = 0 outside \(0"),
    (changed("ahrs", "rate_hz", "fast"), "ahrs.rate_hz must be a finite number, got 'fast'"),
    (changed("ahrs", "rate_hz", float("nan")), "ahrs.rate_hz must be a finite number"),
    (changed("ahrs", "failed", 1), "ahrs.failed must be true or false"),
    (changed("fix", "dropout_probability", 1.0), "fix.dropout_probability = 1 means"),
    (changed("fix", "outlier_probability", 1.5), "fix.outlier_probability = 1.5 outside"),
    (changed("fix", "outages_s", [[10.0, 5.0]]), r"fix.outages_s\[0\] = \[10, 5\] ends before"),
    (changed("fix", "outages_s", [[10.0]]), r"fix.outages_s\[0\] must be \[start_s, end_s\]"),
    (changed("fix", "outages_s", 3), "fix.outages_s must be a list"),
    (changed("fix", "latency_s", 100.0), "fix.latency_s = 100 outside"),
    (changed(None, "noise_scale", 0.0), r"noise_scale = 0 outside \(0"),
    (changed(None, "dvl", 5), r"\[dvl\] must be a table"),
    (changed(None, "name", 5), "'name' must be a string"),
])
def test_a_bad_profile_is_refused_naming_the_key(data: dict, match: str) -> None:
    with pytest.raises(SensorProfileError, match=match) as info:
        profile_from_dict(data, source="mine.toml")
    assert str(info.value).startswith("mine.toml: ")


def test_a_runtime_change_is_checked_as_a_file_is() -> None:
    rov = load_sensor_profile("ropos-usbl")
    with pytest.raises(SensorProfileError, match="noise_scale"):
        replace(rov, noise_scale=-1.0)
    with pytest.raises(SensorProfileError, match=r"ahrs\.dropout_probability"):
        replace(rov.ahrs, dropout_probability=2.0)


def test_files_that_cannot_be_profiles(tmp_path: Path) -> None:
    with pytest.raises(SensorProfileError, match="unknown sensor profile 'nope': bundled ones "
                                                 "are ropos-usbl, xx-auv-gnss"):
        load_sensor_profile("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(SensorProfileError, match=r"bad\.toml: not valid TOML"):
        load_sensor_profile(bad)
    bad.write_bytes(b'name = "\xff"\n')
    with pytest.raises(SensorProfileError, match="line 1: not UTF-8"):
        load_sensor_profile(bad)
    with pytest.raises(SensorProfileError, match="cannot read sensor profile"):
        load_sensor_profile(tmp_path / "missing.toml")


def test_one_knob_changed_by_its_name_in_the_file() -> None:
    rov = load_sensor_profile("ropos-usbl")
    assert with_value(rov, "noise_scale", 3.0).noise_scale == 3.0
    assert with_value(rov, "dvl.failed", True).dvl.failed
    assert with_value(rov, "fix.outages_s", [[10.0, 20.0]]).fix.outages_s == ((10.0, 20.0),)
    assert with_value(rov, "ahrs.gyro_bias_rad_s", 0.01).ahrs.gyro_bias_rad_s == 0.01
    assert rov.dvl.failed is False  # the old profile is left as it was
    with pytest.raises(SensorProfileError, match=r"fix\.sigma_m = -2 outside"):
        with_value(rov, "fix.sigma_m", -2.0)
    with pytest.raises(SensorProfileError, match="no key 'sigma' in"):
        with_value(rov, "fix.sigma", 2.0)
    with pytest.raises(SensorProfileError, match=r"'gps\.failed' is no profile knob"):
        with_value(rov, "gps.failed", True)
    with pytest.raises(SensorProfileError, match=r"has no \[dvl\]"):
        with_value(replace(rov, dvl=None), "dvl.failed", True)
