"""The sensors' SIM_* group: its specs, each one's profile key, the SITL applying a set to its
sensor suite from the step it names, refusals naming the parameter, and the autopilot learning
the group from the SITL's table (sans-IO, every message through MAVLink 2 bytes).

Expected values come from the profile file read here with tomllib, from MAVLink's 16-character
param_id, and from the group's definition in docs/sensors.md ("SIM_* while it runs").
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from sitl.__main__ import _setup, build_parser
from sitl.sensors import SensorSuite
from sitl.sim_param_server import SimParams
from tests.mavlink_helpers import joined_statustexts, param_set
from tests.test_sim_params import AUTOPILOT_IDS, ROPOS, SITL_IDS, World, through
from wire.codec import Codec, decode_char_field, mavlink
from wire.messages import actuator_message, decode_actuator
from wire.params import PARAM_ID_LEN, ParamRejected
from wire.sensor_messages import is_dvl_odometry
from wire.sensor_profile import PROFILE_DIR, SensorProfile, load_sensor_profile
from wire.sensor_sim_params import SENSOR_KNOBS, profile_after_set, sensor_param_specs
from wire.sim_params import SITL_COMPONENT_ID, sim_param_specs

USBL = load_sensor_profile("ropos-usbl")
USBL_FILE = tomllib.loads((PROFILE_DIR / "ropos-usbl.toml").read_text(encoding="utf-8"))
DT_US = 30_000
# the thrusters' group: lag, rate, deadband, efficiency for each of 2 channels, and the stuck mask
N_THRUSTERS = 4 * 2 + 1
PROPOSED = {  # name -> the profile key it sets (the outage is an action on fix.outages_s)
    "SIM_SNS_NOISE": "noise_scale", "SIM_AHRS_FAIL": "ahrs.failed", "SIM_DVL_FAIL": "dvl.failed",
    "SIM_FIX_FAIL": "fix.failed", "SIM_FIX_OUT_S": "fix.outages_s",
    "SIM_GYR_BIAS": "ahrs.gyro_bias_rad_s", "SIM_HDG_BIAS": "ahrs.heading_bias_rad",
    "SIM_DVL_DROP": "dvl.dropout_probability", "SIM_FIX_DROP": "fix.dropout_probability",
    "SIM_FIX_OUTL": "fix.outlier_probability"}


class SensorWorld(World):
    """World's autopilot and intake, with a SITL simulating `profile`."""

    def __init__(self, profile: SensorProfile = USBL) -> None:
        super().__init__()
        self.suite = SensorSuite(profile, DT_US, seed=1)
        self.sitl = SimParams(ROPOS.model, DT_US * 1e-6, system_id=1,
                              component_id=SITL_COMPONENT_ID, sensors=self.suite)


def file_value(key: str) -> float:
    section, _, field = key.partition(".")  # noise_scale: the file leaves it at its default 1
    return float(USBL_FILE.get(section, 1.0) if not field else USBL_FILE[section][field])


def test_without_sensors_the_table_is_the_thrusters_alone() -> None:
    names = [s.name for s in sim_param_specs(ROPOS.model)]
    assert len(names) == N_THRUSTERS and all(n.startswith("SIM_THR_") for n in names)
    assert sim_param_specs(ROPOS.model, None) == sim_param_specs(ROPOS.model)


def test_with_sensors_the_group_follows_the_thrusters_with_the_profiles_defaults() -> None:
    specs = sim_param_specs(ROPOS.model, USBL)
    assert specs[:N_THRUSTERS] == sim_param_specs(ROPOS.model)
    group = {s.name: s for s in specs[N_THRUSTERS:]}
    assert {k.name: k.key for k in SENSOR_KNOBS} == PROPOSED
    assert list(group) == list(PROPOSED)
    assert all(len(name) <= PARAM_ID_LEN for name in group)
    for name, key in PROPOSED.items():  # ropos-usbl has every section; "failed" left out
        expected = 0.0 if name == "SIM_FIX_OUT_S" or key.endswith(".failed") else file_value(key)
        assert group[name].default == expected, name
    assert group["SIM_DVL_DROP"].default == 0.02 and group["SIM_SNS_NOISE"].default == 1.0
    assert (group["SIM_HDG_BIAS"].min, group["SIM_HDG_BIAS"].max) == (-math.pi, math.pi)
    assert all(group[n].whole for n in ("SIM_AHRS_FAIL", "SIM_DVL_FAIL", "SIM_FIX_FAIL"))


