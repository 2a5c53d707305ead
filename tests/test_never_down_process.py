"""The loop never dies, with real processes on 127.0.0.1 free ports: the issue's GUIDED target of
3.4e38 m leaves the autopilot running and answering, and a target at float32's edge is flown
with every per-step record packing; each of the three processes exits 128 + N after signal N
(143 SIGTERM, 130 SIGINT, the shell's convention), also with the signing timestamp saver's
thread running; a signal the kernel gives another thread still wakes the loop at once."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.client import VehicleConnection
from tests.process_helpers import (
    ROOT,
    read_port,
    read_stderr_until,
    spawned,
    start_autopilot,
    start_sitl,
)
from tests.test_e2e_signing import make_key
from wire.codec import MavlinkMessage, mavlink

m = mavlink
TIMEOUT_S = 30.0
FLOAT32_MAX = (2 - 2**-23) * 2.0**127  # IEEE 754 binary32's largest finite value
MASK = 0b110111111000  # position only


def texts_since(conn: VehicleConnection, since: int, needle: str) -> str:
    """The first STATUSTEXT after the first `since` that holds `needle`, within TIMEOUT_S."""
    conn.wait_for(lambda msg: any(needle in t for t in conn.statustexts[since:]), TIMEOUT_S,
                  f"a STATUSTEXT with {needle!r}")
    return next(t for t in conn.statustexts[since:] if needle in t)


def steps_later(conn: VehicleConnection, n: int) -> MavlinkMessage:
    """A per-step record n steps after the first one seen from now."""
    first: list[int] = []
    last: list[MavlinkMessage] = []

    def later(msg: MavlinkMessage) -> bool:
        if msg.get_type() != "DEBUG_FLOAT_ARRAY":
            return False
        step = round(msg.data[0])
        first[:] = first or [step]
        last[:] = [msg]
        return step >= first[0] + n

    conn.wait_for(later, TIMEOUT_S, f"{n} more control steps")
    return last[0]


def test_a_3_4e38_guided_target_leaves_the_autopilot_running_and_answering() -> None:
    conn = VehicleConnection(("127.0.0.1", 0))
    with spawned() as spawn:
        try:
            _, sitl_port = start_sitl(spawn)
            autopilot = start_autopilot(spawn, sitl_port, conn.port)
            conn.wait_vehicle()
            conn.set_mode(4)  # ArduSub GUIDED
            conn.arm(True)
            conn.request_step_telemetry()
            steps_later(conn, 1)
            since = len(conn.statustexts)
            conn.send(m.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, m.MAV_FRAME_BODY_NED, MASK, 3.4e38, 3.4e38, 0, 0, 0, 0, 0, 0, 0, 0, 0))
            refused = texts_since(conn, since, "position target")
            assert refused.startswith("position target refused: target ")
            assert conn.read_param("MIS_DIST_1WP") == 1000.0  # it answers
            steps_later(conn, 100)
            # the distance check off, a target at float32's edge in LOCAL_NED: flown toward
            # at full thrust, and every record of it packs and arrives
            assert conn.set_param("MIS_DIST_1WP", 0.0) == 0.0
            since = len(conn.statustexts)
            conn.send(m.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, m.MAV_FRAME_LOCAL_NED, MASK, 3.4e38, 3.4e38, 0, 0, 0, 0, 0, 0, 0, 0, 0))
            record = steps_later(conn, 200)
            assert not [t for t in conn.statustexts[since:] if t.startswith("position target")]
            assert all(math.isnan(v) or abs(v) <= FLOAT32_MAX for v in record.data)
            assert record.data[10] == record.data[11] == pytest.approx(3.4e38, rel=1e-7)
            assert conn.read_param("MIS_DIST_1WP") == 0.0
            assert autopilot.poll() is None, "the autopilot died"
            conn.arm(False)
            autopilot.terminate()
            _, err = autopilot.communicate(timeout=TIMEOUT_S)
            assert autopilot.returncode == 128 + signal.SIGTERM
            assert b"Traceback" not in err, err.decode(errors="replace")
        finally:
            conn.close()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
def test_each_process_exits_128_plus_the_signal(tmp_path: Path, signum: int) -> None:
    """Signed, so the timestamp saver's thread runs beside each main loop."""
    key = str(make_key(tmp_path))
    with spawned() as spawn:
        sitl, sitl_port = start_sitl(spawn, "--signing-key-file", key)
        autopilot = start_autopilot(spawn, sitl_port, 9, None, "--signing-key-file", key)
        read_stderr_until(autopilot, rb"(system id \d+)")  # its loop has begun
        ground = spawn("groundstation", "upload", "linear", "--listen", "127.0.0.1:0",
                       "--signing-key-file", key)
        read_port(ground)  # waiting for a vehicle that never speaks to it
        for proc in (sitl, autopilot, ground):
            assert proc.poll() is None
            proc.send_signal(signum)
            _, err = proc.communicate(timeout=TIMEOUT_S)
            assert proc.returncode == 128 + signum, (proc.args, err.decode(errors="replace"))
            assert b"Traceback" not in err, err.decode(errors="replace")


_OTHER_THREAD = """
import select, signal, sys, threading
from wire.shutdown import stop_requested_flag
stop = stop_requested_flag()
# the signal to another thread than the main one: its handler only runs when the main thread
# executes bytecode, which a wait with no timeout never does unless something wakes it
threading.Thread(target=lambda: signal.pthread_kill(threading.get_ident(), signal.SIGTERM)).start()
select.select([stop.wakeup], [], [])  # no timeout: only the wake-up socket can end it
stop.drain()
print(stop.exit_code, flush=True)
"""


def test_a_signal_given_to_another_thread_wakes_the_main_loop() -> None:
    proc = subprocess.run([sys.executable, "-c", _OTHER_THREAD], cwd=ROOT, capture_output=True,
                          text=True, timeout=TIMEOUT_S, env={"PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(128 + signal.SIGTERM)
