"""Kept parameters through stock MAVProxy (its real console, pexpect) and the real processes:
a `param set` outlives a restart of the autopilot; a `param save` file, `param load`ed into a
fresh autopilot with another kept file, gives its values back over PARAM_VALUE; a kept file the
table refuses stops the autopilot at start, naming the file and the line; one that cannot be
written is said (stderr, STATUSTEXT) and counted, the value staying in force.

The values expected are the ones set here; the kept file is read with the project's reader and
MAVProxy's own prints (`NAME = %.7f` for a fetched PARAM_VALUE, `Loaded N parameters from FILE
(changed M)` from pymavlink's mavparm).
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pexpect
import pytest

from autopilot.param_file import read_param_file
from autopilot.param_table import param_specs
from autopilot.state_dir import default_params_file
from groundstation.client import VehicleConnection
from tests.process_helpers import ROOT, read_stderr_until, spawned, start_autopilot, start_sitl
from tests.test_stock_mavproxy import (
    CONSOLE_TIMEOUT_S,
    MAVPROXY,
    Console,
    free_udp_port,
)
from wire.sim_params import sim_param_specs
from wire.vehicle import load_vehicle, load_vehicle_file

SPECS = param_specs("qv", load_vehicle_file("ropos"))
COUNT = len(SPECS) + len(sim_param_specs(load_vehicle("ropos")))  # the SITL's SIM_* listed too
# values a float32 carries exactly, none of them a default (CTRL_KV_X 4, CTRL_KI_Y 0.25,
# WP_SPEED 0.5, FS_GCS_ENABLE 1)
SET = {"CTRL_KV_X": 2.5, "CTRL_KI_Y": 0.125, "WP_SPEED": 0.75, "FS_GCS_ENABLE": 2.0}


@contextmanager
def mavproxy_console(tmp: Path, port: int) -> Iterator[Console]:
    tlog = tmp / "mav.tlog"
    child = pexpect.spawn(
        str(MAVPROXY),
        [f"--master=udpin:127.0.0.1:{port}", f"--logfile={tlog}", f"--state-basedir={tmp}"],
        cwd=str(tmp), encoding="utf-8", codec_errors="replace", timeout=CONSOLE_TIMEOUT_S,
        env={"PATH": str(MAVPROXY.parent) + ":/usr/bin:/bin", "HOME": str(tmp), "TERM": "dumb"},
    )
    child.logfile_read = (tmp / "console.txt").open("w", encoding="utf-8")
    try:
        console = Console(child)
        console.expect("Waiting for heartbeat")  # its socket is bound
        yield console
    finally:
        child.terminate(force=True)
        child.close()
        child.logfile_read.close()


def stop(proc: subprocess.Popen, console: Console) -> None:
    """SIGTERM the autopilot; return once it has exited and MAVProxy has said its link is down
    (nothing heard for its `timeout` setting, 5 s), so that its next "link 1 OK" can only be
    a restarted autopilot's: MAVProxy (udpin) then answers the new address."""
    proc.terminate()
    assert proc.wait(timeout=30) == 143  # SIGTERM's exit status (wire.shutdown)
    console.expect(r"link 1 down")


def fetched(console: Console, name: str) -> float:
    """`param fetch NAME`: the value of the PARAM_VALUE that answers it."""
    return float(console.run(f"param fetch {name}", rf"{name} = (-?[\d.]+)").group(1))


def set_all(console: Console) -> None:
    for name, value in SET.items():
        console.run(f"param set {name} {value}", rf"AP: {name} = {re.escape(f'{value:g}')}")


def test_param_set_is_back_after_a_restart(tmp_path: Path) -> None:
    kept = default_params_file(0)  # the suite gives this test its own state home
    port = free_udp_port()
    with spawned() as spawn, mavproxy_console(tmp_path, port) as console:
        _, sitl_port = start_sitl(spawn)
        first = start_autopilot(spawn, sitl_port, port)
        console.expect(r"Detected vehicle 1:1 on link 0")
        console.expect(r"Received \d+ parameters", timeout_s=60)
        set_all(console)
        stop(first, console)
        assert read_param_file(kept, SPECS) == SET  # on disk before the process exited
        second = start_autopilot(spawn, sitl_port, port)
        read_stderr_until(second, rb"parameters: (4) kept in " + str(kept).encode())
        console.expect(r"link 1 OK")
        for name, value in SET.items():  # each the value of the new process's PARAM_VALUE
            assert fetched(console, name) == value, name


