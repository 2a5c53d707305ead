"""SIM_* parameters: the vehicle file's [thrusters] table, the declared table, the SITL serving it
(component 191) and the autopilot relaying it, sans-IO, every message through MAVLink 2 bytes.

What is checked (docs/thrusters.md, "Setting SIM_* parameters"): a ground station's set goes on
to the SITL and is confirmed only by the SITL's PARAM_VALUE, relayed with the autopilot's index
and count; the change's text names the step it is in force from; bad values are refused with a
text saying why, by the autopilot and by the SITL alike; before the SITL's table is heard, a set
is refused at once.
"""

from __future__ import annotations

import re
import tomllib

import pytest

from autopilot.node import AutopilotNode
from autopilot.sitl_intake import SitlIntake
from sitl.sim_param_server import SimParams
from tests.mavlink_helpers import GCS_IDS, joined_statustexts, param_set, received
from wire.codec import Codec, decode_char_field, mavlink
from wire.errors import VehicleFileError
from wire.messages import dt_message
from wire.sim_params import SITL_COMPONENT_ID, sim_param_specs
from wire.vehicle import (
    IDEAL_THRUSTERS,
    bundled_vehicle_names,
    load_vehicle,
    load_vehicle_file,
    vehicle_from_dict,
)

ROPOS = load_vehicle_file("ropos")
AUTOPILOT_IDS = (1, 1)
SITL_IDS = (1, SITL_COMPONENT_ID)
N_SIM = len(sim_param_specs(ROPOS.model))


def through(msgs: list, sender: tuple[int, int], receiver: tuple[int, int]) -> list:
    """msgs as the receiver decodes them from the sender's bytes."""
    tx, rx = Codec(*sender), Codec(*receiver)
    return [decoded for msg in msgs for decoded in rx.decode(tx.encode(msg))]


class World:
    """An autopilot node, its SITL intake and the SITL's SIM_* parameters, wired by bytes."""

    def __init__(self) -> None:
        self.node = AutopilotNode(ROPOS, "qv")
        self.intake = SitlIntake(self.node)
        self.sitl = SimParams(ROPOS.model, 0.03, system_id=1, component_id=SITL_COMPONENT_ID)
        self.step = 0
        self.sitl_said: list[str] = []

    def gcs(self, msg) -> tuple[list, list]:
        """(what the ground station gets at once, what goes to the SITL)."""
        (rx,) = through([msg], GCS_IDS, AUTOPILOT_IDS)
        out = self.node.on_gcs_from(0, rx, 0.0)
        return through(received(out, 0), AUTOPILOT_IDS, GCS_IDS), out.to_sitl

    def to_sitl(self, msgs: list) -> list:
        """The SITL answers msgs at its step; what every ground station gets of the answers."""
        to_gcs = []
        for msg in through(msgs, AUTOPILOT_IDS, SITL_IDS):
            answer = self.sitl.handle(msg, self.step)
            self.sitl_said += answer.said
            for reply in through(answer.replies + answer.events, SITL_IDS, AUTOPILOT_IDS):
                out = self.intake.feed(reply).out
                to_gcs += through(out.broadcast, AUTOPILOT_IDS, GCS_IDS)
        return to_gcs

    def start(self) -> list:
        """The SITL announces its step: the autopilot asks for its SIM_* table."""
        (dt,) = through([dt_message(30_000)], SITL_IDS, AUTOPILOT_IDS)
        fed = self.intake.feed(dt)
        return self.to_sitl(fed.out.to_sitl)


def test_the_autopilot_asks_for_the_table_and_lists_it_after_its_own() -> None:
    world = World()
    n_own = len(world.node.params)
    # the SITL's values fill the mirror; unchanged, they are not broadcast (no list is asked)
    assert world.start() == []
    listed, _ = world.gcs(mavlink.MAVLink_param_request_list_message(1, 1))
    assert len(listed) == n_own + N_SIM
    assert {m.param_count for m in listed} == {n_own + N_SIM}
    assert [decode_char_field(m.param_id) for m in listed[n_own:]] == [
        s.name for s in sim_param_specs(ROPOS.model)]


def test_a_set_is_confirmed_only_by_the_sitl() -> None:
    world = World()
    world.start()
    world.step = 1234
    at_once, to_sitl = world.gcs(param_set("SIM_THR_EFF_U", 0.5))
    assert at_once == []  # no PARAM_VALUE before the SITL's
    (forwarded,) = through(to_sitl, AUTOPILOT_IDS, SITL_IDS)
    assert forwarded.get_type() == "PARAM_SET"
    assert (forwarded.target_system, forwarded.target_component) == SITL_IDS
    assert world.sitl.thrusters.params.surge.efficiency == 1.0  # not until the SITL takes it
    relayed = world.to_sitl(to_sitl)
    (value,) = [m for m in relayed if m.get_type() == "PARAM_VALUE"]
    assert decode_char_field(value.param_id) == "SIM_THR_EFF_U"
    assert value.param_value == 0.5
    assert value.param_index == len(world.node.params) + 3  # TAU, RATE, DB, EFF of surge
    assert joined_statustexts(relayed) == ["SITL: SIM_THR_EFF_U = 0.5 from step 1234"]
    assert world.sitl_said == ["SITL: SIM_THR_EFF_U = 0.5 from step 1234"]
    assert world.sitl.thrusters.params.surge.efficiency == 0.5
    read, _ = world.gcs(mavlink.MAVLink_param_request_read_message(1, 1, b"SIM_THR_EFF_U", -1))
    assert [m.param_value for m in read] == [0.5]