@pytest.mark.parametrize(("name", "value", "read"), [
    ("SIM_SNS_NOISE", 3.0, lambda p: p.noise_scale),
    ("SIM_AHRS_FAIL", 1.0, lambda p: p.ahrs.failed),
    ("SIM_DVL_FAIL", 1.0, lambda p: p.dvl.failed),
    ("SIM_FIX_FAIL", 1.0, lambda p: p.fix.failed),
    ("SIM_GYR_BIAS", 0.01, lambda p: p.ahrs.gyro_bias_rad_s),
    ("SIM_HDG_BIAS", -0.2, lambda p: p.ahrs.heading_bias_rad),
    ("SIM_DVL_DROP", 0.5, lambda p: p.dvl.dropout_probability),
    ("SIM_FIX_DROP", 0.25, lambda p: p.fix.dropout_probability),
    ("SIM_FIX_OUTL", 0.125, lambda p: p.fix.outlier_probability),
])
def test_each_parameter_sets_its_key_and_nothing_else(name: str, value: float, read) -> None:
    after = profile_after_set(USBL, name, value, 12.0)
    assert read(after) == value  # True == 1.0 for the flags
    section = PROPOSED[name].partition(".")[0]
    restored = (replace(after, noise_scale=USBL.noise_scale) if section == "noise_scale"
                else replace(after, **{section: getattr(USBL, section)}))
    assert restored == USBL


def test_a_fix_outage_starts_at_the_time_it_is_set_and_lasts_its_value() -> None:
    once = profile_after_set(USBL, "SIM_FIX_OUT_S", 20.0, 12.0)
    assert once.fix.outages_s == ((12.0, 32.0),)
    twice = profile_after_set(once, "SIM_FIX_OUT_S", 5.0, 40.0)
    assert twice.fix.outages_s == ((12.0, 32.0), (40.0, 45.0))
    assert profile_after_set(twice, "SIM_FIX_OUT_S", 0.0, 50.0) == twice
    assert not twice.fix.in_outage(11.99) and twice.fix.in_outage(12.0)
    assert not twice.fix.in_outage(32.0) and twice.fix.in_outage(44.9)


def test_a_knob_of_a_sensor_the_profile_lacks_is_refused_naming_it() -> None:
    no_dvl = replace(USBL, dvl=None)
    assert {s.name: s.default for s in sensor_param_specs(no_dvl)}["SIM_DVL_DROP"] == 0.0
    with pytest.raises(ParamRejected, match=r"SIM_DVL_FAIL \(dvl.failed\): .*has no \[dvl\]"):
        profile_after_set(no_dvl, "SIM_DVL_FAIL", 1.0, 0.0)
    world = SensorWorld(no_dvl)
    (direct,) = through([mavlink.MAVLink_param_set_message(
        1, SITL_COMPONENT_ID, b"SIM_DVL_FAIL", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)],
        AUTOPILOT_IDS, SITL_IDS)
    answer = world.sitl.handle(direct, 7)
    (text,) = joined_statustexts(answer.replies)
    assert text.startswith("PARAM_SET SIM_DVL_FAIL refused: SIM_DVL_FAIL (dvl.failed)")
    assert [m.param_value for m in answer.replies if m.get_type() == "PARAM_VALUE"] == [0.0]
    assert answer.events == [] and world.suite.profile == no_dvl


@pytest.mark.parametrize(("name", "value", "why"), [
    ("SIM_DVL_DROP", 1.0, "1 means the sensor never works: set its SIM_*_FAIL"),
    ("SIM_SNS_NOISE", 0.0, "must be > 0"),
    ("SIM_DVL_FAIL", 0.5, "a whole number is needed, got 0.5"),
    ("SIM_FIX_OUT_S", -1.0, "-1 outside [0, 86400]"),
    ("SIM_GYR_BIAS", 2.0, "2 outside [-1, 1]"),
])
def test_bad_values_are_refused_by_the_autopilot_and_by_the_sitl(name: str, value: float,
                                                                 why: str) -> None:
    world = SensorWorld()
    world.start()
    at_once, to_sitl = world.gcs(param_set(name, value))
    assert to_sitl == []
    assert joined_statustexts(at_once) == [f"PARAM_SET {name} refused: {why}"]
    (direct,) = through([mavlink.MAVLink_param_set_message(
        1, SITL_COMPONENT_ID, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)],
        AUTOPILOT_IDS, SITL_IDS)
    answer = world.sitl.handle(direct, 0)
    assert joined_statustexts(answer.replies) == [f"PARAM_SET {name} refused: {why}"]
    assert answer.events == [] and world.suite.profile == USBL


def test_the_autopilot_lists_the_group_once_the_sitls_table_has_it() -> None:
    world = SensorWorld()
    n_own = len(world.node.params)
    before, _ = world.gcs(mavlink.MAVLink_param_request_list_message(1, 1))
    assert len(before) == n_own + N_THRUSTERS  # no SITL heard: its table not known yet
    # the first values are mirrored, not broadcast, though some differ from the neutral ones
    # the autopilot started the group with (SIM_DVL_DROP 0.02, SIM_FIX_DROP 0.05)
    assert world.start() == []
    listed, _ = world.gcs(mavlink.MAVLink_param_request_list_message(1, 1))
    assert len(listed) == n_own + N_THRUSTERS + len(PROPOSED)
    assert {m.param_count for m in listed} == {len(listed)}
    values = {decode_char_field(m.param_id): m.param_value for m in listed[n_own:]}
    assert list(values)[N_THRUSTERS:] == list(PROPOSED)
    assert values["SIM_DVL_DROP"] == pytest.approx(0.02, rel=1e-7)  # float32
    assert values["SIM_FIX_DROP"] == pytest.approx(0.05, rel=1e-7)