def test_param_save_then_param_load_into_a_fresh_autopilot(tmp_path: Path) -> None:
    saved = tmp_path / "saved.parm"
    port = free_udp_port()
    with spawned() as spawn, mavproxy_console(tmp_path, port) as console:
        _, sitl_port = start_sitl(spawn)
        first = start_autopilot(spawn, sitl_port, port, None, "--params", str(tmp_path / "a"))
        console.expect(r"Detected vehicle 1:1 on link 0")
        console.expect(r"Received \d+ parameters", timeout_s=60)
        set_all(console)
        console.run(f"param save {saved}", rf"Saved {COUNT} parameters to")
        stop(first, console)
        fresh = tmp_path / "b.parm"  # another kept file, not there yet: the table's defaults
        second = start_autopilot(spawn, sitl_port, port, None, "--params", str(fresh))
        console.expect(r"link 1 OK")
        console.run("param fetch", rf"Received {COUNT} parameters")  # MAVProxy sees defaults
        assert fetched(console, "CTRL_KV_X") == 4.0
        console.run(f"param load {saved}",
                    rf"Loaded {COUNT} parameters from {re.escape(str(saved))} "
                    rf"\(changed {len(SET)}\)")
        for name, value in SET.items():
            assert fetched(console, name) == value, name
        second.terminate()
        assert second.wait(timeout=30) == 143
    assert read_param_file(fresh, SPECS) == SET


def test_a_kept_file_the_table_refuses_stops_the_autopilot_naming_the_line(
        tmp_path: Path) -> None:
    kept = tmp_path / "kept.parm"
    text = "CTRL_KV_X 2.5\nCTRL_KP_X 20000\n"  # CTRL_KP_X's range is [1e-06, 10000]
    kept.write_text(text, encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "autopilot", "--params", str(kept)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"autopilot: {kept}: line 2: CTRL_KP_X: 20000 outside "
                                   "[1e-06, 10000]")
    assert kept.read_text(encoding="utf-8") == text


@pytest.mark.parametrize("defaults", [["--defaults", "A,B"],
                                      ["--defaults", "A", "--defaults", "B"]])
def test_an_unknown_name_in_a_defaults_file_stops_the_autopilot(
        tmp_path: Path, defaults: list[str]) -> None:
    (tmp_path / "A").write_text("CTRL_KV_X 2\nCTRL_KP_X 2\n", encoding="utf-8")
    (tmp_path / "B").write_text("CTRL_KP_X 3\nBAD_NAME 1\n", encoding="utf-8")
    args = [a if a.startswith("--") else ",".join(str(tmp_path / p) for p in a.split(","))
            for a in defaults]
    proc = subprocess.run([sys.executable, "-m", "autopilot", *args, "--params",
                           str(tmp_path / "kept.parm")],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    # A read whole, then B refused at its line 2: nothing of either is flown
    assert proc.stderr.strip() == f"autopilot: {tmp_path / 'B'}: line 2: no parameter " \
                                  "BAD_NAME; this autopilot's are listed in docs/protocol.md"


def test_a_kept_file_that_cannot_be_written_is_said_and_counted(tmp_path: Path) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("", encoding="utf-8")  # a file where the kept file's directory should be
    kept = blocker / "params.parm"
    conn = VehicleConnection(("127.0.0.1", 0))
    try:
        with spawned() as spawn:
            _, sitl_port = start_sitl(spawn)
            proc = start_autopilot(spawn, sitl_port, conn.port, None, "--params", str(kept))
            conn.wait_vehicle()
            assert conn.set_param("CTRL_KV_X", 2.5) == 2.5  # in force, though not kept
            line = read_stderr_until(proc, rb"autopilot: (parameters not kept: .*)\n")
            # the reason (tests/test_param_file.py) is cut with a long path: 120 characters said
            assert line.decode().startswith(f"parameters not kept: {kept}: ")
            assert line.endswith(b"(dropped; counted in ERR_PARAM)")
            conn.wait_for(lambda m: any(t.startswith("parameters not kept: ")
                                        for t in conn.statustexts), 10.0, "the STATUSTEXT")
            assert conn.read_param("CTRL_KV_X") == 2.5
    finally:
        conn.close()
