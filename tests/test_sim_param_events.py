"""A SITL's SIM_* change is an event of the ground station's recording, placed at the step the
SITL names: the ground station's real flight loop and recorder, a fake vehicle on in-memory
links saying the texts the SITL's change makes (a sensor's and a thruster's), read back from
the .rrd file."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.missions import trajectory_items
from groundstation.recording import read_recording
from groundstation.session import run_mission
from tests.test_flight_loop import DT_S, LABELS, connection, fake
from wire.sim_params import change_step, change_text

DVL = change_text("SIM_DVL_FAIL", 1.0, 13)
THRUST = change_text("SIM_THR_EFF_U", 0.5, 20)


def test_the_change_text_names_its_step_and_nothing_else_does() -> None:
    assert DVL == "SITL: SIM_DVL_FAIL = 1 from step 13"
    assert (change_step(DVL), change_step(THRUST)) == (13, 20)
    assert change_step("halfway") is None
    assert change_step("PARAM_SET SIM_DVL_DROP refused: 1 means the sensor never works") is None


def test_sim_changes_are_events_at_the_step_they_are_in_force(tmp_path: Path) -> None:
    # said after step 14's record (a text comes a step or more after the set), after step 20's,
    # and an ordinary text after step 25's, placed at its arrival as before
    vehicle = fake(texts={14: DVL, 20: THRUST, 25: "halfway"})
    out = tmp_path / "events.rrd"
    conn = connection(vehicle)
    try:
        run_mission(conn, trajectory_items("linear"), out, LABELS, with_truth=True)
    finally:
        conn.close()
    data = read_recording(out)
    assert data.event_texts == [DVL, THRUST, "halfway"]
    assert [e.sim_time_s for e in data.events] == pytest.approx([13 * DT_S, 20 * DT_S,
                                                                 25 * DT_S])
