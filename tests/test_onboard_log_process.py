"""The onboard log through the real processes: MAVProxy (its interactive console, driven with
pexpect as in tests/test_stock_mavproxy.py) flies a mission on `python -m sitl` and
`python -m autopilot`, disarms, and fetches the flight's log with its stock `log list` and
`log download N FILE`. The file it writes must be the autopilot's, byte for byte, and a
recording the ground station reads (`groundstation report`). `python -m groundstation logs`,
on a second link of the same autopilot, downloads the same bytes and erases the logs (the
tests run in this file's order: the erase is last)."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pexpect
import pytest

from groundstation.recording import read_recording
from groundstation.report import report
from tests.process_helpers import ROOT, spawned, start_autopilot, start_sitl
from tests.test_stock_mavproxy import (
    CONSOLE_TIMEOUT_S,
    MAVPROXY,
    SPEED_M_S,
    SQUARE_NE_M,
    Console,
    fly_with_mavproxy,
    free_udp_port,
    poll,
    write_wpl,
)

# the square's three legs at SPEED_M_S (tests/test_stock_mavproxy.py's mission)
MISSION_S = 3 * 20.0 / SPEED_M_S
assert len(SQUARE_NE_M) == 4


@dataclass
class Flown:
    console: Console
    log_dir: Path
    tmp: Path
    api_port: int  # where `groundstation logs` listens (the autopilot's second link)


def groundstation_logs(flown: Flown, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", "logs", *args, "--listen",
         f"127.0.0.1:{flown.api_port}"], capture_output=True, text=True, cwd=ROOT, timeout=300)


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flown]:
    """A MAVProxy session on a vehicle that has flown the square and disarmed."""
    tmp = tmp_path_factory.mktemp("onboard-log")
    mission_file = tmp / "square.txt"
    write_wpl(mission_file)
    log_dir = tmp / "logs"
    port, api_port = free_udp_port(), free_udp_port()
    with spawned() as spawn:
        _, sitl_port = start_sitl(spawn)
        child = pexpect.spawn(
            str(MAVPROXY), [f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp}"],
            cwd=str(tmp), encoding="utf-8", codec_errors="replace", timeout=CONSOLE_TIMEOUT_S,
            env={"PATH": str(MAVPROXY.parent) + ":/usr/bin:/bin", "HOME": str(tmp),
                 "TERM": "dumb"})
        child.logfile_read = (tmp / "console.txt").open("w", encoding="utf-8")
        console = Console(child)
        try:
            console.expect("Waiting for heartbeat")
            start_autopilot(spawn, sitl_port, port, api_port, "--log-dir", str(log_dir))
            # a parameter changed in flight: its STATUSTEXT is one of the log's events
            fly_with_mavproxy(console, mission_file, lambda c: c.run(
                "param set FS_GCS_TMO 6", r"AP: FS_GCS_TMO = 6"))
            # the writer closes the flight's file after the disarmed step, then names it
            poll(lambda: (log_dir / "00000001.rrd").exists(), CONSOLE_TIMEOUT_S,
                 "the flight's log to be closed")
            yield Flown(console, log_dir, tmp, api_port)
        finally:
            child.terminate(force=True)
            child.close()
            child.logfile_read.close()


def test_log_list_names_the_flight_with_its_size(flown: Flown) -> None:
    size = (flown.log_dir / "00000001.rrd").stat().st_size
    match = flown.console.run("log list", r"Log (\d+)\s+numLogs (\d+) lastLog (\d+) size (\d+)")
    assert [int(g) for g in match.groups()] == [1, 1, 1, size]


def test_log_download_is_the_file_on_disk_and_a_readable_recording(flown: Flown) -> None:
    on_disk = (flown.log_dir / "00000001.rrd").read_bytes()
    out = flown.tmp / "fetched.rrd"
    flown.console.run("log list", r"Log 1\s+numLogs 1")  # MAVProxy downloads what it listed
    flown.console.run(f"log download 1 {out}", rf"Finished downloading {out} "
                      rf"\({len(on_disk)} bytes", timeout_s=120)
    assert out.read_bytes() == on_disk
    data = read_recording(out)
    steps = data.scalars["qv/K"].step
    # arm to disarm: at least the whole mission, at the SITL's 30 ms step
    assert len(steps) >= MISSION_S / 0.03
    assert data.run_info["trajectory"] == "log 1"
    assert {"armed in MANUAL", "mode AUTO", "FS_GCS_TMO = 6", "disarmed"} <= set(data.event_texts)
    assert any(t.startswith("Mission complete") for t in data.event_texts)
    assert data.run_info["params"]["FS_GCS_TMO"] == 5  # as it was at arming (the default)
    (summary,) = report([out])
    assert summary["steps"] == len(steps) and summary["telemetry_samples"] == len(steps)


def test_groundstation_logs_download_is_the_file_on_disk_too(flown: Flown) -> None:
    on_disk = (flown.log_dir / "00000001.rrd").read_bytes()
    listed = groundstation_logs(flown, "list")
    assert listed.returncode == 0, listed.stderr
    assert listed.stdout.splitlines()[1].split()[:2] == ["1", str(len(on_disk))]
    out = flown.tmp / "by-groundstation.rrd"
    got = groundstation_logs(flown, "download", "1", "--out", str(out))
    assert got.returncode == 0, got.stderr
    assert out.read_bytes() == on_disk
    assert f"{len(on_disk):,} / {len(on_disk):,} bytes (100%)" in got.stderr


def test_groundstation_logs_erase_leaves_none(flown: Flown) -> None:
    erased = groundstation_logs(flown, "erase")
    assert erased.returncode == 0, erased.stderr
    assert not (flown.log_dir / "00000001.rrd").exists()
    flown.console.run("log list", r"No logs")
