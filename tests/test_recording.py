"""Tests for groundstation.recording: exact round trip through an .rrd file, files left by runs
that were killed (SIGKILL after a flush) or stopped (SIGTERM handler calling close()), and the
live view: the same recording streamed to a real Rerun gRPC receiver."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from groundstation.recording import (
    SIGNALS,
    Recorder,
    RecordingData,
    default_blueprint,
    read_recording,
)
from groundstation.recording.live import LIVE_FLUSH_TIMEOUT_S, release_dropped
from tests.live_viewer import rerun_receiver, wait_for
from wire.records import TELEMETRY

REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 120.0
# every step: the telemetry's signals; truth/current/x on even steps only (truth can be missing)
EVERY_STEP = tuple(s.path for s in SIGNALS if s.record is TELEMETRY)


def _values(path_index: int, steps: np.ndarray) -> np.ndarray:
    """Known, distinct values for each scalar path (qv/K1 is step * 0.5)."""
    if EVERY_STEP[path_index] == "qv/K1":
        return steps * 0.5
    return steps * 0.25 * (path_index + 1) - 3.0 * path_index + np.sin(steps)


def _log_run(rec: Recorder, steps: range, dt: float) -> None:
    for k in steps:
        arr = np.array([k], dtype=np.float64)
        scalars = {p: float(_values(i, arr)[0]) for i, p in enumerate(EVERY_STEP)}
        if k % 2 == 0:
            scalars["truth/current/x"] = 0.1 + k * 1e-3
        t = k * dt
        rec.log_step(
            k,
            t,
            scalars,
            hand_actual_xy=(0.5 * t, 40.0 * np.sin(0.02 * t) + 1.0),
            hand_desired_xy=(0.5 * t, 40.0 * np.sin(0.02 * t)),
            pose_xy_psi=(0.5 * t - 1.0, 40.0 * np.sin(0.02 * t), 0.1),
        )


def _assert_rows(path: Path, n: int, dt: float, *, exact_seconds: bool) -> None:
    data = read_recording(path)
    steps = np.arange(n, dtype=np.int64)
    expected_ns = np.array([round(k * dt * 1e9) for k in range(n)], dtype=np.int64)
    for i, p in enumerate(EVERY_STEP):
        s = data.scalars[p]
        np.testing.assert_array_equal(s.step, steps, err_msg=p)
        np.testing.assert_array_equal(s.sim_time_ns, expected_ns, err_msg=p)
        np.testing.assert_array_equal(s.values, _values(i, steps.astype(np.float64)), err_msg=p)
        if exact_seconds:
            np.testing.assert_array_equal(s.sim_time_s, steps * dt, err_msg=p)
    even = steps[steps % 2 == 0]
    truth = data.scalars["truth/current/x"]
    np.testing.assert_array_equal(truth.step, even)
    np.testing.assert_array_equal(truth.values, 0.1 + even * 1e-3)


@pytest.mark.parametrize(("dt", "exact_seconds"), [(1.0 / 64.0, True), (0.01, False)])
def test_round_trip_is_exact_over_auto_flushes(
    tmp_path: Path, dt: float, exact_seconds: bool
) -> None:
    out = tmp_path / "run.rrd"
    n = 1000
    with Recorder(out, recording_name="round trip", flush_every=128) as rec:
        rec.log_static_path("map/desired_path", np.array([[0.0, 0.0], [500.0, 0.0]]))
        rec.log_event(0.0, "armed")
        _log_run(rec, range(n), dt)
        assert rec.buffered_rows == n % 128  # 7 automatic flushes happened
        rec.log_event(n * dt, "done", level="WARN")
    assert rec.closed
    rec.close()  # idempotent

    _assert_rows(out, n, dt, exact_seconds=exact_seconds)
    data = read_recording(out)
    assert len(data.scalars["qv/K1"]) == n
    np.testing.assert_array_equal(data.scalars["qv/K1"].values, np.arange(n) * 0.5)
    assert data.event_texts == ["armed", "done"]
    assert [e.level for e in data.events] == ["INFO", "WARN"]
    assert [e.sim_time_s for e in data.events] == [0.0, n * dt]
    assert data.recording_name == "round trip"
    assert data.application_id == "uuv_qv_sitl"


def test_close_from_inside_a_flush_finishes_it(tmp_path: Path) -> None:
    """What a signal handler calling close() does when it interrupts a flush."""
    out = tmp_path / "reentrant.rrd"
    rec = Recorder(out, recording_name="reentrant", flush_every=1000)
    _log_run(rec, range(300), 0.1)
    real_send = rec._sink.send_columns
    calls = 0

    def send_then_close(*args: object, **kwargs: object) -> None:
        nonlocal calls
        calls += 1
        real_send(*args, **kwargs)  # type: ignore[arg-type]
        if calls == 3:
            rec.close()

    rec._sink.send_columns = send_then_close  # type: ignore[method-assign]
    rec.flush()
    assert rec.closed
    _assert_rows(out, 300, 0.1, exact_seconds=False)


def test_a_recording_in_a_folder_not_made_yet_is_written(tmp_path: Path) -> None:
    out = tmp_path / "runs" / "new" / "first.rrd"  # `groundstation run --out runs/new/...`
    with Recorder(out, recording_name="new folder") as rec:
        _log_run(rec, range(10), 0.1)
    _assert_rows(out, 10, 0.1, exact_seconds=False)


def test_blueprint_builds() -> None:
    bp = default_blueprint((-50.0, 300.0, -50.0, 50.0))
    assert bp.root_container is not None


def test_a_path_outside_the_signal_table_is_refused(tmp_path: Path) -> None:
    with Recorder(tmp_path / "typo.rrd", recording_name="typo") as rec:
        with pytest.raises(ValueError, match="errors/position/z"):
            rec.log_step(0, 0.0, {"errors/position/z": 1.0}, hand_actual_xy=(0.0, 0.0),
                         hand_desired_xy=(0.0, 0.0), pose_xy_psi=(0.0, 0.0, 0.0))
        assert rec.buffered_rows == 0  # nothing of the refused row is kept


def _received_rows(path: Path, n: int) -> RecordingData | None:
    """The receiver's file read back, once it holds n rows of every signal logged each step
    and the run info logged last (the receiver writes as it receives: a read may meet a
    half-written message)."""
    try:
        data = read_recording(path)
    except (OSError, ValueError, RuntimeError):
        return None
    complete = all(p in data.scalars and len(data.scalars[p]) == n for p in EVERY_STEP)
    return data if complete and data.run_info else None


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the receiver's file has none
def test_a_live_viewer_receives_the_recording_the_file_holds(tmp_path: Path) -> None:
    received = tmp_path / "received.rrd"
    out = tmp_path / "live.rrd"
    n, dt = 1000, 0.01
    with rerun_receiver(received, tmp_path / "rerun.log") as (url, _):
        with Recorder(out, recording_name="live", flush_every=128, live_url=url) as rec:
            rec.log_event(0.0, "armed")
            _log_run(rec, range(n), dt)
            rec.flush()
            rec.log_run_info({"vehicle": "test"})  # after every row
        live = wait_for(lambda: _received_rows(received, n), 30.0, "the rows at the receiver")
    _assert_rows(out, n, dt, exact_seconds=False)  # the file is complete
    _assert_rows(received, n, dt, exact_seconds=False)  # and the viewer got the same rows
    assert live.event_texts == ["armed"]
    assert live.recording_name == "live" and live.run_info == {"vehicle": "test"}
    at_viewer, in_file = rr.chunk.RrdReader(received), rr.chunk.RrdReader(out)
    # one recording, not two, and its layout with it
    assert at_viewer.recordings()[0].recording_id == in_file.recordings()[0].recording_id
    assert at_viewer.blueprints(), "the layout did not reach the viewer"


def test_a_live_viewer_that_goes_away_costs_a_warning_not_the_file(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "orphan.rrd"
    with rerun_receiver(tmp_path / "received.rrd", tmp_path / "rerun.log") as (url, proc):
        rec = Recorder(out, recording_name="orphan", flush_every=200, live_url=url)
        _log_run(rec, range(400), 0.1)
        proc.kill()
        proc.wait(timeout=TIMEOUT_S)
        _log_run(rec, range(400, 800), 0.1)  # two flushes with nobody listening
        rec.close()
    release_dropped()  # the viewer is gone: its stream closes now, not at interpreter exit
    _assert_rows(out, 800, 0.1, exact_seconds=False)
    err = capfd.readouterr().err
    assert err.count(f"live view {url}") == 1, err  # said once, not at every flush
    assert f"{out} is still written in full" in err


def test_a_live_viewer_that_stops_reading_is_dropped_and_holds_nothing_back(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """A viewer that stays connected but reads nothing (suspended): with Rerun's one-stream tee
    it would starve the file and hold close(); here it costs one bounded flush."""
    out = tmp_path / "suspended.rrd"
    n, flush_every = 10_500, 500
    with rerun_receiver(tmp_path / "received.rrd", tmp_path / "rerun.log") as (url, proc):
        rec = Recorder(out, recording_name="suspended", flush_every=flush_every, live_url=url)
        _log_run(rec, range(flush_every), 0.1)  # one flush the viewer takes
        proc.send_signal(signal.SIGSTOP)
        # a recorder that waits for the viewer would wait for ever: wake the viewer after a
        # while, so that such a recorder fails the time check below instead of hanging
        wake = threading.Timer(10 * LIVE_FLUSH_TIMEOUT_S, proc.send_signal, (signal.SIGCONT,))
        wake.start()
        started = time.monotonic()
        try:
            _log_run(rec, range(flush_every, n), 0.1)  # 20 more flushes
            rec.close()
        finally:
            wake.cancel()
        took_s = time.monotonic() - started
    release_dropped()  # the viewer is gone: its stream closes now, not at interpreter exit
    _assert_rows(out, n, 0.1, exact_seconds=False)
    err = capfd.readouterr().err
    assert err.count(f"live view {url}") == 1, err
    # waiting for the viewer at every flush would take 20 x LIVE_FLUSH_TIMEOUT_S
    assert took_s < 5 * LIVE_FLUSH_TIMEOUT_S, took_s


_CHILD = textwrap.dedent(
    """
    import select, signal, socket, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_recording import _log_run
    from groundstation.recording import Recorder

    out, n, mode = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    rec = Recorder(out, recording_name="child", flush_every=500)

    def on_sigterm(signum, frame):
        rec.log_event(-1.0, "SIGTERM", level="WARN")
        rec.close()
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, on_sigterm)
    # Python's own SIGINT handler (KeyboardInterrupt), even where the child was started with
    # SIGINT ignored (a background job of a shell), which Python would otherwise keep
    signal.signal(signal.SIGINT, signal.default_int_handler)
    _log_run(rec, range(n), 0.1)
    if mode == "flush":
        rec.flush()
    print("ready", flush=True)
    if mode == "continue":  # keep logging until the signal arrives
        k = n
        while True:
            _log_run(rec, range(k, k + 1), 0.1)
            k += 1
    # not signal.pause(): beside Rerun's threads the kernel may give the signal to one of
    # them, and pause() in the main thread would never return; the wake-up socket is written
    # whichever thread takes it, and the handler runs once select has returned
    bell, wake = socket.socketpair()
    wake.setblocking(False)
    signal.set_wakeup_fd(wake.fileno())
    while True:
        select.select([bell], [], [])
        bell.recv(64)
    """
)


def _start_child(tmp_path: Path, out: Path, n: int, mode: str) -> subprocess.Popen[str]:
    script = tmp_path / "child.py"
    script.write_text(_CHILD.format(tests=str(REPO / "tests")))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, str(script), str(out), str(n), mode],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=REPO,
        env=env,
    )
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], TIMEOUT_S)
    if not ready:
        proc.kill()
        pytest.fail("child did not report ready")
    assert proc.stdout.readline().strip() == "ready"
    return proc


def test_sigterm_handler_close_keeps_every_logged_row(tmp_path: Path) -> None:
    out = tmp_path / "sigterm.rrd"
    n = 1200  # two automatic flushes (500, 1000) and 200 rows still buffered at the signal
    proc = _start_child(tmp_path, out, n, "pause")
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=TIMEOUT_S) == 0
    _assert_rows(out, n, 0.1, exact_seconds=False)
    data = read_recording(out)
    assert data.event_texts == ["SIGTERM"]


def test_sigterm_while_logging_leaves_a_gapless_file(tmp_path: Path) -> None:
    out = tmp_path / "sigterm_busy.rrd"
    n = 1200
    proc = _start_child(tmp_path, out, n, "continue")
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=TIMEOUT_S) == 0
    data = read_recording(out)
    logged = len(data.scalars["qv/K1"])
    assert logged >= n  # everything logged before "ready", plus what came before the signal
    _assert_rows(out, logged, 0.1, exact_seconds=False)


def test_ctrl_c_without_handler_keeps_every_logged_row(tmp_path: Path) -> None:
    """SIGINT raises KeyboardInterrupt; the atexit hook closes the recorder."""
    out = tmp_path / "sigint.rrd"
    n = 1200
    proc = _start_child(tmp_path, out, n, "pause")
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=TIMEOUT_S) != 0  # died of the KeyboardInterrupt
    _assert_rows(out, n, 0.1, exact_seconds=False)
    assert read_recording(out).event_texts == []


def test_killed_after_flush_is_readable(tmp_path: Path) -> None:
    out = tmp_path / "killed.rrd"
    n = 1200
    proc = _start_child(tmp_path, out, n, "flush")
    proc.kill()  # SIGKILL: no handler, no atexit, no footer
    assert proc.wait(timeout=TIMEOUT_S) == -signal.SIGKILL
    _assert_rows(out, n, 0.1, exact_seconds=False)