def test_without_sensors_the_autopilot_lists_what_it_listed_before() -> None:
    world = World()
    world.start()
    listed, _ = world.gcs(mavlink.MAVLink_param_request_list_message(1, 1))
    assert len(listed) == len(world.node.params) + N_THRUSTERS


# step 40 is the lockstep's when the set arrives: its samples went out (at --speed 0, sent as
# soon as step 39's command came) or not yet (paced, the send is waiting for its time)
@pytest.mark.parametrize(("measured", "in_force"), [(40, 40), (41, 41)])
def test_a_set_through_the_autopilot_changes_the_suite_from_the_step_it_names(
        measured: int, in_force: int) -> None:
    world = SensorWorld()
    world.start()
    for k in range(measured):  # steps 0 .. measured-1 went out: their samples are made
        world.suite.measure(k, (0.0,) * 6, (0.0, 0.0))
    world.step = 40
    _, to_sitl = world.gcs(param_set("SIM_DVL_FAIL", 1.0))
    relayed = world.to_sitl(to_sitl)
    assert joined_statustexts(relayed) == [f"SITL: SIM_DVL_FAIL = 1 from step {in_force}"]
    assert world.suite.profile == replace(USBL, dvl=replace(USBL.dvl, failed=True))
    (value,) = [m for m in relayed if m.get_type() == "PARAM_VALUE"]
    assert (decode_char_field(value.param_id), value.param_value) == ("SIM_DVL_FAIL", 1.0)
    assert value.param_index == len(world.node.params) + N_THRUSTERS + 2


def test_a_sitl_restarted_without_sensors_shrinks_the_list_again() -> None:
    world = SensorWorld()
    world.start()
    world.sitl = World().sitl  # another SITL on the link, without --sensors, the same step
    _, to_sitl = world.gcs(param_set("SIM_THR_EFF_U", 0.5))
    assert joined_statustexts(world.to_sitl(to_sitl)) == [
        "SITL: SIM_THR_EFF_U = 0.5 from step 0"]  # its PARAM_VALUE's count is the thrusters'
    listed, _ = world.gcs(mavlink.MAVLink_param_request_list_message(1, 1))
    assert len(listed) == len(world.node.params) + N_THRUSTERS


def drive_with_set(sets: dict[int, tuple[str, float]],
                   steps: int = 300) -> list[list[tuple[bool, bytes]]]:
    """The SITL as `python -m sitl --sensors ropos-usbl` builds it, each step's messages to the
    autopilot as (a DVL sample?, its bytes, framed alone: sequence 0, so that a message left
    out shifts no other's bytes), a SIM_* PARAM_SET handled between steps as the process does
    (once step k's samples are out, before its command): sets = {k: (name, value)}."""
    setup = _setup(build_parser().parse_args(["--speed", "0", "--sensors", "ropos-usbl"]))
    sim = setup.sim
    out, per_step = sim.start(0.0), []
    for k in range(steps):
        per_step.append([(is_dvl_odometry(m), Codec(*SITL_IDS).encode(m))
                         for m in out.to_autopilot])
        if k in sets:
            name, value = sets[k]
            (msg,) = through([mavlink.MAVLink_param_set_message(
                1, SITL_COMPONENT_ID, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)],
                AUTOPILOT_IDS, SITL_IDS)
            answer = setup.sim_params.handle(msg, sim.k)
            assert answer.said == [f"SITL: {name} = {value:g} from step {k + 1}"]
        u = np.array([0.6 * np.sin(0.05 * k), 0.3 * np.cos(0.03 * k)])
        out = sim.on_command(decode_actuator(actuator_message(sim.time_usec, u, True)), 0.0)
    return per_step


def test_the_same_sets_at_the_same_steps_give_the_same_bytes_and_only_from_their_step() -> None:
    clean = drive_with_set({})
    noisy = drive_with_set({150: ("SIM_SNS_NOISE", 2.0)})
    assert noisy == drive_with_set({150: ("SIM_SNS_NOISE", 2.0)})  # deterministic
    assert noisy[:151] == clean[:151]  # measured from step 151 on
    assert noisy[151:] != clean[151:]
    # a DVL failure leaves every other sensor's draws as in the clean run: the AHRS (in the
    # HIL_SENSOR tick, each step's last message) and the fixes byte for byte
    no_dvl = drive_with_set({150: ("SIM_DVL_FAIL", 1.0)})
    assert any(dvl for step in clean[151:] for dvl, _ in step)
    assert not any(dvl for step in no_dvl[151:] for dvl, _ in step)
    assert no_dvl[:151] == clean[:151]
    assert [[m for dvl, m in step if not dvl] for step in no_dvl] == [
        [m for dvl, m in step if not dvl] for step in clean]
