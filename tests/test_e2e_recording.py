"""End to end, what the recordings and the summaries say: `demo --connect` streaming to a real
Rerun gRPC receiver while its file is written, the seed's NED reading of the kinetic-energy
split recomputed from the recorded state, and a run that does not converge read as "not
settled" by the summary, `report` and the paper table."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.summary import NOT_SETTLED, SUMMARY_KEYS
from groundstation.client import VehicleConnection
from groundstation.missions import trajectory_items
from groundstation.paper import paper_table
from groundstation.processes import sitl_and_autopilot
from groundstation.recording import RecordingData, read_recording
from groundstation.session import run_mission
from tests.live_viewer import rerun_receiver, wait_for

ROOT = Path(__file__).resolve().parent.parent
EPS32 = float(np.finfo(np.float32).eps)
DEMO_STEPS = 10000  # seed Sec. 4: the sine for 300 s at dt = 0.03 s


def comparable(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("wall_time_s", "rrd")}


def _received(path: Path) -> RecordingData | None:
    try:
        data = read_recording(path)
    except (OSError, ValueError, RuntimeError):
        return None  # the receiver is still writing
    # run/info with the step count is the last thing the ground station logs
    return data if data.run_info.get("steps") == DEMO_STEPS else None


@pytest.fixture(scope="module")
def live_demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path, RecordingData]:
    """`groundstation demo --connect URL`, with a real gRPC receiver at URL: the demo's summary,
    its file, and what the receiver got."""
    tmp = tmp_path_factory.mktemp("live")
    out, received = tmp / "demo.rrd", tmp / "received.rrd"
    with rerun_receiver(received, tmp / "rerun.log") as (url, _):
        proc = subprocess.run(
            [sys.executable, "-m", "groundstation", "demo", "--out", str(out), "--json",
             "--connect", url],
            capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert proc.returncode == 0, proc.stderr
        live = wait_for(lambda: _received(received), 60.0, "the demo's rows at the receiver")
    assert "live view" not in proc.stderr  # the viewer was there all along
    return json.loads(proc.stdout), out, live


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_demo_connect_streams_the_recording_live_and_writes_it_whole(
        live_demo: tuple[dict, Path, RecordingData]) -> None:
    summary, out, live = live_demo
    assert summary["steps"] == summary["telemetry_samples"] == DEMO_STEPS
    data = read_recording(out)
    assert data.run_info["steps"] == DEMO_STEPS  # the file is complete
    assert set(live.scalars) == set(data.scalars)
    for path, series in data.scalars.items():
        np.testing.assert_array_equal(live.scalars[path].step, series.step, err_msg=path)
        np.testing.assert_array_equal(live.scalars[path].values, series.values, err_msg=path)
    assert live.event_texts == data.event_texts
    assert any("Mission complete" in text for text in live.event_texts)
    report = subprocess.run([sys.executable, "-m", "groundstation", "report", str(out),
                             "--json"], capture_output=True, text=True, check=True, cwd=ROOT)
    assert comparable(json.loads(report.stdout)) == comparable(summary)


def test_connect_without_a_viewer_stops_before_anything_starts(tmp_path: Path) -> None:
    with socket.socket() as probe:  # a port on which, once closed, nothing listens
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "never.rrd"
    proc = subprocess.run(
        [sys.executable, "-m", "groundstation", "demo", "--out", str(out), "--connect",
         f"rerun+http://127.0.0.1:{port}/proxy"],
        capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 1
    assert f"no Rerun viewer answers at 127.0.0.1:{port}" in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


def test_the_ned_reading_is_the_recorded_states_own(
        live_demo: tuple[dict, Path, RecordingData]) -> None:
    """K1, K2 of the seed's reading are N_i/2 times the squares of (x_r', y_r') = R(psi)(u_r,
    v_r) (docs/theory.md), and K3 = N3 r^2 / 2 in both readings: recomputed here from the
    recorded psi, u_r, v_r, r and the model constants N the run reported."""
    summary, out, _ = live_demo
    data = read_recording(out).scalars
    n1, n2, n3 = summary["N"]
    psi, u, v, r = (data[f"state/{name}"].values for name in ("psi", "u_r", "v_r", "r"))
    north = np.cos(psi) * u - np.sin(psi) * v
    east = np.sin(psi) * u + np.cos(psi) * v
    # Everything crossed the wire as float32, each value to half an ulp: K itself, and psi,
    # u_r, v_r, r, which move x_r', y_r' by up to eps/2 (|u| + |v| + |psi| speed) and K_i by
    # N_i times that times the velocity. Four times that bound, no more.
    speed = np.abs(u) + np.abs(v)
    velocity_error = 0.5 * EPS32 * speed * (1.0 + np.abs(psi))
    expected = {
        "ned_reading/K1": (0.5 * n1 * north**2, n1 * np.abs(north) * velocity_error),
        "ned_reading/K2": (0.5 * n2 * east**2, n2 * np.abs(east) * velocity_error),
        "qv/K3": (0.5 * n3 * r**2, n3 * r**2 * 0.5 * EPS32),
    }
    for path, (value, propagated) in expected.items():
        recorded = data[path].values
        tol = 4.0 * (0.5 * EPS32 * np.abs(value) + propagated)
        worst = np.max(np.abs(recorded - value) - tol)
        assert worst <= 0.0, (path, worst)
    # the energy is really split differently from eq. 44's: not a relabelling of qv/K1, qv/K2
    assert abs(summary["mean_K_ned_J"][0] - summary["mean_K_J"][0]) > 500.0
    # and its means are the in-process measurement the issue quotes (ROPOS sine, QV), to the
    # digits it gives: [694, 1730, 6.5] J
    for value, text in zip(summary["mean_K_ned_J"], ("694", "1730", "6.5"), strict=True):
        half_digit = 0.5 * 10.0 ** -len(text.partition(".")[2])
        assert abs(value - float(text)) <= half_digit, summary["mean_K_ned_J"]


def test_a_run_that_does_not_converge_reads_not_settled(tmp_path: Path) -> None:
    """The first 10 s of the seed's ROPOS line: the hand point starts about 6 m off, and the
    mission is over long before the error is inside 0.2 m (about 35 s on the whole line)."""
    items = trajectory_items("linear")[:5]  # home, p_d(0), the speed, p_d(5 s), p_d(10 s)
    out = tmp_path / "short.rrd"
    labels = {"vehicle": "ropos", "trajectory": "linear", "controller": "qv"}
    conn = VehicleConnection(("127.0.0.1", 0))
    try:
        with sitl_and_autopilot("ropos", "qv", conn.port):
            summary = run_mission(conn, items, out, labels)
    finally:
        conn.close()
    assert summary["sim_time_s"] == pytest.approx(10.0, abs=0.03)
    data = read_recording(out).scalars
    final_error = np.hypot(data["errors/position/x"].values[-1],
                           data["errors/position/y"].values[-1])
    assert final_error > 0.2  # outside both bands at the end, by the recording itself
    assert summary["settle_time_s"] is None and summary["settle_time_0.2m_s"] is None

    as_json = subprocess.run([sys.executable, "-m", "groundstation", "report", str(out),
                              "--json"], capture_output=True, text=True, check=True, cwd=ROOT)
    reported = json.loads(as_json.stdout)
    assert tuple(reported) == SUMMARY_KEYS
    assert reported["settle_time_s"] is None and reported["settle_time_0.2m_s"] is None
    as_text = subprocess.run([sys.executable, "-m", "groundstation", "report", str(out)],
                             capture_output=True, text=True, check=True, cwd=ROOT).stdout
    rows = {line.split()[0]: line.split(None, 1)[1] for line in as_text.splitlines()}
    assert rows["settle_time_s"] == rows["settle_time_0.2m_s"] == NOT_SETTLED
    row = next(" ".join(line.split()) for line in paper_table([summary]).splitlines()
               if line.startswith("ropos linear qv"))
    assert row.startswith(f"ropos linear qv ~40 {NOT_SETTLED} {NOT_SETTLED} ")
