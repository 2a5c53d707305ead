"""A MAVProxy-flown mission, recorded by `python -m groundstation record` as an observer, is
the onboard log of the same flight, sample for sample: real `python -m sitl`, `python -m
autopilot` and MAVProxy (its interactive console, driven with pexpect as in
tests/test_stock_mavproxy.py) uploading tests/test_stock_mavproxy.py's square, arming in
MANUAL, flying AUTO to the mission's end and disarming. The observer shares the autopilot with
MAVProxy both ways a user would: on the autopilot's second ground-station link (two `--gcs`
links, as its default 14550 and 14540), or on MAVProxy's own link through MAVProxy
(`--out`, the autopilot with one link). The log is then fetched the way a user fetches it
(`python -m groundstation logs download`, where the observer listened).

Both are arm to disarm (the observer's steps are `run_bounds.FlightBounds`'); the comparison is
tests/test_onboard_log_equal.py's (`log_holds_samples`: every step and time equal, the log's
float64 value rounded to float32 the observer's DEBUG_FLOAT_ARRAY value), and here the steps
are the same both ways too: nothing of the flight is missing from either.
"""

from __future__ import annotations

import json
import os
import re
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pexpect
import pytest

from groundstation.recording import read_recording
from tests.process_helpers import ROOT, spawned, start_autopilot, start_sitl
from tests.test_observer import static_entities
from tests.test_onboard_log_equal import LOG_CLOSE_S, TELEMETRY_PATHS, log_holds_samples
from tests.test_stock_mavproxy import (
    CONSOLE_TIMEOUT_S,
    MAVPROXY,
    ROWS,
    Console,
    fly_with_mavproxy,
    free_udp_port,
    poll,
    write_wpl,
)

# the square at 1 m/s is some 70 s of simulated time: at --speed 0 on a loaded 2-core machine
# the SITL and the autopilot step it in well under this (tests/test_stock_mavproxy.py's bound)
DOWNLOAD_S = 300.0  # some 1.5 MB over LOG_DATA: 20 s at the 70 kB/s docs/usage.md measured


class Stderr:
    """What a child has printed on stderr, kept whole: each wait sees every line since the
    start (a line read with an earlier one is not lost to the next wait)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc, self.seen = proc, b""

    def wait_for(self, pattern: bytes, timeout_s: float) -> re.Match[bytes]:
        deadline = time.monotonic() + timeout_s
        while (match := re.search(pattern, self.seen)) is None:
            left_s = deadline - time.monotonic()
            ready = select.select([self.proc.stderr], [], [], max(0.0, left_s))[0]
            chunk = os.read(self.proc.stderr.fileno(), 4096) if ready else b""
            if not chunk:
                raise AssertionError(f"no {pattern!r} on stderr within {timeout_s:g} s: "
                                     f"{self.seen.decode(errors='replace')}")
            self.seen += chunk
        return match


@pytest.mark.parametrize("route", ["autopilot link", "MAVProxy --out"])
def test_the_observers_recording_of_a_mavproxy_flight_is_its_onboard_log(
        tmp_path: Path, route: str) -> None:
    mission_file, log_dir = tmp_path / "square.txt", tmp_path / "logs"
    out, fetched = tmp_path / "observed.rrd", tmp_path / "log1.rrd"
    write_wpl(mission_file)
    mavproxy_port, observer_port = free_udp_port(), free_udp_port()
    with spawned() as spawn:
        _, sitl_port = start_sitl(spawn)
        observer = spawn("groundstation", "record", "--out", str(out), "--json", "--listen",
                         f"127.0.0.1:{observer_port}", stdout=subprocess.PIPE)
        said = Stderr(observer)
        said.wait_for(rb"waiting for the vehicle's HEARTBEAT", CONSOLE_TIMEOUT_S)
        through_mavproxy = route == "MAVProxy --out"
        out_link = [f"--out=udpout:127.0.0.1:{observer_port}"] if through_mavproxy else []
        second_link = [] if through_mavproxy else ["--gcs", f"udpout:127.0.0.1:{observer_port}"]
        child = pexpect.spawn(
            str(MAVPROXY), [f"--master=udpin:127.0.0.1:{mavproxy_port}",
                            f"--state-basedir={tmp_path}", *out_link],
            cwd=str(tmp_path), encoding="utf-8", codec_errors="replace",
            timeout=CONSOLE_TIMEOUT_S,
            env={"PATH": str(MAVPROXY.parent) + ":/usr/bin:/bin", "HOME": str(tmp_path),
                 "TERM": "dumb"})
        child.logfile_read = (tmp_path / "console.txt").open("w", encoding="utf-8")
        console = Console(child)
        try:
            console.expect("Waiting for heartbeat")  # its socket is bound
            start_autopilot(spawn, sitl_port, mavproxy_port, None, *second_link, "--log-dir",
                            str(log_dir))
            said.wait_for(rb"waiting for the vehicle to arm", CONSOLE_TIMEOUT_S)
            fly_with_mavproxy(console, mission_file)
            said.wait_for(rb"disarmed at step \d+: the flight is recorded", CONSOLE_TIMEOUT_S)
            assert observer.wait(timeout=LOG_CLOSE_S) == 0, said.seen
            summary = json.loads(observer.stdout.read())
            poll(lambda: (log_dir / "00000001.rrd").exists(), LOG_CLOSE_S,
                 "the flight's log to be closed")
            if through_mavproxy:  # the file itself: its download is the link case's (and
                fetched = log_dir / "00000001.rrd"  # tests/test_onboard_log_process.py's)
            else:
                got = subprocess.run(
                    [sys.executable, "-m", "groundstation", "logs", "download", "1", "--out",
                     str(fetched), "--listen", f"127.0.0.1:{observer_port}"],
                    capture_output=True, text=True, cwd=ROOT, timeout=DOWNLOAD_S)
                assert got.returncode == 0, got.stderr
        finally:
            child.terminate(force=True)
            child.close()
            child.logfile_read.close()
    # what the observer said: the arming it waited for, and the mission it read in AUTO
    for line in (rb"armed at step \d+", f"the mission in force: {len(ROWS)} items".encode()):
        assert re.search(line, said.seen), line

    observed, onboard = read_recording(out), read_recording(fetched)
    assert log_holds_samples(onboard, observed) > 0
    for path in sorted(TELEMETRY_PATHS):  # and the same samples, not only some of them
        np.testing.assert_array_equal(observed.scalars[path].step, onboard.scalars[path].step,
                                      err_msg=path)
    steps = observed.scalars["qv/K"].step
    # arm to disarm, none lost: the square's 60 s of legs and its approach, at 30 ms a step
    assert len(steps) == observed.run_info["steps"] == summary["steps"] > 60.0 / 0.03
    assert observed.run_info["telemetry_lost"] == 0
    assert summary["trajectory"] == "observed" and summary["controller"] == "qv"
    assert "map/desired_path" in static_entities(out)
    # the vehicle's texts from the arming on, in the log's order (the log adds its own events:
    # "armed in MANUAL", "mission item N reached", ...)
    texts = observed.event_texts[observed.event_texts.index("Armed"):]
    assert texts == [t for t in onboard.event_texts if t in set(texts)]
    assert {"Mode AUTO", "Disarmed"} <= set(texts)
