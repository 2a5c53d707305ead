"""Every loader of a user's text file (vehicle, mission, plan, parameter, sweep spec, sensor
profile) reads it through `wire.text_file.read_text`: an unreadable file or a byte that is not
UTF-8 is the loader's own error naming the file and the line, never a bare OSError or
UnicodeDecodeError; the TOML ones through `read_toml`, which names a file that does not parse."""

from __future__ import annotations

from pathlib import Path

import pytest

from autopilot.param_file import ParamFileError, read_param_file
from groundstation.missions import MissionFileError, load_wpl
from groundstation.plan_file import PlanFileError, read_plan
from studies.sweep_spec import SweepSpecError, load_spec
from wire.errors import SensorProfileError, VehicleFileError
from wire.sensor_profile import load_sensor_profile
from wire.text_file import read_text
from wire.vehicle import load_vehicle_file

LOADERS = [
    (load_vehicle_file, VehicleFileError, "vehicle file"),
    (load_wpl, MissionFileError, "mission file"),
    (read_plan, PlanFileError, "plan file"),
    (lambda p: read_param_file(p, ()), ParamFileError, "parameter file"),
    (load_spec, SweepSpecError, "sweep spec"),
    (load_sensor_profile, SensorProfileError, "sensor profile"),
]
TOML_LOADERS = [(load_vehicle_file, VehicleFileError), (load_spec, SweepSpecError),
                (load_sensor_profile, SensorProfileError)]


@pytest.mark.parametrize(("load", "error"), TOML_LOADERS)
def test_toml_that_does_not_parse_is_named(tmp_path: Path, load, error) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[section\nkey = 1\n", encoding="utf-8")
    with pytest.raises(error, match=rf"^{path}: not valid TOML: "):
        load(path)


@pytest.mark.parametrize(("load", "error", "what"), LOADERS)
def test_a_byte_that_is_not_utf8_is_named_with_its_line(tmp_path: Path, load, error,
                                                        what: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(b"first line\nsecond \xff line\n")
    with pytest.raises(error, match=rf"^{path}: line 2: not UTF-8 text \(byte 0xff\): "
                                    rf"not a {what}$"):
        load(path)


@pytest.mark.parametrize(("load", "error", "what"), LOADERS)
def test_a_missing_file_is_named(tmp_path: Path, load, error, what: str) -> None:
    path = tmp_path / "nowhere.toml"  # a path, not a bundled vehicle's name
    with pytest.raises(error, match=rf"^{path}: cannot read {what}: No such file or directory$"):
        load(path)


def test_utf8_text_is_read_whole(tmp_path: Path) -> None:
    path = tmp_path / "ok.txt"
    path.write_text("ζ1 ψ\nτ_u\n", encoding="utf-8")
    assert read_text(path, ValueError, "file") == "ζ1 ψ\nτ_u\n"