@pytest.mark.parametrize(("name", "value", "why"), [
    ("SIM_THR_EFF_U", 1.5, "1.5 outside [0, 1]"),
    ("SIM_THR_STUCK", 4.0, "4 outside [0, 3]"),
    ("SIM_THR_STUCK", 1.5, "a whole number is needed, got 1.5"),
    ("SIM_THR_DB_R", 6000.0, "6000 outside [0, 5000]"),
    ("SIM_THR_TAU_U", -0.1, "-0.1 outside [0, 60]"),
])
def test_bad_values_are_refused_by_the_autopilot_and_by_the_sitl(name: str, value: float,
                                                                 why: str) -> None:
    world = World()
    world.start()
    at_once, to_sitl = world.gcs(param_set(name, value))
    assert to_sitl == []
    assert joined_statustexts(at_once) == [f"PARAM_SET {name} refused: {why}"]
    (unchanged,) = [m for m in at_once if m.get_type() == "PARAM_VALUE"]
    default = {s.name: s.default for s in sim_param_specs(ROPOS.model)}[name]
    assert unchanged.param_value == default
    # the SITL's own check, for a client that reaches it directly
    (direct,) = through([mavlink.MAVLink_param_set_message(
        1, SITL_COMPONENT_ID, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)],
        AUTOPILOT_IDS, SITL_IDS)
    answer = world.sitl.handle(direct, 0)
    assert joined_statustexts(answer.replies) == [f"PARAM_SET {name} refused: {why}"]
    assert [m.param_value for m in answer.replies if m.get_type() == "PARAM_VALUE"] == [default]
    assert answer.events == []


def test_a_sitl_started_with_other_values_is_mirrored() -> None:
    world = World()
    world.sitl.store.set("SIM_THR_TAU_R", 0.25)  # as a vehicle file's [thrusters] would
    changed = world.start()
    assert [(decode_char_field(m.param_id), m.param_value) for m in changed] == [
        ("SIM_THR_TAU_R", 0.25)]
    read, _ = world.gcs(mavlink.MAVLink_param_request_read_message(1, 1, b"SIM_THR_TAU_R", -1))
    assert [m.param_value for m in read] == [0.25]


def test_a_set_before_a_sitl_is_heard_is_refused_at_once() -> None:
    world = World()
    at_once, to_sitl = world.gcs(param_set("SIM_THR_EFF_U", 0.5))
    assert to_sitl == []
    assert joined_statustexts(at_once) == [
        "PARAM_SET SIM_THR_EFF_U refused: no SITL heard yet"]
    assert [m.param_value for m in at_once if m.get_type() == "PARAM_VALUE"] == [1.0]


def test_the_autopilots_own_parameters_are_unchanged() -> None:
    world = World()
    world.start()
    replies, to_sitl = world.gcs(param_set("WP_SPEED", 0.7))
    assert to_sitl == []
    (value,) = [m for m in replies if m.get_type() == "PARAM_VALUE"]
    assert (value.param_index, value.param_count) == (
        world.node.params.index_of("WP_SPEED"), len(world.node.params) + N_SIM)


# --- the vehicle file's [thrusters] ----------------------------------------------------------


def ropos_dict(**thrusters: object) -> dict:
    data = tomllib.loads(open(ROPOS.model.source, encoding="utf-8").read())
    if thrusters:
        data["thrusters"] = thrusters
    return data


def test_bundled_vehicles_have_ideal_thrusters() -> None:
    for name in bundled_vehicle_names():
        assert load_vehicle(name).thrusters == IDEAL_THRUSTERS


def test_thrusters_table_gives_the_sim_defaults() -> None:
    vehicle = vehicle_from_dict(ropos_dict(surge_time_constant_s=0.4, yaw_rate_Nm_s=800,
                                           surge_deadband_N=20.0), "x.toml").model
    defaults = {s.name: s.default for s in sim_param_specs(vehicle)}
    assert (defaults["SIM_THR_TAU_U"], defaults["SIM_THR_RATE_R"], defaults["SIM_THR_DB_U"],
            defaults["SIM_THR_TAU_R"]) == (0.4, 800.0, 20.0, 0.0)


@pytest.mark.parametrize(("table", "error"), [
    ({"surge_lag_s": 0.3}, "x.toml: unknown key(s) in [thrusters]: surge_lag_s"),
    ({"surge_time_constant_s": -1.0}, "thrusters.surge_time_constant_s = -1 outside [0, 60]"),
    ({"yaw_deadband_Nm": 5001.0}, "thrusters.yaw_deadband_Nm = 5001 outside [0, 5000]"),
    ({"surge_rate_N_s": "fast"}, "thrusters.surge_rate_N_s must be a finite number"),
    ({"surge_rate_N_s": float("inf")}, "thrusters.surge_rate_N_s must be a finite number"),
])
def test_bad_thrusters_tables_are_refused(table: dict, error: str) -> None:
    with pytest.raises(VehicleFileError, match=re.escape(error)):
        vehicle_from_dict(ropos_dict(**table), "x.toml")
